//! `poke explore`: the exploration campaign (paper Sec. IV and VI).
//!
//! The robot pokes the object at random points and angles of contact, and
//! later where its current model is least certain, and appends every poke and
//! the object's measured response to a data set (`DIR/pokes_<object>.csv`).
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
//! resets are counted and reported.
//!
//! # One poke
//!
//! 1. wait for a settled valid pose (consecutive valid, still estimates);
//!    reset the object to the centre of the reach box if it is outside the
//!    pokeable region;
//! 2. choose `(phi, alpha)`: uniformly at random for the first
//!    `--active-after` pokes, then, every `--retrain-every` pokes, retrain a
//!    small model (architecture search on a small grid with a bootstrap
//!    ensemble) and take the reachable candidate of highest ensemble
//!    uncertainty among `--candidates` random ones. Pokes that point away from
//!    the object (`|alpha| > pi/2`) are drawn too; the learner is not told
//!    that they leave the object still;
//! 3. plan the geometry ([`poke_planning::poke_geometry`]) and send the poke to
//!    rt_control (`poke/ctl/poke`), follow its phases (`poke/ctl/poke_status`);
//! 4. measure the response from the poses before the push start and after the
//!    push end ([`learner::measure`]) and append the record (fsynced) before
//!    the next poke starts. A later run with the same `--out` continues the
//!    file; `--pokes` is the total in the file.

use crate::calibrate::ensure_calibration;
use crate::poking::*;
use crate::run::{load_robot, CommandError};
use crate::set::{finish, RunningSet, SetOptions};
use learner::measure::MeasureConfig;
use poke_planning::{GeometryError, PokeGeometry, PokeGeometryConfig, PokeSetup, MAX_VIA};
use learner::{quality, search, PokeDataset, PokeModel, PokeRecord, SearchConfig, Source, SplitMix64};
use poke_runtime::process::{self, Args};
use poke_contract::*;
use poke_description::{ObjectDescription, RobotDescription};
use std::f64::consts::PI;
use std::path::PathBuf;
use std::time::{Duration, Instant};

const USAGE: &str = "\
poke explore: the exploration campaign: poke the object, measure its response, append to the data set

usage: poke explore --pokes N [options]

  --pokes N             total pokes the data set should hold (a rerun continues the file); required
  --robot NAME          pa10 (default) or hoap3, or a robot description file
  --object NAME         object on the table (default: square)
  --out DIR             output directory (default: out/explore): pokes_<object>.csv,
                        calibration_<robot>.toml (if it has to calibrate)
  --calibration FILE    camera calibration for perception (default: DIR/calibration_<robot>.toml;
                        made with `poke calibrate` first if missing)
  --calibration-grid N  grid of that calibration run (default: 8)
  --active-after K      random pokes before choosing by model uncertainty (default: 50)
  --retrain-every M     pokes between retrainings of the uncertainty model (default: 25)
  --candidates C        random reachable candidates scored per active poke (default: 200)
  --speed V             pusher speed during the push, m/s (default: 0.05)
  --seed S              seed of the poke choice and of the simulated camera's noise and lighting
                        (default: 1)
  --no-kinematic-error  simulation only: the simulated arm matches its nominal model (give a
                        calibration made with `poke calibrate --no-kinematic-error`)
  --truth FILE          simulation only, diagnosis: write the simulator's ground truth (object
                        pose, contact) and every tool's true tip to FILE (CSV, 100 Hz); never used
                        by the campaign
  --domain NAME         iceoryx2 domain (default: explore)
  --data DIR            directory with robots/ objects/ config/
";

/// Resets in a row without a poke before the campaign gives up.
const MAX_RESETS_IN_A_ROW: usize = 6;
/// Candidate draws before giving up on a pose (then the object is reset).
const MAX_DRAWS: usize = 2000;

/// Settings of a campaign.
pub struct ExploreOptions {
    /// The process set (robot, object, domain, data); started full, lockstep, camera on.
    pub set: SetOptions,
    /// Total pokes the data set should hold.
    pub pokes: usize,
    /// Output directory.
    pub out: PathBuf,
    /// Camera calibration file; `None`: `out/calibration_<robot>.toml`, made if missing.
    pub calibration: Option<PathBuf>,
    /// Calibration grid if a calibration has to be made.
    pub calibration_grid: usize,
    /// Random pokes before active selection.
    pub active_after: usize,
    /// Pokes between retrainings.
    pub retrain_every: usize,
    /// Candidates per active choice.
    pub candidates: usize,
    /// Pusher speed, m/s.
    pub speed: f64,
    /// Seed of the choices.
    pub seed: u64,
    /// Diagnosis only: ground-truth CSV (sim only, never read by the campaign).
    pub truth: Option<PathBuf>,
    /// The simulated arm matches its model (`--no-kinematic-error`).
    pub accurate_arm: bool,
}

/// What a campaign did.
#[derive(Debug, Clone, Default)]
pub struct ExploreSummary {
    /// Pokes in the file when the run started.
    pub pokes_before: usize,
    /// Pokes recorded by this run.
    pub pokes_recorded: usize,
    /// Of those, with the VALID flag.
    pub valid: usize,
    /// Of those, aborted by the controller.
    pub aborted: usize,
    /// Of those, with lost markers.
    pub marker_lost: usize,
    /// Of those, chosen by model uncertainty.
    pub active: usize,
    /// Object resets (a person putting the object back).
    pub resets: usize,
    /// Poke requests the controller refused.
    pub rejected: usize,
    /// Times the pusher was moved out of the camera's view to see the object.
    pub parks: usize,
    /// Wall time of the campaign (without the calibration), s.
    pub wall_s: f64,
    /// Simulated (robot) time of the campaign, s.
    pub sim_s: f64,
    /// Wall time of the model retrainings, s.
    pub train_s: f64,
    /// The data set.
    pub data_set: PathBuf,
}

/// `poke explore ARGS`: parses the options, runs the campaign, prints the summary.
pub fn main(argv: Vec<String>) -> Result<(), CommandError> {
    if crate::run::print_help_if_asked(&argv, USAGE) {
        return Ok(());
    }
    let opts = parse(argv).map_err(CommandError::Usage)?;
    let s = explore(&opts).map_err(CommandError::Failed)?;
    print_summary(&s);
    Ok(())
}

fn parse(argv: Vec<String>) -> Result<ExploreOptions, String> {
    let mut a = Args::parse(argv, &["--no-kinematic-error"]).map_err(|e| e.to_string())?;
    let domain = match a.value("--domain") {
        Some(d) => Domain::new(&d).map_err(|e| e.to_string())?,
        None => Domain::new("explore").unwrap(),
    };
    let mut set = SetOptions::new(domain);
    let accurate_arm = a.flag("--no-kinematic-error");
    if accurate_arm {
        set.sim_args.push("--no-kinematic-error".into());
    }
    set.robot = a.value("--robot").unwrap_or_else(|| "pa10".into());
    if let Some(o) = a.value("--object") {
        set.object = o;
    }
    set.data = a.value("--data");
    set.lockstep = true;
    set.paced = true;
    set.full_set = true;
    set.camera = true;
    let e = |x: process::ArgError| x.to_string();
    let pokes = match a.value("--pokes") {
        None => return Err("--pokes N is required (the total number of pokes the data set should hold)".into()),
        Some(v) => v
            .parse::<usize>()
            .ok()
            .filter(|n| (1..=1_000_000).contains(n))
            .ok_or_else(|| format!("--pokes {v:?}: allowed an integer 1..=1000000"))?,
    };
    let out = PathBuf::from(a.value("--out").unwrap_or_else(|| "out/explore".into()));
    let calibration = a.value("--calibration").map(PathBuf::from);
    let calibration_grid =
        a.parsed("--calibration-grid", 8usize, "an integer 4..=20", |g| (4..=20).contains(&g)).map_err(e)?;
    let active_after = a.parsed("--active-after", 50usize, "an integer >= 0", |_| true).map_err(e)?;
    let retrain_every = a.parsed("--retrain-every", 25usize, "an integer 1..=10000", |m| (1..=10_000).contains(&m)).map_err(e)?;
    let candidates = a.parsed("--candidates", 200usize, "an integer 1..=100000", |c| (1..=100_000).contains(&c)).map_err(e)?;
    let speed = a.parsed("--speed", 0.05f64, "a speed in m/s in (0, 0.5]", |v: f64| v > 0.0 && v <= 0.5).map_err(e)?;
    let seed = a.parsed("--seed", 1u64, "an unsigned integer", |_| true).map_err(e)?;
    let truth = a.value("--truth").map(PathBuf::from);
    a.finish().map_err(|x| x.to_string())?;
    Ok(ExploreOptions { set, pokes, out, calibration, calibration_grid, active_after, retrain_every, candidates, speed, seed, truth, accurate_arm })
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

pub(crate) fn load_object(set: &SetOptions) -> Result<ObjectDescription, String> {
    let data = process::data_root(set.data.clone());
    let path = if set.object.ends_with(".toml") || set.object.contains('/') {
        PathBuf::from(&set.object)
    } else {
        data.join("objects").join(format!("{}.toml", set.object))
    };
    ObjectDescription::load(&path).map_err(|e| e.to_string())
}

/// Runs a campaign: calibrates if needed, starts the set, pokes until the
/// data set holds `opts.pokes` rows, stops the set.
pub fn explore(opts: &ExploreOptions) -> Result<ExploreSummary, String> {
    let desc = load_robot(&opts.set)?;
    // The shape (footprint and height) is what vision knows of the object.
    let object = load_object(&opts.set)?;
    std::fs::create_dir_all(&opts.out).map_err(|e| format!("cannot create {}: {e}", opts.out.display()))?;
    let data_set = opts.out.join(format!("pokes_{}.csv", object.name()));
    let mut dataset = PokeDataset::open_or_create(&data_set).map_err(|e| e.to_string())?;
    if let Some(r) = dataset.repair() {
        eprintln!("poke explore: {}: cut a truncated last row (line {}) left by a crash", data_set.display(), r.line);
    }
    let mut records = PokeDataset::load(&data_set).map_err(|e| e.to_string())?;
    let mut summary = ExploreSummary { pokes_before: records.len(), data_set: data_set.clone(), ..Default::default() };
    if records.len() >= opts.pokes {
        println!("poke explore: {} already holds {} pokes (>= {}): nothing to do", data_set.display(), records.len(), opts.pokes);
        return Ok(summary);
    }
    let setups = tool_setups(&desc, &object)?;

    let calibration = ensure_calibration(&opts.calibration, &opts.out, &opts.set, opts.calibration_grid)?;

    let mut set_opts = opts.set.clone();
    set_opts.perception_args = vec!["--calibration".into(), calibration.display().to_string()];
    set_opts.sim_args.extend(["--seed".to_string(), opts.seed.to_string()]);
    let wall = Instant::now();
    let mut set = RunningSet::start(&set_opts, Duration::from_secs(30))?;
    println!(
        "poke explore: set ready in {:.1} s (domain {}, robot {}, object {}, calibration {}); {} pokes in {}, target {}",
        wall.elapsed().as_secs_f64(),
        set.domain,
        desc.name,
        object.name(),
        calibration.display(),
        records.len(),
        data_set.display(),
        opts.pokes
    );
    let truth = match &opts.truth {
        Some(path) => match crate::truth_log::TruthLog::start(&set.domain, &desc, !opts.accurate_arm, path) {
            Ok(t) => Some(t),
            Err(e) => {
                let report = set.shutdown();
                let _ = finish(set, report);
                return Err(e);
            }
        },
        None => None,
    };
    let result = campaign(&mut set, opts, &desc, &object, &setups, &mut dataset, &mut records, &mut summary, wall);
    if let Some(t) = truth {
        if let Err(e) = t.finish() {
            eprintln!("poke explore: truth log: {e}");
        }
    }
    let report = set.shutdown();
    let report = finish(set, report);
    if !report.leftovers.is_empty() {
        eprintln!("poke explore: {} shared-memory leftovers in domain {}", report.leftovers.len(), opts.set.domain);
    }
    summary.wall_s = wall.elapsed().as_secs_f64();
    result?;
    Ok(summary)
}

/// One [`PokeSetup`] per tool of the robot. On a hand with several tools,
/// each setup carries the maps of the other tools' tips that hang low enough
/// to touch the object (tabulated at the pushing height; a tip below the
/// object's top when this tool is at the approach height), so routes keep
/// them clear of it too.
pub(crate) fn tool_setups(desc: &RobotDescription, object: &ObjectDescription) -> Result<Vec<PokeSetup>, String> {
    /// Grid points per axis of a companion tip map (~1.2 cm apart on the Hoap-3).
    const MAP_POINTS: usize = 9;
    (0..desc.tools.len())
        .map(|i| {
            let t = &desc.tools[i];
            let setup = PokeSetup::new(
                object.vertices(),
                object.height(),
                t.radius,
                t.reach_min,
                t.reach_max,
                desc.control.pushing_height,
                PokeGeometryConfig::default(),
            )
            .map_err(|e| format!("tool {}: {e}", t.name))?;
            let mut companions = Vec::new();
            for other in (0..desc.tools.len()).filter(|&o| o != i) {
                let map = poke_kinematics::companion_tip_map(desc, i, other, [MAP_POINTS; 2])
                    .map_err(|e| format!("tool {} with tool {}: {e}", t.name, desc.tools[other].name))?;
                let lowest = map.offsets.iter().map(|o| o[2]).fold(f64::INFINITY, f64::min);
                if setup.approach_height + lowest < object.height() + setup.config.path_clearance {
                    companions.push(map);
                }
            }
            Ok(setup.with_companions(companions))
        })
        .collect()
}
/// A planned candidate poke.
struct Candidate {
    tool: usize,
    geometry: PokeGeometry,
    uncertainty: f64,
}

/// Plans `(phi, alpha)` with the first tool that reaches it.
/// `from[t]`: where tool `t`'s tip is now (its approach starts there).
fn plan(setups: &[PokeSetup], pose: [f64; 3], phi: f64, alpha: f64, from: &[[f64; 2]]) -> Result<(usize, PokeGeometry), GeometryError> {
    let mut last = None;
    for (i, s) in setups.iter().enumerate() {
        match PokeGeometry::plan(s, pose, phi, alpha, from[i]) {
            Ok(g) => return Ok((i, g)),
            Err(e) => last = Some(e),
        }
    }
    Err(last.unwrap_or(GeometryError::NoRoute { needed: MAX_VIA + 1 }))
}

fn draw(rng: &mut SplitMix64) -> (f64, f64) {
    let phi = rng.uniform(0.0, 2.0 * PI).min(2.0 * PI - 1e-12);
    // (-pi, pi]: flip the excluded end.
    let mut alpha = rng.uniform(-PI, PI);
    if alpha <= -PI {
        alpha = PI;
    }
    (phi, alpha)
}

/// Random reachable candidate, or the most uncertain of `n` reachable ones.
fn choose(
    setups: &[PokeSetup],
    pose: [f64; 3],
    from: &[[f64; 2]],
    model: Option<&PokeModel>,
    n: usize,
    rng: &mut SplitMix64,
) -> Option<Candidate> {
    let wanted = if model.is_some() { n } else { 1 };
    let mut best: Option<Candidate> = None;
    let mut found = 0;
    for _ in 0..MAX_DRAWS {
        let (phi, alpha) = draw(rng);
        let Ok((tool, geometry)) = plan(setups, pose, phi, alpha, from) else { continue };
        let uncertainty = model.map(|m| m.uncertainty(phi, alpha)).unwrap_or(f64::NAN);
        found += 1;
        if best.as_ref().is_none_or(|b| uncertainty > b.uncertainty) {
            best = Some(Candidate { tool, geometry, uncertainty });
        }
        if found >= wanted {
            break;
        }
    }
    best
}

/// Retrains the uncertainty model on the valid pokes so far, with the
/// simulator parked (the CPUs go to training).
fn retrain(p: &mut Ports, object: &str, records: &[PokeRecord], seed: u64) -> Result<(PokeModel, f64), String> {
    let t = Instant::now();
    let cfg = SearchConfig { hidden1: [1, 6], hidden2: [1, 4], ensemble_members: 4, seed, threads: 2, ..SearchConfig::default() };
    let result = p.pacer.parked(|| search(object, records, &cfg));
    let r = result.map_err(|e| e.to_string())?;
    Ok((r.model, t.elapsed().as_secs_f64()))
}

#[allow(clippy::too_many_arguments)]
fn campaign(
    set: &mut RunningSet,
    opts: &ExploreOptions,
    desc: &RobotDescription,
    object: &ObjectDescription,
    setups: &[PokeSetup],
    dataset: &mut PokeDataset,
    records: &mut Vec<PokeRecord>,
    summary: &mut ExploreSummary,
    wall: Instant,
) -> Result<(), String> {
    let mcfg = MeasureConfig::default();
    let mut p = open_ports(set, &mcfg)?;
    let region = Region::new(setups);
    if !(region.min[0] < region.max[0] && region.min[1] < region.max[1]) {
        return Err(format!(
            "object {} (circumradius {:.3} m) does not fit the reach of {}: no pokeable region",
            object.name(),
            object.circumradius(),
            desc.name
        ));
    }
    let speed = opts.speed.min(desc.control.max_tip_speed);
    let mut rng = SplitMix64::derived(opts.seed, &[0xE4_9105, records.len() as u64]);
    let id_base = (std::process::id() as u64) << 32;
    let mut next_id = 0u64;
    let start_tick = p.pacer.gate.latest_state().map(|s| s.tick);
    let mut model: Option<PokeModel> = None;
    let mut model_at = 0usize;
    let mut resets_in_a_row = 0usize;
    let mut refused_in_a_row = 0usize;
    let mut after_ns = 0u64;
    let mut ctx = Ctx::new(desc, setups, 0)?;
    while records.len() < opts.pokes {
        keep_alive(set)?;
        // 1. A settled pose in the pokeable region.
        let pose = match wait_settled(set, &mut p, after_ns, &mut ctx)? {
            Some(pose) if region.contains([pose[0], pose[1]]) => pose,
            other => {
                if resets_in_a_row >= MAX_RESETS_IN_A_ROW {
                    return Err(format!(
                        "{resets_in_a_row} object resets in a row without a poke (last pose {other:?}): check the calibration and the camera"
                    ));
                }
                ctx.park(set, &mut p, other)?;
                next_id += 1;
                after_ns = reset_object(set, &mut p, &region, object, setups, &mut rng, id_base + next_id)?;
                summary.resets += 1;
                resets_in_a_row += 1;
                println!(
                    "  reset {}: object {} -> home of the reach box",
                    summary.resets,
                    match other {
                        Some(q) => format!("at [{:.3}, {:.3}] outside the pokeable region", q[0], q[1]),
                        None => "not seen settled".into(),
                    }
                );
                continue;
            }
        };
        // 2. The poke: random, or where the model is least certain.
        let n = records.len();
        if n >= opts.active_after && (model.is_none() || n >= model_at + opts.retrain_every) {
            match retrain(&mut p, object.name(), records, opts.seed) {
                Ok((m, secs)) => {
                    summary.train_s += secs;
                    println!(
                        "  model retrained on {} valid pokes in {:.1} s (validation RMSE vx {:.3}, vy {:.3}, omega {:.2})",
                        m.meta.n_pokes, secs, m.meta.validation_rmse[0], m.meta.validation_rmse[1], m.meta.validation_rmse[2]
                    );
                    model = Some(m);
                }
                Err(e) => println!("  model not retrained ({e}): choosing at random"),
            }
            model_at = n;
        }
        let from = ctx.froms(set, &mut p)?;
        let Some(c) = choose(setups, pose, &from, model.as_ref(), opts.candidates, &mut rng) else {
            // Nothing reachable from here: put the object back.
            ctx.park(set, &mut p, Some(pose))?;
            next_id += 1;
            after_ns = reset_object(set, &mut p, &region, object, setups, &mut rng, id_base + next_id)?;
            summary.resets += 1;
            resets_in_a_row += 1;
            println!("  reset {}: no reachable poke at [{:.3}, {:.3}]", summary.resets, pose[0], pose[1]);
            continue;
        };
        let g = &c.geometry;
        next_id += 1;
        let poke_id = id_base + next_id;
        let reply = send_poke(&mut p, g, c.tool, speed, poke_id)?;
        if reply.accepted != 1 {
            summary.rejected += 1;
            refused_in_a_row += 1;
            eprintln!(
                "poke explore: poke refused: {:?} (value {}, limit {})",
                PokeRejection::from_code(reply.reason),
                reply.value,
                reply.limit
            );
            if refused_in_a_row > 20 {
                return Err("more than 20 poke requests refused in a row".into());
            }
            std::thread::sleep(Duration::from_millis(20));
            continue;
        }
        refused_in_a_row = 0;
        resets_in_a_row = 0;
        ctx.tool = c.tool;
        // 3. Follow it, 4. measure it.
        let outcome = follow(set, &mut p, poke_id)?;
        let (flags, response, status) = match outcome {
            Outcome::Aborted(s) => {
                summary.aborted += 1;
                (quality::ABORTED, [f64::NAN; 3], s)
            }
            Outcome::Done(s) => match measure(set, &mut p, &mut ctx, &s, pose, g.travel_after_contact, &mcfg)? {
                Ok(m) => (m.flags, m.response, s),
                Err(e) => {
                    let now = p.robot_now_ns();
                    eprintln!(
                        "poke explore: poke {}: {e} (push {:.3}..{:.3} s, newest pose {:.3} s, robot time {:.3} s)",
                        n + 1,
                        s.push_start_ns as f64 * 1e-9,
                        s.push_end_ns as f64 * 1e-9,
                        p.poses.latest_t_ns as f64 * 1e-9,
                        now as f64 * 1e-9
                    );
                    (quality::MARKER_LOST, [f64::NAN; 3], s)
                }
            },
        };
        after_ns = p.poses.latest_t_ns;
        let record = PokeRecord {
            object: object.name().to_string(),
            phi: g.phi,
            alpha: g.alpha,
            speed,
            push_length: g.travel_after_contact,
            vx: response[0],
            vy: response[1],
            omega: response[2],
            flags,
            t_start_ns: status.push_start_ns,
            t_end_ns: status.push_end_ns.max(status.push_start_ns),
            source: Source::Commanded,
        };
        dataset.append(&record).map_err(|e| e.to_string())?;
        records.push(record);
        summary.pokes_recorded += 1;
        summary.valid += (flags & quality::VALID != 0) as usize;
        summary.marker_lost += (flags & quality::MARKER_LOST != 0) as usize;
        summary.active += model.is_some() as usize;
        println!(
            "poke {:>4}/{}: phi {:6.1} deg, alpha {:6.1} deg{}, response [{:7.3}, {:7.3}, {:7.2}] {} (speed {:.3}){}, resets {}, wall {:.1} s",
            records.len(),
            opts.pokes,
            g.phi.to_degrees(),
            g.alpha.to_degrees(),
            if g.inward { "" } else { " (away)" },
            response[0],
            response[1],
            response[2],
            flag_names(flags),
            response[0].hypot(response[1]),
            if model.is_some() { format!(", uncertainty {:.3}", c.uncertainty) } else { String::new() },
            summary.resets,
            wall.elapsed().as_secs_f64()
        );
    }
    summary.parks = ctx.parks;
    if let (Some(a), Some(b)) = (start_tick, p.pacer.gate.latest_state().map(|s| s.tick)) {
        summary.sim_s = b.saturating_sub(a) as f64 * 1e-3;
    } else if let Some(t0) = p.poses.first_t_ns {
        summary.sim_s = p.poses.latest_t_ns.saturating_sub(t0) as f64 * 1e-9;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_cover_the_documented_ranges() {
        let mut rng = SplitMix64::new(3);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for _ in 0..10_000 {
            let (phi, alpha) = draw(&mut rng);
            assert!((0.0..2.0 * PI).contains(&phi));
            assert!(alpha > -PI && alpha <= PI);
            lo = lo.min(alpha);
            hi = hi.max(alpha);
        }
        assert!(lo < -3.1 && hi > 3.1);
    }

    #[test]
    fn pokeable_region_is_the_reach_box_shrunk_by_the_circumradius() {
        let v = [[-0.045, -0.045], [0.045, -0.045], [0.045, 0.045], [-0.045, 0.045]];
        let s = PokeSetup::new(&v, 0.04, 0.005, [-0.2, -0.2, 0.005], [0.2, 0.2, 0.15], 0.015, PokeGeometryConfig::default())
            .unwrap();
        let r = Region::new(&[s]);
        let m = 0.2 - (0.045f64 * 2f64.sqrt() + POKEABLE_MARGIN);
        assert!((r.max[0] - m).abs() < 1e-12 && (r.min[1] + m).abs() < 1e-12);
        assert!(r.contains([0.0, 0.0]) && !r.contains([m + 0.001, 0.0]));
        assert_eq!(r.home(), [0.0, 0.0]);
    }
}
