//! `poke explore`: the exploration campaign (paper Sec. IV and VI).
//!
//! The robot pokes the object at random points and angles of contact, and
//! later where its current model is least certain, and appends every poke and
//! the object's measured response to a data set (`DIR/pokes_<object>.csv`).
//! The campaign itself is [`poke_executive::Campaign`]; this module starts
//! the set, opens the data set and prints the summary.
//!
//! # What the learner knows
//!
//! The learner knows no physics. It uses only
//! - the object poses perception reports (`poke/perception/object_pose`,
//!   measured by the camera in the robot's nominal frame after calibration);
//! - the object's shape from its description: the footprint polygon and the
//!   height, i.e. what vision knows of the object (the mass and the friction
//!   coefficients in the same file are never read here);
//! - the poke parameters it chose and the pusher's radius and reach.
//!
//! It never subscribes to the simulator's ground truth (`poke/sim/ground_truth`).
//! The one simulation-only service it uses is `poke/sim/reset`, standing in for
//! a person who puts the object back when it has been pushed out of reach;
//! resets are counted and reported. In realtime (`--realtime`, `--attach
//! DOMAIN`) it uses none: it asks for the object to be put back by hand, at
//! a pose in the table's frame, and goes on once perception sees it settled
//! in the pokeable region ([`poke_executive::Session::wait_placed`]).
//!
//! A later run with the same `--out` continues the file; `--pokes` is the
//! total in the file.

use crate::calibrate::{attached_calibration, ensure_calibration};
use crate::ipc_set::IpcSet;
use crate::run::load_robot;
use crate::set::{finish, RunningSet, SetOptions, ATTACH_TIMEOUT};
use anyhow::Context as _;
use learner::PokeDataset;
use poke_contract::*;
use poke_description::ObjectDescription;
use poke_executive::{tool_setups, ByHand, Campaign, CampaignOptions, ExploreSummary, Session, TruthLog};
use poke_runtime::process;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// `poke explore`: the exploration campaign: poke the object, measure its
/// response, append to the data set.
#[derive(clap::Args, Debug)]
pub struct ExploreArgs {
    /// Total pokes the data set should hold (a rerun continues the file)
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pokes: u64,
    /// pa10 or hoap3, or a robot description file
    #[arg(long, value_name = "NAME", default_value = "pa10")]
    robot: String,
    /// Object on the table
    #[arg(long, value_name = "NAME", default_value = "square")]
    object: String,
    /// Output directory: pokes_<object>.csv, calibration_<robot>.toml (if it has to calibrate)
    #[arg(long, value_name = "DIR", default_value = "out/explore")]
    out: PathBuf,
    /// Camera calibration for perception [default: DIR/calibration_<robot>.toml; made with `poke calibrate` first if missing]
    #[arg(long, value_name = "FILE")]
    calibration: Option<PathBuf>,
    /// Grid of that calibration run
    #[arg(long, value_name = "N", default_value_t = 8, value_parser = clap::value_parser!(u64).range(4..=20))]
    calibration_grid: u64,
    /// Random pokes before choosing by model uncertainty
    #[arg(long, value_name = "K", default_value_t = 50)]
    active_after: usize,
    /// Pokes between retrainings of the uncertainty model
    #[arg(long, value_name = "M", default_value_t = 25, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    retrain_every: u64,
    /// Random reachable candidates scored per active poke
    #[arg(long, value_name = "C", default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    candidates: u64,
    /// Pusher speed during the push, m/s, in (0, 0.5]
    #[arg(long, value_name = "V", default_value_t = 0.05, value_parser = crate::cli::speed)]
    speed: f64,
    /// Seed of the poke choice and of the simulated camera's noise and lighting
    #[arg(long, value_name = "S", default_value_t = 1)]
    seed: u64,
    /// Simulation only: the simulated arm matches its nominal model (give a calibration made with `poke calibrate --no-kinematic-error`)
    #[arg(long)]
    no_kinematic_error: bool,
    /// Simulation only, diagnosis: write the simulator's ground truth (object pose, contact) and every tool's true tip to FILE (CSV, 100 Hz); never used by the campaign
    #[arg(long, value_name = "FILE")]
    truth: Option<PathBuf>,
    /// iceoryx2 domain
    #[arg(long, value_name = "NAME", default_value = "explore", value_parser = crate::cli::domain)]
    domain: Domain,
    /// Directory with robots/ objects/ config/
    #[arg(long, value_name = "DIR")]
    data: Option<String>,    #[command(flatten)]
    record: crate::cli::RecordFlags,
    #[command(flatten)]
    rt: crate::cli::RealtimeFlags,
}

/// Settings of a campaign.
pub struct ExploreOptions {
    /// The process set (robot, object, domain, data); started full, lockstep, camera on.
    pub set: SetOptions,
    /// Output directory.
    pub out: PathBuf,
    /// Camera calibration file; `None`: `out/calibration_<robot>.toml`, made if missing.
    pub calibration: Option<PathBuf>,
    /// Calibration grid if a calibration has to be made.
    pub calibration_grid: usize,
    /// The campaign's choices (pokes, active selection, speed, seed).
    pub campaign: CampaignOptions,
    /// Seed of the choices and of the simulated camera.
    pub seed: u64,
    /// Diagnosis only: ground-truth CSV (sim only, never read by the campaign).
    pub truth: Option<PathBuf>,
    /// The simulated arm matches its model (`--no-kinematic-error`).
    pub accurate_arm: bool,
    /// Poke on the set already running in this domain (realtime).
    pub attach: Option<Domain>,
}

/// The processes an exploration or a task needs of an attached set.
pub(crate) const POKING_NEEDS: [(ProcessKind, &str); 3] =
    [(ProcessKind::Hardware, "hardware"), (ProcessKind::RtControl, "rt_control"), (ProcessKind::Perception, "perception")];

/// A person puts the object back (realtime): asked for in the table's
/// frame through the registration of `calibration`, if it has one (else in
/// the robot's frame, said so once).
pub(crate) fn by_hand(calibration: &std::path::Path) -> ByHand {
    match perception::Calibration::load(calibration).ok().and_then(|c| c.registration) {
        Some(r) => ByHand {
            to_table: Box::new(move |p: [f64; 3]| {
                let t = r.to_table([p[0], p[1]]);
                [t[0], t[1], learner::angles::wrap_pi(p[2] + r.rotation())]
            }),
        },
        None => {
            println!("poke: {} has no registration to the table: object poses are asked for in the robot's frame", calibration.display());
            ByHand { to_table: Box::new(|p| p) }
        }
    }
}

/// The session of an executive on `set`: paced lockstep, or realtime with
/// the object put back by hand.
pub(crate) fn session<'a>(
    set: &'a mut RunningSet,
    measure: &learner::measure::MeasureConfig,
    calibration: &std::path::Path,
) -> anyhow::Result<Session<IpcSet<'a>>> {
    let (paced, realtime) = (set.paced, set.realtime);
    let ipc = IpcSet::open(set)?;
    Ok(match realtime {
        true => Session::realtime(ipc, measure, by_hand(calibration))?,
        false => Session::new(ipc, paced, measure)?,
    })
}

/// `poke explore`: runs the campaign, prints the summary.
pub fn main(args: ExploreArgs) -> anyhow::Result<()> {
    let s = explore(&options(args))?;
    print_summary(&s);
    Ok(())
}

fn options(a: ExploreArgs) -> ExploreOptions {
    let mut set = SetOptions::new(a.domain);
    let accurate_arm = a.no_kinematic_error;
    if accurate_arm {
        set.sim_args.push("--no-kinematic-error".into());
    }
    set.robot = a.robot;
    set.object = a.object;
    set.data = a.data;
    set.record = a.record.recording();
    set.lockstep = !a.rt.realtime();
    set.paced = set.lockstep;
    set.full_set = true;
    set.camera = true;
    let campaign = CampaignOptions {
        pokes: a.pokes as usize,
        active_after: a.active_after,
        retrain_every: a.retrain_every as usize,
        candidates: a.candidates as usize,
        speed: a.speed,
        seed: a.seed,
    };
    ExploreOptions {
        set,
        out: a.out,
        calibration: a.calibration,
        calibration_grid: a.calibration_grid as usize,
        campaign,
        seed: a.seed,
        truth: a.truth,
        accurate_arm,
        attach: a.rt.attach,
    }
}

fn print_summary(s: &ExploreSummary) {
    let n = s.pokes_recorded;
    let pct = |k: usize| if n > 0 { 100.0 * k as f64 / n as f64 } else { 0.0 };
    println!(
        "poke explore: {} pokes recorded ({} in {}), {} valid ({:.0}%), {} with an object marker lost during the push (valid or not), {} aborted, {} chosen by uncertainty; {} resets ({:.1} per 100 pokes), {} requests refused, pusher parked out of view {} times",
        n,
        s.pokes_before + n,
        s.data_set.display(),
        s.valid,
        pct(s.valid),
        s.marker_lost,
        s.aborted,
        s.active,
        s.resets,
        pct(s.resets),
        s.rejected,
        s.parks
    );
    println!(
        "  wall {:.1} s (training {:.1} s), simulated {:.1} s, {:.1} pokes per wall minute",
        s.wall_s,
        s.train_s,
        s.sim_s,
        if s.wall_s > 0.0 { n as f64 * 60.0 / s.wall_s } else { 0.0 }
    );
}

pub(crate) fn robot_stem(robot: &str) -> String {
    robot.trim_end_matches(".toml").rsplit('/').next().unwrap_or("robot").to_string()
}

pub(crate) fn load_object(set: &SetOptions) -> anyhow::Result<ObjectDescription> {
    let data = process::data_root(set.data.clone());
    let path = if set.object.ends_with(".toml") || set.object.contains('/') {
        PathBuf::from(&set.object)
    } else {
        data.join("objects").join(format!("{}.toml", set.object))
    };
    Ok(ObjectDescription::load(&path)?)
}

/// Runs a campaign: calibrates if needed, starts the set, pokes until the
/// data set holds `opts.campaign.pokes` rows, stops the set.
pub fn explore(opts: &ExploreOptions) -> anyhow::Result<ExploreSummary> {
    let desc = load_robot(&opts.set)?;
    // The shape (footprint and height) is what vision knows of the object.
    let object = load_object(&opts.set)?;
    std::fs::create_dir_all(&opts.out).with_context(|| format!("cannot create {}", opts.out.display()))?;
    let data_set = opts.out.join(format!("pokes_{}.csv", object.name()));
    let mut dataset = PokeDataset::open_or_create(&data_set)?;
    if let Some(r) = dataset.repair() {
        eprintln!("poke explore: {}: cut a truncated last row (line {}) left by a crash", data_set.display(), r.line);
    }
    let mut records = PokeDataset::load(&data_set)?;
    let mut summary = ExploreSummary { pokes_before: records.len(), data_set: data_set.clone(), ..Default::default() };
    if records.len() >= opts.campaign.pokes {
        println!("poke explore: {} already holds {} pokes (>= {}): nothing to do", data_set.display(), records.len(), opts.campaign.pokes);
        return Ok(summary);
    }
    let setups = tool_setups(&desc, &object)?;

    let wall;
    let (mut set, calibration) = match &opts.attach {
        Some(d) => {
            wall = Instant::now();
            let set = RunningSet::attach(d, &POKING_NEEDS, ATTACH_TIMEOUT)?;
            let calibration = attached_calibration(&opts.calibration, &opts.out, &opts.set.robot, &set)?;
            (set, calibration)
        }
        None => {
            let calibration = ensure_calibration(&opts.calibration, &opts.out, &opts.set, opts.calibration_grid)?;
            let mut set_opts = opts.set.clone();
            set_opts.perception_args = vec!["--calibration".into(), calibration.display().to_string()];
            set_opts.sim_args.extend(["--seed".to_string(), opts.seed.to_string()]);
            wall = Instant::now();
            (RunningSet::start(&set_opts, Duration::from_secs(30))?, calibration)
        }
    };
    println!(
        "poke explore: set ready in {:.1} s (domain {}, robot {}, object {}, calibration {}); {} pokes in {}, target {}",
        wall.elapsed().as_secs_f64(),
        set.domain,
        desc.name,
        object.name(),
        calibration.display(),
        records.len(),
        data_set.display(),
        opts.campaign.pokes
    );
    let truth = match &opts.truth {
        Some(path) => match TruthLog::start(&set.domain, &desc, !opts.accurate_arm, path) {
            Ok(t) => Some(t),
            Err(e) => {
                let report = set.shutdown();
                let _ = finish(set, report);
                return Err(e.into());
            }
        },
        None => None,
    };
    let copts = &opts.campaign;
    let result = set.run_executive("the exploration campaign", |set| {
        let campaign = Campaign::new(copts, &desc, &object, &setups)?;
        let mut session = session(set, campaign.measure_config(), &calibration)?;
        campaign.run(&mut session, &mut dataset, &mut records, &mut summary, wall)?;
        Ok(())
    });
    if let Some(t) = truth {
        if let Err(e) = t.finish() {
            eprintln!("poke explore: truth log: {e}");
        }
    }
    let attached = set.attached;
    let report = set.shutdown();
    let report = finish(set, report);
    // An attached set runs on: its files are not leftovers.
    if !attached && !report.leftovers.is_empty() {
        eprintln!("poke explore: {} shared-memory leftovers in domain {}", report.leftovers.len(), opts.set.domain);
    }
    summary.wall_s = wall.elapsed().as_secs_f64();
    result?;
    Ok(summary)
}
