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
//! 3. plan the geometry ([`learner::poke_geometry`]) and send the poke to
//!    rt_control (`poke/ctl/poke`), follow its phases (`poke/ctl/poke_status`);
//! 4. measure the response from the poses before the push start and after the
//!    push end ([`learner::measure`]) and append the record (fsynced) before
//!    the next poke starts. A later run with the same `--out` continues the
//!    file; `--pokes` is the total in the file.

use crate::calibrate::{calibrate, CalibrateOptions};
use crate::run::{load_robot, CommandError};
use crate::set::{finish, RunningSet, SetOptions};
use iceoryx2::port::client::Client;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ZeroCopySend;
use learner::measure::{MeasureConfig, MeasureError, PokeMeasurement, PoseSample, SettleDetector};
use learner::poke_geometry::{GeometryError, PokeGeometry, PokeGeometryConfig, PokeSetup, MAX_VIA};
use learner::{quality, search, PokeDataset, PokeModel, PokeRecord, SearchConfig, Source, SplitMix64};
use poke_contract::client::{ControllerClient, StepGate};
use poke_contract::process::{self, Args};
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
  --seed S              seed of the poke choice (default: 1)
  --domain NAME         iceoryx2 domain (default: explore)
  --data DIR            directory with robots/ objects/ config/
";

/// Margin beyond the circumradius by which the reach box is shrunk to give
/// the pokeable region of the object's centre, m.
const POKEABLE_MARGIN: f64 = 0.015;
/// Robot time to wait for a settled pose before resetting the object, ns.
const SETTLE_TIMEOUT_NS: u64 = 5_000_000_000;
/// Robot time after the push end to wait for a settled pose, ns.
const AFTER_TIMEOUT_NS: u64 = 3_000_000_000;
/// Robot time without a settled pose after which the pusher is parked out of view, ns.
const PARK_AFTER_NS: u64 = 500_000_000;
/// Wall-clock limit of any single wait (processes stuck), s.
const WALL_TIMEOUT_S: u64 = 120;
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
    if argv.iter().any(|a| a == "--help" || a == "-h") {
        print!("{USAGE}");
        return Ok(());
    }
    let opts = parse(argv).map_err(CommandError::Usage)?;
    let s = explore(&opts).map_err(CommandError::Failed)?;
    print_summary(&s);
    Ok(())
}

fn parse(argv: Vec<String>) -> Result<ExploreOptions, String> {
    let mut a = Args::parse(argv, &[]).map_err(|e| e.to_string())?;
    let domain = match a.value("--domain") {
        Some(d) => Domain::new(&d).map_err(|e| e.to_string())?,
        None => Domain::new("explore").unwrap(),
    };
    let mut set = SetOptions::new(domain);
    set.robot = a.value("--robot").unwrap_or_else(|| "pa10".into());
    if let Some(o) = a.value("--object") {
        set.object = o;
    }
    set.data = a.value("--data");
    set.lockstep = true;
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
    a.finish().map_err(|x| x.to_string())?;
    Ok(ExploreOptions { set, pokes, out, calibration, calibration_grid, active_after, retrain_every, candidates, speed, seed })
}

fn print_summary(s: &ExploreSummary) {
    let n = s.pokes_recorded;
    let pct = |k: usize| if n > 0 { 100.0 * k as f64 / n as f64 } else { 0.0 };
    println!(
        "poke explore: {} pokes recorded ({} in {}), {} valid ({:.0}%), {} marker lost, {} aborted, {} chosen by uncertainty; {} resets ({:.1} per 100 pokes), {} requests refused, pusher parked out of view {} times",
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

fn robot_stem(robot: &str) -> String {
    robot.trim_end_matches(".toml").rsplit('/').next().unwrap_or("robot").to_string()
}

fn load_object(set: &SetOptions) -> Result<ObjectDescription, String> {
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

    let calibration = match &opts.calibration {
        Some(p) => p.clone(),
        None => {
            let p = opts.out.join(format!("calibration_{}.toml", robot_stem(&opts.set.robot)));
            if !p.is_file() {
                println!("poke explore: no calibration given: calibrating the camera first ({})", p.display());
                let mut set = SetOptions::new(opts.set.domain.clone());
                set.robot = opts.set.robot.clone();
                set.object = opts.set.object.clone();
                set.data = opts.set.data.clone();
                set.full_set = false;
                let copts = CalibrateOptions { set, grid: opts.calibration_grid, out: p.clone() };
                let r = calibrate(&copts)?;
                crate::calibrate::print_result(&copts, &r);
            }
            p
        }
    };
    if !calibration.is_file() {
        return Err(format!("--calibration {}: no such file", calibration.display()));
    }

    let mut set_opts = opts.set.clone();
    set_opts.perception_args = vec!["--calibration".into(), calibration.display().to_string()];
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
    let result = campaign(&mut set, opts, &desc, &object, &setups, &mut dataset, &mut records, &mut summary, wall);
    let report = set.shutdown();
    let report = finish(set, report);
    if !report.leftovers.is_empty() {
        eprintln!("poke explore: {} shared-memory leftovers in domain {}", report.leftovers.len(), opts.set.domain);
    }
    summary.wall_s = wall.elapsed().as_secs_f64();
    result?;
    Ok(summary)
}

/// One [`PokeSetup`] per tool of the robot.
fn tool_setups(desc: &RobotDescription, object: &ObjectDescription) -> Result<Vec<PokeSetup>, String> {
    desc.tools
        .iter()
        .map(|t| {
            PokeSetup::new(
                object.vertices(),
                object.height(),
                t.radius,
                t.reach_min,
                t.reach_max,
                desc.control.pushing_height,
                PokeGeometryConfig::default(),
            )
            .map_err(|e| format!("tool {}: {e}", t.name))
        })
        .collect()
}

/// The union of the tools' reach boxes (x, y), shrunk by the object's
/// circumradius + margin: where the object's centre must be to be poked.
struct Region {
    min: [f64; 2],
    max: [f64; 2],
}

impl Region {
    fn new(setups: &[PokeSetup]) -> Self {
        let mut min = [f64::INFINITY; 2];
        let mut max = [f64::NEG_INFINITY; 2];
        for s in setups {
            for k in 0..2 {
                min[k] = min[k].min(s.reach_min[k]);
                max[k] = max[k].max(s.reach_max[k]);
            }
        }
        let m = setups[0].circumradius + POKEABLE_MARGIN;
        Region { min: [min[0] + m, min[1] + m], max: [max[0] - m, max[1] - m] }
    }
    fn contains(&self, p: [f64; 2]) -> bool {
        (0..2).all(|k| p[k] >= self.min[k] && p[k] <= self.max[k])
    }
    fn home(&self) -> [f64; 2] {
        [(self.min[0] + self.max[0]) * 0.5, (self.min[1] + self.max[1]) * 0.5]
    }
}

/// A request-response call: send, then poll the pending response.
fn call<Req, Resp>(client: &Client<Ipc, Req, (), Resp, ()>, req: Req, what: &str, timeout: Duration) -> Result<Resp, String>
where
    Req: core::fmt::Debug + ZeroCopySend + Copy + 'static,
    Resp: core::fmt::Debug + ZeroCopySend + Copy + 'static,
{
    let start = Instant::now();
    let pending = loop {
        match client.send_copy(req) {
            Ok(p) => break p,
            Err(e) => {
                if start.elapsed() > timeout {
                    return Err(format!("cannot send {what}: {e:?}"));
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        }
    };
    loop {
        match pending.receive() {
            Ok(Some(r)) => return Ok(*r.payload()),
            Ok(None) => {}
            Err(e) => return Err(format!("{what}: receive reply: {e:?}")),
        }
        if process::termination_requested() {
            return Err("interrupted".into());
        }
        if start.elapsed() > timeout {
            return Err(format!("no reply to {what} within {:.0} s", timeout.as_secs_f64()));
        }
        std::thread::sleep(Duration::from_micros(500));
    }
}

/// The perceived pose stream: every estimate since the last trim, and a
/// settle detector over the newest ones. Perception only, never ground truth.
struct PoseStream {
    sub: Subscriber<Ipc, ObjectPoseEstimate, ()>,
    samples: Vec<PoseSample>,
    settle: SettleDetector,
    settled: Option<[f64; 3]>,
    latest_t_ns: u64,
    first_t_ns: Option<u64>,
}

impl PoseStream {
    /// Drains the topic; returns true if a new sample arrived.
    fn poll(&mut self) -> bool {
        let mut any = false;
        while let Ok(Some(e)) = self.sub.receive() {
            let s = PoseSample::from(e.payload());
            if s.t_ns < self.latest_t_ns {
                continue;
            }
            self.latest_t_ns = s.t_ns;
            self.first_t_ns.get_or_insert(s.t_ns);
            self.settled = self.settle.push(s);
            self.samples.push(s);
            any = true;
        }
        any
    }
    /// Keeps only the samples at or after `t_ns`.
    fn trim_before(&mut self, t_ns: u64) {
        self.samples.retain(|s| s.t_ns >= t_ns);
    }
}

/// What the campaign loop needs at hand.
struct Ports {
    poke: Client<Ipc, PokeRequest, (), PokeReply, ()>,
    poke_status: Subscriber<Ipc, PokeStatus, ()>,
    reset: Client<Ipc, SimReset, (), SimResetReply, ()>,
    controller: ControllerClient,
    gate: StepGate,
    poses: PoseStream,
}

fn open_ports(set: &RunningSet, measure: &MeasureConfig) -> Result<Ports, String> {
    let node = &set.node;
    let s = |e: ServiceOpenError| e.to_string();
    let poke = poke(node).map_err(s)?.client_builder().create().map_err(|e| format!("poke client: {e:?}"))?;
    let poke_status =
        poke_status(node).map_err(s)?.subscriber_builder().create().map_err(|e| format!("poke status: {e:?}"))?;
    let reset = sim_reset(node).map_err(s)?.client_builder().create().map_err(|e| format!("sim reset client: {e:?}"))?;
    let sub = object_pose(node).map_err(s)?.subscriber_builder().create().map_err(|e| format!("object pose: {e:?}"))?;
    let settle = SettleDetector::new(measure).map_err(|e| e.to_string())?;
    Ok(Ports {
        poke,
        poke_status,
        reset,
        controller: ControllerClient::new(node).map_err(s)?,
        gate: StepGate::new(node).map_err(s)?,
        poses: PoseStream { sub, samples: Vec::new(), settle, settled: None, latest_t_ns: 0, first_t_ns: None },
    })
}

impl Ports {
    /// Robot time of the newest joint state (1 kHz; it advances even when no
    /// camera frame arrives), ns.
    fn robot_now_ns(&mut self) -> u64 {
        self.gate.latest_state().map(|s| s.stamp.t_ns).unwrap_or(0).max(self.poses.latest_t_ns)
    }
}

/// Polls the set and the ports once; fails if a process exited or on Ctrl-C.
fn keep_alive(set: &mut RunningSet) -> Result<(), String> {
    set.check()?;
    set.monitor.poll();
    if process::termination_requested() {
        return Err("interrupted".into());
    }
    Ok(())
}

/// Waits for a settled valid pose newer than `after_ns`; `None` if none came
/// within [`SETTLE_TIMEOUT_NS`] of robot time. If none comes within
/// [`PARK_AFTER_NS`], the pusher is parked out of the camera's view first.
fn wait_settled(set: &mut RunningSet, p: &mut Ports, after_ns: u64, c: &mut Ctx) -> Result<Option<[f64; 3]>, String> {
    let wall = Instant::now();
    let mut t_start = p.robot_now_ns().max(after_ns);
    let mut parked = false;
    loop {
        keep_alive(set)?;
        p.poses.poll();
        if p.poses.latest_t_ns > after_ns {
            if let Some(pose) = p.poses.settled {
                return Ok(Some(pose));
            }
        }
        let now = p.robot_now_ns();
        if !parked && now > t_start + PARK_AFTER_NS {
            c.park(set, p, None)?;
            parked = true;
            t_start = p.robot_now_ns();
        }
        if now > t_start + SETTLE_TIMEOUT_NS {
            return Ok(None);
        }
        if wall.elapsed() > Duration::from_secs(WALL_TIMEOUT_S) {
            return Err(format!("no object pose from perception within {WALL_TIMEOUT_S} s of wall time"));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// The pusher's current position (nominal kinematics), from the controller's status.
fn pusher_position(set: &mut RunningSet, p: &mut Ports) -> Result<[f64; 3], String> {
    let wall = Instant::now();
    loop {
        if let Some(s) = p.controller.latest_status() {
            return Ok(s.pusher_nominal);
        }
        keep_alive(set)?;
        if wall.elapsed() > Duration::from_secs(WALL_TIMEOUT_S) {
            return Err("no controller status".into());
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// Puts the object back at the home pose (sim only: a person doing it).
/// Returns the robot time of the reset.
fn reset_object(
    set: &mut RunningSet,
    p: &mut Ports,
    region: &Region,
    object: &ObjectDescription,
    setups: &[PokeSetup],
    rng: &mut SplitMix64,
    id: u64,
) -> Result<u64, String> {
    let mut home = region.home();
    // A pusher that cannot pass over the object must not stand where it is put.
    if !setups[0].lift_over {
        let tip = pusher_position(set, p)?;
        let need = object.circumradius() + setups[0].pusher_radius + 0.01;
        let d = [home[0] - tip[0], home[1] - tip[1]];
        let n = d[0].hypot(d[1]);
        if n < need && tip[2] < object.height() + 0.01 {
            let u = if n > 1e-6 { [d[0] / n, d[1] / n] } else { [1.0, 0.0] };
            home = [
                (tip[0] + u[0] * need).clamp(region.min[0], region.max[0]),
                (tip[1] + u[1] * need).clamp(region.min[1], region.max[1]),
            ];
        }
    }
    let pose = [home[0], home[1], rng.uniform(-PI, PI)];
    let reply = call(&p.reset, SimReset { request_id: id, object_pose: pose }, "object reset", Duration::from_secs(30))?;
    if reply.accepted != 1 {
        return Err(format!("the simulator refused the object reset to {pose:?}"));
    }
    p.poses.settle.clear();
    p.poses.settled = None;
    Ok(reply.tick * 1_000_000)
}

/// Moves the pusher out of the camera's view of the object (the arm between
/// the camera and the object hides its markers): to the corner of the tool's
/// reach box on the robot's side (lowest x), on the y side farther from the
/// object, at the approach height, around the object if it cannot pass over.
fn park(set: &mut RunningSet, p: &mut Ports, setup: &PokeSetup, tool: usize, pose: Option<[f64; 3]>, travel_speed: f64) -> Result<(), String> {
    let o = pose.map(|q| [q[0], q[1]]).unwrap_or(setup.home());
    let corners = [[setup.reach_min[0], setup.reach_max[1]], [setup.reach_min[0], setup.reach_min[1]]];
    let d = |c: [f64; 2]| (c[0] - o[0]).hypot(c[1] - o[1]);
    let target = if d(corners[0]) >= d(corners[1]) { corners[0] } else { corners[1] };
    let tip = pusher_position(set, p)?;
    let z = setup.approach_height;
    let vias = match pose {
        Some(q) => setup.route(q, [tip[0], tip[1]], target).unwrap_or_default(),
        None => Vec::new(),
    };
    let mut goal = PusherGoal {
        goal_id: p.controller.new_goal_id(),
        kind: GoalKind::Polyline.code(),
        tool: tool as u32,
        speed: travel_speed,
        axis: [0.0, 0.0, 1.0],
        ..PusherGoal::default()
    };
    if (tip[0] - target[0]).hypot(tip[1] - target[1]) < 0.01 && tip[2] >= z - 0.005 {
        return Ok(()); // already parked
    }
    let mut pts = vec![[tip[0], tip[1], tip[2].max(z)]];
    pts.extend(vias.iter().map(|v| [v[0], v[1], z]));
    pts.push([target[0], target[1], z]);
    for (k, q) in pts.iter().enumerate() {
        // The tip may stand a fraction of a millimetre outside the box (tracking error).
        for i in 0..3 {
            goal.points[k][i] = q[i].clamp(setup.reach_min[i], setup.reach_max[i]);
        }
    }
    goal.n_points = pts.len() as u32;
    p.controller.send_goal(&goal, Duration::from_secs(30)).map_err(|e| format!("park the pusher: {e}"))?;
    let wall = Instant::now();
    loop {
        keep_alive(set)?;
        p.poses.poll();
        let mut end = None;
        p.controller.poll_status(|s| {
            if s.goal_id == goal.goal_id && end.is_none() {
                match GoalState::from_code(s.goal_state) {
                    Some(GoalState::Done) => end = Some(Ok(())),
                    Some(GoalState::Aborted) => end = Some(Err(format!("parking the pusher aborted (fault bits {:#x})", s.faults))),
                    _ => {}
                }
            }
        });
        if let Some(r) = end {
            return r;
        }
        if wall.elapsed() > Duration::from_secs(WALL_TIMEOUT_S) {
            return Err(format!("parking the pusher: not done within {WALL_TIMEOUT_S} s of wall time"));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// A planned candidate poke.
struct Candidate {
    tool: usize,
    geometry: PokeGeometry,
    uncertainty: f64,
}

/// Plans `(phi, alpha)` with the first tool that reaches it.
fn plan(setups: &[PokeSetup], pose: [f64; 3], phi: f64, alpha: f64, from: [f64; 2]) -> Result<(usize, PokeGeometry), GeometryError> {
    let mut last = None;
    for (i, s) in setups.iter().enumerate() {
        match PokeGeometry::plan(s, pose, phi, alpha, from) {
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
    from: [f64; 2],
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
    let tick = p.gate.latest_state().map(|s| s.tick);
    if let Some(tick) = tick {
        p.gate.hold_at(tick);
    }
    let cfg = SearchConfig { hidden1: [1, 6], hidden2: [1, 4], ensemble_members: 4, seed, threads: 2, ..SearchConfig::default() };
    let result = search(object, records, &cfg);
    p.gate.release();
    let r = result.map_err(|e| e.to_string())?;
    Ok((r.model, t.elapsed().as_secs_f64()))
}

/// What parking needs: the tool in use and the travel speed.
struct Ctx<'a> {
    setups: &'a [PokeSetup],
    tool: usize,
    travel_speed: f64,
    parks: usize,
}

impl Ctx<'_> {
    fn park(&mut self, set: &mut RunningSet, p: &mut Ports, pose: Option<[f64; 3]>) -> Result<(), String> {
        self.parks += 1;
        park(set, p, &self.setups[self.tool], self.tool, pose, self.travel_speed)
    }
}

/// How a sent poke ended.
enum Outcome {
    Done(PokeStatus),
    Aborted(PokeStatus),
}

/// Follows the poke's phases until it is done or aborted, reading poses on the way.
fn follow(set: &mut RunningSet, p: &mut Ports, poke_id: u64) -> Result<Outcome, String> {
    let wall = Instant::now();
    loop {
        keep_alive(set)?;
        p.poses.poll();
        while let Ok(Some(s)) = p.poke_status.receive() {
            let s = *s.payload();
            if s.poke_id != poke_id {
                continue;
            }
            match PokePhase::from_code(s.phase) {
                Some(PokePhase::Done) => return Ok(Outcome::Done(s)),
                Some(PokePhase::Aborted) => return Ok(Outcome::Aborted(s)),
                _ => {}
            }
        }
        if wall.elapsed() > Duration::from_secs(WALL_TIMEOUT_S) {
            return Err(format!("poke {poke_id} not done within {WALL_TIMEOUT_S} s of wall time"));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Waits for the settled pose after the push and measures the response.
fn measure(
    set: &mut RunningSet,
    p: &mut Ports,
    c: &mut Ctx,
    status: &PokeStatus,
    status_pose: [f64; 3],
    travel: f64,
    cfg: &MeasureConfig,
) -> Result<Result<PokeMeasurement, MeasureError>, String> {
    let wall = Instant::now();
    let mut deadline = status.push_end_ns.max(p.robot_now_ns()) + AFTER_TIMEOUT_NS;
    let park_at = p.robot_now_ns() + PARK_AFTER_NS;
    let mut parked = false;
    let mut fresh = true;
    loop {
        if !parked && p.robot_now_ns() > park_at {
            let latest = p.poses.samples.iter().rev().find(|s| s.valid).map(|s| s.pose).unwrap_or(status_pose);
            c.park(set, p, Some(latest))?;
            parked = true;
            deadline = p.robot_now_ns() + AFTER_TIMEOUT_NS;
        }
        if fresh {
            let m = PokeMeasurement::from_samples(&p.poses.samples, status.push_start_ns, status.push_end_ns, travel, cfg);
            match m {
                Err(MeasureError::NotSettledAfter { .. }) if p.robot_now_ns() < deadline => {}
                other => return Ok(other),
            }
        }
        keep_alive(set)?;
        fresh = p.poses.poll();
        if !fresh && p.robot_now_ns() >= deadline {
            fresh = true;
        }
        if wall.elapsed() > Duration::from_secs(WALL_TIMEOUT_S) {
            return Err(format!("robot time did not advance {} s past the push end within {WALL_TIMEOUT_S} s of wall time", AFTER_TIMEOUT_NS / 1_000_000_000));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn flag_names(flags: u32) -> String {
    let names = [
        (quality::VALID, "VALID"),
        (quality::MARKER_LOST, "MARKER_LOST"),
        (quality::NO_CONTACT, "NO_CONTACT"),
        (quality::OUT_OF_REACH, "OUT_OF_REACH"),
        (quality::ABORTED, "ABORTED"),
    ];
    let v: Vec<&str> = names.iter().filter(|(b, _)| flags & b != 0).map(|(_, n)| *n).collect();
    if v.is_empty() { "-".into() } else { v.join("|") }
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
    let start_tick = p.gate.latest_state().map(|s| s.tick);
    let mut model: Option<PokeModel> = None;
    let mut model_at = 0usize;
    let mut resets_in_a_row = 0usize;
    let mut refused_in_a_row = 0usize;
    let mut after_ns = 0u64;
    let mut ctx = Ctx { setups, tool: 0, travel_speed: desc.control.max_tip_speed.min(0.08), parks: 0 };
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
        let tip = pusher_position(set, &mut p)?;
        let Some(c) = choose(setups, pose, [tip[0], tip[1]], model.as_ref(), opts.candidates, &mut rng) else {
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
        let mut req = PokeRequest {
            poke_id,
            tool: c.tool as u32,
            start: g.start,
            direction: g.direction,
            push_length: g.push_length,
            speed,
            push_height: g.push_height,
            approach_height: g.approach_height,
            n_via: g.via.len() as u32,
            ..PokeRequest::default()
        };
        for (k, v) in g.via.iter().enumerate() {
            req.via[k] = *v;
        }
        p.poses.trim_before(p.poses.latest_t_ns.saturating_sub(2_000_000_000));
        let reply = call(&p.poke, req, "poke request", Duration::from_secs(30))?;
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
    if let (Some(a), Some(b)) = (start_tick, p.gate.latest_state().map(|s| s.tick)) {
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
