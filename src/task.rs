//! `poke task`: push an object along waypoints with a learned model (paper Sec. V).
//!
//! Closed loop, one poke at a time:
//! 1. wait for a settled object pose from perception;
//! 2. if the centre is within the task's tolerance of the waypoint being
//!    approached, the waypoint is reached: go on to the next;
//! 3. otherwise plan the poke `(phi, alpha)` whose predicted motion points
//!    from the pose to the waypoint ([`poke_planning::Planner`], several local
//!    starts), with the push length shrinking near the waypoint; choose the
//!    tool that can make it (the one in use if both can);
//! 4. poke, measure the response; with online update on, the observed poke
//!    joins the training data and the model is retrained every few pokes.
//!
//! # What sees what
//!
//! The controller side (steps 1–4) sees the object through perception only.
//! The metrics come from the simulator's ground truth (`poke/sim/ground_truth`),
//! read by a separate evaluation thread ([`TruthRecorder`]) whose data never
//! flow back into planning.

use crate::calibrate::ensure_calibration;
use crate::explore::{load_object, tool_setups};
use crate::poking::*;
use crate::run::{load_robot, CommandError};
use crate::set::{finish, RunningSet, SetOptions};
use crate::task_metrics::TaskMetrics;
use learner::measure::MeasureConfig;
use learner::{json_num, json_str, quality, search, Footprint, PokeDataset, PokeModel, PokeRecord, SearchConfig, Source};
use poke_planning::{
    aim_point, ContactOffset, ContactOffsetConfig, CutReason, LocalCorrection, LocalCorrectionConfig, PokeCandidate,
    PokeGeometry, PokePlan, PokeSetup, Planner, PushWatch, RouteCache, TaskDescription,
};
use poke_runtime::process::{self, Args};
use poke_contract::*;
use poke_description::ObjectDescription;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const USAGE: &str = "\
poke task: push the object along the task's waypoints with a learned model

usage: poke task --task NAME|FILE --model FILE [options]

  --task NAME|FILE     tasks/NAME.toml or a task file (robot, tools, object, waypoints, tolerance, W)
  --model FILE         the object's response model (from `poke train`)
  --calibration FILE   camera calibration (default: DIR/calibration_<robot>.toml, made if missing)
  --out DIR            output directory (default: out/task): task_<name>.json, task_<name>_pokes.csv,
                       task_<name>_truth.csv
  --online-update      retrain the model on the observed pokes while controlling
                       (default: the task file's online_update)
  --retrain-every M    task pokes between online retrainings (default: 10)
  --data-set FILE      exploration data the online update trains on with the task's pokes
  --no-kinematic-error simulation only: the simulated arm matches its nominal model (give a
                       calibration made with `poke calibrate --no-kinematic-error`)
  --no-registration    take the task's table-frame waypoints as robot-frame ones (ignore the
                       calibration's [registration] to the table's reference marks)
  --seed S             seed of the simulated camera's noise and lighting and of the online
                       update's randomness (default: 1); a paced lockstep run is otherwise the
                       same for every seed
  --domain NAME        iceoryx2 domain (default: task)
  --data DIR           directory with robots/ objects/ config/ tasks/
";

/// Measured |(vx, vy)| below which a poke counts as having left the object still.
const NO_MOTION: f64 = 0.05;
/// Half-width (rad) in phi and alpha of the neighbourhood of a poke that left
/// the object still, avoided until the object moves.
const DEAD_POKE_RADIUS: f64 = 0.35;
/// Motion (m, rad) after which the avoided pokes are forgotten.
const DEAD_POKE_MOTION: f64 = 0.003;
const DEAD_POKE_MOTION_RAD: f64 = 0.05;

/// A poke whose push was cut because the object strayed (away from the
/// waypoint or out of the corridor) is avoided, like a dead one, while the
/// object is within this distance (m) and heading (rad) of where it strayed.
const STRAYED_POKE_NEAR: f64 = 0.03;
const STRAYED_POKE_NEAR_RAD: f64 = 0.3;

/// A push that ended at least this much (m) short of its planned length was cut.
const CUT_MARGIN: f64 = 0.001;

/// Pokes in a row that make no progress and end with the object unseen before the task gives up.
const MAX_UNSEEN_IN_A_ROW: usize = 4;
/// Plans in a row that no allowed tool reaches (each followed by parking) before the task fails.
const MAX_UNREACHABLE_IN_A_ROW: usize = 3;
/// Pokes that do not bring the object [`PROGRESS_MIN`] closer to the
/// waypoint (its perceived distance, with a heading error counted as the arc
/// it moves the object's corners) before the task stops: the object is where
/// no reachable poke moves it toward the waypoint. (20 stopped a `square` run
/// that stood 28 pokes at a corner by the PA-10's reach edge and then went
/// on to reach every corner.)
const MAX_POKES_WITHOUT_PROGRESS: usize = 40;
const PROGRESS_MIN: f64 = 0.002;

/// Settings of a task run.
pub struct TaskOptions {
    /// The task.
    pub task: TaskDescription,
    /// The model file.
    pub model: PathBuf,
    /// Calibration file (`None`: `out/calibration_<robot>.toml`, made if missing).
    pub calibration: Option<PathBuf>,
    /// Output directory.
    pub out: PathBuf,
    /// Online model update.
    pub online_update: bool,
    /// Task pokes between online retrainings.
    pub retrain_every: usize,
    /// Exploration data for the online update.
    pub data_set: Option<PathBuf>,
    /// Seed.
    pub seed: u64,
    /// Use the calibration's registration to the table frame (if it has one).
    pub registration: bool,
    /// Domain, data directory (robot and object are the task's).
    pub set: SetOptions,
}

/// One poke of the task.
#[derive(Debug, Clone)]
pub struct TaskPoke {
    /// Simulated time of the push start, s.
    pub t_s: f64,
    /// Tool used.
    pub tool: usize,
    /// Perceived pose before the poke.
    pub pose: [f64; 3],
    /// The plan.
    pub plan: PokePlan,
    /// Travel after the planned contact, m: as commanded, or up to the cut.
    pub push_length: f64,
    /// Why the push was ended early, if it was.
    pub cut: Option<CutReason>,
    /// Planning time, µs of this thread's CPU time (the computation's cost;
    /// on 2 shared cores the wall time also holds waits for a CPU).
    pub plan_us: f64,
    /// Planning wall time, µs.
    pub plan_wall_us: f64,
}

/// What a task run did.
#[derive(Debug, Clone)]
pub struct TaskResult {
    /// Task name.
    pub name: String,
    /// Robot name.
    pub robot: String,
    /// Object name.
    pub object: String,
    /// Valid exploratory pokes behind the model.
    pub model_pokes: usize,
    /// Waypoints of the task.
    pub waypoints: usize,
    /// Waypoints reached.
    pub waypoints_reached: usize,
    /// Per reached waypoint, the true distance when declared reached, m.
    pub waypoint_errors: Vec<f64>,
    /// Per reached waypoint with a heading, the true heading error when declared reached, rad.
    pub heading_errors: Vec<f64>,
    /// Mean path error, m (ground truth).
    pub mean_path_error: f64,
    /// Max path error, m (ground truth).
    pub max_path_error: f64,
    /// The pokes.
    pub pokes: Vec<TaskPoke>,
    /// Online retrainings done.
    pub retrainings: usize,
    /// Simulated time, s.
    pub sim_s: f64,
    /// Wall time, s (without calibration).
    pub wall_s: f64,
    /// Why the task stopped early, if it did.
    pub failure: Option<String>,
    /// The true object path, for the figures.
    pub metrics: TaskMetrics,
    /// Waypoint polyline (start, then waypoints).
    pub polyline: Vec<[f64; 2]>,
}

impl TaskResult {
    /// Largest waypoint error, m (NaN if none reached).
    pub fn max_waypoint_error(&self) -> f64 {
        self.waypoint_errors.iter().copied().fold(f64::NAN, f64::max)
    }

    fn median(&self, of: fn(&TaskPoke) -> f64) -> f64 {
        let mut v: Vec<f64> = self.pokes.iter().map(of).collect();
        v.sort_by(|a, b| a.total_cmp(b));
        if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
    }

    /// Median planning time per poke, µs of CPU time (NaN without pokes).
    pub fn plan_median_us(&self) -> f64 {
        self.median(|p| p.plan_us)
    }

    /// The result as a JSON object (the keys of `summary.json`'s `tasks` entries, and more).
    pub fn to_json(&self) -> String {
        let f = json_num;
        let median_plan = self.plan_median_us();
        let median_plan_wall = self.median(|p| p.plan_wall_us);
        let n_tools = self.pokes.iter().map(|p| p.tool + 1).max().unwrap_or(0);
        let tools: Vec<String> =
            (0..n_tools).map(|t| self.pokes.iter().filter(|p| p.tool == t).count().to_string()).collect();
        format!(
            "{{\"name\": {}, \"robot\": {}, \"object\": {}, \"model_pokes\": {}, \"waypoints\": {}, \"waypoints_reached\": {}, \"max_waypoint_error_m\": {}, \"waypoint_errors_m\": [{}], \"heading_errors_deg\": [{}], \"mean_path_error_m\": {}, \"max_path_error_m\": {}, \"pokes\": {}, \"pokes_per_tool\": [{}], \"cut_pokes\": {}, \"online_retrainings\": {}, \"plan_median_us\": {}, \"plan_wall_median_us\": {}, \"sim_s\": {}, \"wall_s\": {}, \"failure\": {}}}",
            json_str(&self.name),
            json_str(&self.robot),
            json_str(&self.object),
            self.model_pokes,
            self.waypoints,
            self.waypoints_reached,
            f(self.max_waypoint_error()),
            self.waypoint_errors.iter().map(|e| f(*e)).collect::<Vec<_>>().join(", "),
            self.heading_errors.iter().map(|e| f(e.to_degrees())).collect::<Vec<_>>().join(", "),
            f(self.mean_path_error),
            f(self.max_path_error),
            self.pokes.len(),
            tools.join(", "),
            self.pokes.iter().filter(|p| p.cut.is_some()).count(),
            self.retrainings,
            f(median_plan),
            f(median_plan_wall),
            f(self.sim_s),
            f(self.wall_s),
            self.failure.as_deref().map_or("null".into(), json_str)
        )
    }
}

/// `poke task ARGS`.
pub fn main(argv: Vec<String>) -> Result<(), CommandError> {
    if crate::run::print_help_if_asked(&argv, USAGE) {
        return Ok(());
    }
    let opts = parse(argv).map_err(CommandError::Usage)?;
    let r = run_task(&opts).map_err(CommandError::Failed)?;
    print_task(&r);
    if r.failure.is_some() || r.waypoints_reached < r.waypoints {
        return Err(CommandError::Failed(format!(
            "task {}: {} of {} waypoints reached{}",
            r.name,
            r.waypoints_reached,
            r.waypoints,
            r.failure.as_ref().map(|f| format!(" ({f})")).unwrap_or_default()
        )));
    }
    Ok(())
}

/// Finds a task by name under `DATA/tasks/` or as a path.
pub fn load_task(name: &str, data: Option<String>) -> Result<TaskDescription, String> {
    let path = if name.ends_with(".toml") || name.contains('/') {
        PathBuf::from(name)
    } else {
        process::data_root(data).join("tasks").join(format!("{name}.toml"))
    };
    TaskDescription::load(&path).map_err(|e| format!("{}: {e}", path.display()))
}

fn parse(argv: Vec<String>) -> Result<TaskOptions, String> {
    let mut a = Args::parse(argv, &["--online-update", "--no-kinematic-error", "--no-registration"]).map_err(|e| e.to_string())?;
    let e = |x: process::ArgError| x.to_string();
    let data = a.value("--data");
    let task = match a.value("--task") {
        Some(t) => load_task(&t, data.clone())?,
        None => return Err("--task NAME|FILE is required".into()),
    };
    let model = PathBuf::from(a.value("--model").ok_or("--model FILE is required (made by `poke train`)")?);
    let domain = match a.value("--domain") {
        Some(d) => Domain::new(&d).map_err(|e| e.to_string())?,
        None => Domain::new("task").unwrap(),
    };
    let mut set = SetOptions::new(domain);
    set.data = data;
    if a.flag("--no-kinematic-error") {
        set.sim_args.push("--no-kinematic-error".into());
    }
    // The online update retrains on the exploration data plus the task's
    // pokes: without the data it would retrain on a handful of pokes.
    let data_set = a.value("--data-set").map(PathBuf::from);
    let online_update = match (a.flag("--online-update"), task.online_update, &data_set) {
        (true, _, None) => return Err("--online-update needs --data-set FILE (the exploration data the model was trained on)".into()),
        (false, true, None) => {
            eprintln!("poke task: task {} asks for the online update; it stays off without --data-set FILE", task.name);
            false
        }
        (flag, file, _) => flag || file,
    };
    let retrain_every = a.parsed("--retrain-every", 10usize, "an integer 1..=1000", |m| (1..=1000).contains(&m)).map_err(e)?;
    let seed = a.parsed("--seed", 1u64, "an unsigned integer", |_| true).map_err(e)?;
    let opts = TaskOptions {
        model,
        calibration: a.value("--calibration").map(PathBuf::from),
        out: PathBuf::from(a.value("--out").unwrap_or_else(|| "out/task".into())),
        online_update,
        retrain_every,
        data_set,
        seed,
        registration: !a.flag("--no-registration"),
        set,
        task,
    };
    a.finish().map_err(|x| x.to_string())?;
    Ok(opts)
}

/// Prints the result table of one task.
pub fn print_task(r: &TaskResult) {
    let mm = |x: f64| x * 1000.0;
    println!(
        "poke task {} ({} on {}): {}/{} waypoints reached in {} pokes; waypoint error max {:.1} mm; path error mean {:.1} mm, max {:.1} mm; simulated {:.1} s, wall {:.1} s{}",
        r.name,
        r.object,
        r.robot,
        r.waypoints_reached,
        r.waypoints,
        r.pokes.len(),
        mm(r.max_waypoint_error()),
        mm(r.mean_path_error),
        mm(r.max_path_error),
        r.sim_s,
        r.wall_s,
        r.failure.as_ref().map(|f| format!("; stopped: {f}")).unwrap_or_default()
    );
}

/// The evaluation thread: subscribes to the simulator's ground truth and
/// samples the true object pose at camera rate (every 33rd tick) into
/// [`TaskMetrics`]. Nothing it reads reaches the planner.
struct TruthRecorder {
    metrics: Arc<Mutex<TaskMetrics>>,
    latest: Arc<Mutex<Option<GroundTruth>>>,
    /// The ticks from which each next waypoint is the target: a sample's
    /// target is the number of them at or before its tick, so a late-read
    /// sample is labelled as it would have been on time.
    target_from: Arc<Mutex<Vec<u64>>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<Result<(), String>>>,
}

/// Ticks between ground-truth samples of the path (1 kHz ticks; ~30 Hz).
const TRUTH_DECIMATION: u64 = 33;

impl TruthRecorder {
    fn start(domain: &Domain, polyline: Vec<[f64; 2]>) -> Result<Self, String> {
        let metrics = Arc::new(Mutex::new(TaskMetrics::new(polyline)));
        let latest = Arc::new(Mutex::new(None));
        let target_from = Arc::new(Mutex::new(Vec::<u64>::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let (m, l, t, s, d) = (metrics.clone(), latest.clone(), target_from.clone(), stop.clone(), domain.clone());
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || -> Result<(), String> {
            let node = match create_node(&d, "poke_task_evaluation") {
                Ok(n) => n,
                Err(e) => {
                    let _ = ready_tx.send(Err(e.to_string()));
                    return Ok(());
                }
            };
            let sub = match ground_truth(&node).map_err(|e| e.to_string()).and_then(|t| {
                t.subscriber_builder().create().map_err(|e| format!("ground truth subscriber: {e:?}"))
            }) {
                Ok(s) => s,
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                    return Ok(());
                }
            };
            let _ = ready_tx.send(Ok(()));
            while !s.load(Ordering::Relaxed) {
                let mut any = false;
                while let Ok(Some(g)) = sub.receive() {
                    let g = *g.payload();
                    any = true;
                    if g.tick % TRUTH_DECIMATION == 0 {
                        let target = t.lock().map_or(0, |from| from.iter().filter(|&&k| k <= g.tick).count());
                        if let Ok(mut m) = m.lock() {
                            m.sample_with(g.stamp.t_ns as f64 * 1e-9, g.object_pose, target, g.object_z, g.in_contact == 1, g.pusher);
                        }
                    }
                    if let Ok(mut l) = l.lock() {
                        *l = Some(g);
                    }
                }
                if !any {
                    std::thread::sleep(Duration::from_micros(500));
                }
            }
            Ok(())
        });
        match ready_rx.recv_timeout(Duration::from_secs(30)) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(format!("evaluation thread: {e}")),
            Err(_) => return Err("evaluation thread did not start".into()),
        }
        Ok(TruthRecorder { metrics, latest, target_from, stop, thread: Some(thread) })
    }

    fn latest(&self) -> Option<GroundTruth> {
        self.latest.lock().ok().and_then(|g| *g)
    }

    /// The ground truth of `tick` (the tick the simulator is parked at), once
    /// the thread has read that far; the latest one after 5 s of wall time.
    fn at(&self, tick: u64) -> Option<GroundTruth> {
        let wall = Instant::now();
        loop {
            let g = self.latest();
            if g.is_some_and(|g| g.tick >= tick) || wall.elapsed() > Duration::from_secs(5) {
                return g;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }

    /// The next waypoint is the target from `tick` on.
    fn next_target_from(&self, tick: u64) {
        if let Ok(mut from) = self.target_from.lock() {
            from.push(tick);
        }
    }

    fn finish(mut self) -> TaskMetrics {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.metrics.lock().map(|m| m.clone()).unwrap_or_else(|e| e.into_inner().clone())
    }
}

/// The tool setups with the push travel set to `travel`.
fn with_travel(setups: &[PokeSetup], travel: f64) -> Vec<PokeSetup> {
    setups
        .iter()
        .map(|s| {
            let mut s = s.clone();
            s.config.travel_after_contact = travel;
            s
        })
        .collect()
}

/// The planner's reachability hook: whether an allowed tool can make the
/// candidate poke with the object at `pose`, each tool's approach starting at `from`.
/// `caches[t]`: tool `t`'s routes with the object at `pose`.
fn any_tool_reaches(
    setups: &[PokeSetup],
    allowed: &[usize],
    pose: [f64; 3],
    from: &[[f64; 2]],
    caches: &[RouteCache],
    c: &PokeCandidate,
) -> bool {
    allowed.iter().any(|&t| PokeGeometry::plan_cached(&setups[t], pose, c.phi, c.alpha, from[t], &caches[t]).is_ok())
}

/// The first allowed tool (the current one first) that can make the poke.
fn pick_tool(
    setups: &[PokeSetup],
    allowed: &[usize],
    current: usize,
    pose: [f64; 3],
    phi: f64,
    alpha: f64,
    from: &[[f64; 2]],
) -> Option<(usize, PokeGeometry)> {
    let order = std::iter::once(current).chain(allowed.iter().copied().filter(|&t| t != current));
    for t in order {
        if !allowed.contains(&t) {
            continue;
        }
        if let Ok(g) = PokeGeometry::plan(&setups[t], pose, phi, alpha, from[t]) {
            return Some((t, g));
        }
    }
    None
}

/// The task with its start, waypoints and headings (given in the table's
/// frame) taken into the robot's frame through the inverse registration.
fn in_robot_frame(task: &TaskDescription, r: &perception::Registration) -> Result<TaskDescription, String> {
    let to_robot = |p: [f64; 2]| r.to_robot(p).ok_or_else(|| "the calibration's registration is singular".to_string());
    let mut t = task.clone();
    let s = to_robot([task.start[0], task.start[1]])?;
    t.start = [s[0], s[1], task.start[2] - r.rotation()];
    for w in t.waypoints.iter_mut() {
        *w = to_robot(*w)?;
    }
    if let Some(h) = t.headings.as_mut() {
        for x in h.iter_mut() {
            *x -= r.rotation();
        }
    }
    Ok(t)
}

fn write_text(path: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// Runs one task: starts the set with the object at the task's start, pushes
/// it along the waypoints, stops the set, writes the outputs.
pub fn run_task(opts: &TaskOptions) -> Result<TaskResult, String> {
    let task = &opts.task;
    let mut set_opts = opts.set.clone();
    set_opts.robot = task.robot.clone();
    set_opts.object = task.object.clone();
    set_opts.lockstep = true;
    set_opts.paced = true;
    set_opts.full_set = true;
    set_opts.camera = true;
    let desc = load_robot(&set_opts)?;
    let object: ObjectDescription = load_object(&set_opts)?;
    let mut model = PokeModel::load(&opts.model).map_err(|e| format!("--model {}: {e}", opts.model.display()))?;
    if model.object != object.name() {
        return Err(format!(
            "--model {}: a model of object {:?}, but task {} moves {:?}",
            opts.model.display(),
            model.object,
            task.name,
            object.name()
        ));
    }
    let model_pokes = model.meta.n_pokes;
    let setups = tool_setups(&desc, &object)?;
    let allowed: Vec<usize> = if task.tools.is_empty() {
        (0..desc.tools.len()).collect()
    } else {
        task.tools
            .iter()
            .map(|n| {
                desc.tools.iter().position(|t| &t.name == n).ok_or_else(|| {
                    format!(
                        "task {}: tool {n:?} is not a tool of {} (tools: {})",
                        task.name,
                        desc.name,
                        desc.tools.iter().map(|t| t.name.as_str()).collect::<Vec<_>>().join(", ")
                    )
                })
            })
            .collect::<Result<_, _>>()?
    };
    let footprint = Footprint { vertices: object.vertices().to_vec() };
    let planner = Planner::new(&footprint, task.planner.clone()).map_err(|e| format!("task {}: {e}", task.name))?;
    std::fs::create_dir_all(&opts.out).map_err(|e| format!("cannot create {}: {e}", opts.out.display()))?;
    let calibration = ensure_calibration(&opts.calibration, &opts.out, &set_opts, 8)?;
    // The waypoints are in the table's frame; perception reports the robot's.
    let registration = match opts.registration {
        true => perception::Calibration::load(&calibration).map_err(|e| format!("{}: {e}", calibration.display()))?.registration,
        false => None,
    };
    let robot_task = match &registration {
        Some(r) => {
            let t = in_robot_frame(task, r)?;
            println!(
                "poke task {}: waypoints in the robot's frame through the calibration's registration to the table ({} marks, residual {:.1} mm RMS): {}",
                task.name,
                r.n_marks,
                r.rms_m * 1e3,
                t.waypoints.iter().map(|w| format!("[{:.3}, {:.3}]", w[0], w[1])).collect::<Vec<_>>().join(", ")
            );
            t
        }
        None => task.clone(),
    };
    let mut training: Vec<PokeRecord> = match &opts.data_set {
        Some(p) if opts.online_update => PokeDataset::load(p).map_err(|e| format!("--data-set {}: {e}", p.display()))?,
        _ => Vec::new(),
    };

    set_opts.perception_args = vec!["--calibration".into(), calibration.display().to_string()];
    set_opts
        .sim_args
        .extend(["--object-pose".to_string(), format!("{},{},{}", task.start[0], task.start[1], task.start[2])]);
    // The seed varies the camera's pixel noise and lighting: a paced run is
    // otherwise the same for every seed (the planner draws nothing).
    set_opts.sim_args.extend(["--seed".to_string(), opts.seed.to_string()]);
    let wall = Instant::now();
    let mut set = RunningSet::start(&set_opts, Duration::from_secs(30))?;
    let truth = TruthRecorder::start(&set.domain, task.polyline())?;
    let pokes_path = opts.out.join(format!("task_{}_pokes.csv", task.name));
    let mut pokes_file =
        std::fs::File::create(&pokes_path).map_err(|e| format!("cannot create {}: {e}", pokes_path.display()))?;
    let _ = writeln!(
        pokes_file,
        "n,t_s,target,tool,x,y,heading,phi,alpha,push_length,pred_vx,pred_vy,pred_omega,vx,vy,omega,flags,plan_us,offset_x,offset_y,contact_lag,cut"
    );
    let mut result = TaskResult {
        name: task.name.clone(),
        robot: desc.name.clone(),
        object: object.name().to_string(),
        model_pokes,
        waypoints: task.waypoints.len(),
        waypoints_reached: 0,
        waypoint_errors: Vec::new(),
        heading_errors: Vec::new(),
        mean_path_error: f64::NAN,
        max_path_error: f64::NAN,
        pokes: Vec::new(),
        retrainings: 0,
        sim_s: 0.0,
        wall_s: 0.0,
        failure: None,
        metrics: TaskMetrics::new(Vec::new()),
        polyline: task.polyline(),
    };
    println!(
        "poke task {}: set ready in {:.1} s ({} on {}, {} waypoints, tolerance {:.1} mm, W = {:?}, model of {} pokes{}{})",
        task.name,
        wall.elapsed().as_secs_f64(),
        object.name(),
        desc.name,
        task.waypoints.len(),
        task.tolerance * 1000.0,
        task.planner.weights,
        model_pokes,
        if opts.online_update { ", online update on" } else { "" },
        if task.local_correction { ", local correction on" } else { "" }
    );
    let outcome = control_loop(
        &mut set,
        opts,
        &robot_task,
        &desc,
        &setups,
        &allowed,
        &planner,
        &mut model,
        &mut training,
        &truth,
        &mut pokes_file,
        &mut result,
        wall,
    );
    let metrics = truth.finish();
    let report = set.shutdown();
    let report = finish(set, report);
    if !report.leftovers.is_empty() {
        eprintln!("poke task: {} shared-memory leftovers in domain {}", report.leftovers.len(), set_opts.domain);
    }
    let interrupted = matches!(&outcome, Err(e) if e == "interrupted");
    if let Err(e) = outcome {
        result.failure = Some(e);
    }
    result.wall_s = wall.elapsed().as_secs_f64();
    result.mean_path_error = metrics.mean_path_error();
    result.max_path_error = metrics.max_path_error();
    if let (Some(a), Some(b)) = (metrics.samples.first(), metrics.samples.last()) {
        result.sim_s = b.t_s - a.t_s;
    }
    result.waypoint_errors = metrics.waypoint_errors.clone();
    result.metrics = metrics;
    let truth_path = opts.out.join(format!("task_{}_truth.csv", task.name));
    let mut csv = String::from("t_s,target,x,y,heading,path_error,z,in_contact,pusher_x,pusher_y,pusher_z\n");
    for s in &result.metrics.samples {
        csv.push_str(&format!(
            "{:.3},{},{:.5},{:.5},{:.5},{:.5},{:.5},{},{:.5},{:.5},{:.5}\n",
            s.t_s, s.target, s.pose[0], s.pose[1], s.pose[2], s.path_error, s.z, s.in_contact as u8, s.pusher[0], s.pusher[1], s.pusher[2]
        ));
    }
    write_text(&truth_path, &csv)?;
    write_text(&opts.out.join(format!("task_{}.json", task.name)), &(result.to_json() + "\n"))?;
    if interrupted {
        // Everything measured so far is on disk; the caller stops.
        return Err("interrupted".into());
    }
    Ok(result)
}

#[allow(clippy::too_many_arguments)]
fn control_loop(
    set: &mut RunningSet,
    opts: &TaskOptions,
    task: &TaskDescription,
    desc: &poke_description::RobotDescription,
    setups: &[PokeSetup],
    allowed: &[usize],
    planner: &Planner,
    model: &mut PokeModel,
    training: &mut Vec<PokeRecord>,
    truth: &TruthRecorder,
    pokes_file: &mut std::fs::File,
    result: &mut TaskResult,
    wall: Instant,
) -> Result<(), String> {
    let mcfg = MeasureConfig::default();
    let mut p = open_ports(set, &mcfg)?;
    let speed = task.speed.min(desc.control.max_tip_speed);
    let id_base = (std::process::id() as u64) << 32 | 0x8000_0000;
    let mut next_id = 0u64;
    let mut ctx = Ctx::new(desc, setups, allowed[0])?;
    let mut after_ns = 0u64;
    let mut target = 0usize;
    let mut unseen = 0usize;
    let mut unreachable = 0usize;
    let mut since_retrain = 0usize;
    // Pokes that left the object where it was, at the pose they were planned
    // for: the planner avoids their neighbourhood until the object moves.
    // The tools' reach for the planner's reachability hook: at the longest
    // push first; if no poke is reachable so, at the shortest (the push is
    // then cut to what the tool reaches, below).
    let longest = with_travel(setups, planner.config().push_max);
    let shortest = with_travel(setups, planner.config().push_min);
    let mut dead: Vec<(f64, f64)> = Vec::new();
    // Pokes cut because the object strayed, with the pose they were planned at.
    let mut strayed: Vec<([f64; 3], (f64, f64))> = Vec::new();
    // The pusher meets the object later or earlier than planned where the
    // camera calibration cannot absorb the arm's error: learnt from the pokes.
    let mut ocfg = ContactOffsetConfig::default();
    // No larger than the descent's clearance of any tool (see its docs).
    ocfg.max = setups.iter().map(|s| s.config.min_clearance).fold(ocfg.max, f64::min);
    let mut offset = ContactOffset::new(ocfg);
    // The residuals of this task's pokes, if the task asks for them.
    let mut local = LocalCorrection::new(LocalCorrectionConfig::default()).map_err(|e| e.to_string())?;
    let mut dead_at = [f64::NAN; 3];
    // (target, its least remaining distance, pokes since that improved).
    let mut progress = (usize::MAX, f64::INFINITY, 0usize);
    while target < task.waypoints.len() {
        keep_alive(set)?;
        let Some(pose) = wait_settled(set, &mut p, after_ns, &mut ctx)? else {
            unseen += 1;
            if unseen >= MAX_UNSEEN_IN_A_ROW {
                return Err(format!("the object was not seen settled {unseen} times in a row"));
            }
            ctx.park(set, &mut p, None)?;
            after_ns = p.poses.latest_t_ns;
            continue;
        };
        unseen = 0;
        let truth_now = truth.at(p.tick()).map(|g| g.object_pose).unwrap_or([f64::NAN; 3]);
        let wp = task.waypoints[target];
        let want_heading = task.headings.as_ref().map(|h| h[target]);
        let dist = (wp[0] - pose[0]).hypot(wp[1] - pose[1]);
        let dheading = want_heading.map_or(0.0, |h| learner::angles::wrap_pi(h - pose[2]));
        if dist <= task.tolerance && dheading.abs() <= task.heading_tolerance {
            // Evaluation: the true pose against the waypoint in the table's frame.
            let gt = truth.at(p.tick()).map(|g| g.object_pose).unwrap_or([f64::NAN; 3]);
            let table_wp = opts.task.waypoints[target];
            let true_err = (gt[0] - table_wp[0]).hypot(gt[1] - table_wp[1]);
            if let Ok(mut m) = truth.metrics.lock() {
                m.reached(target, gt);
            }
            if let Some(h) = opts.task.headings.as_ref().map(|h| h[target]) {
                result.heading_errors.push(learner::angles::wrap_pi(h - gt[2]).abs());
            }
            result.waypoints_reached += 1;
            println!(
                "  waypoint {}/{} [{:.3}, {:.3}] reached after {} pokes: perceived {:.1} mm away, truly {:.1} mm (wall {:.1} s)",
                target + 1,
                task.waypoints.len(),
                wp[0],
                wp[1],
                result.pokes.len(),
                dist * 1000.0,
                true_err * 1000.0,
                wall.elapsed().as_secs_f64()
            );
            target += 1;
            truth.next_target_from(p.tick() + 1);
            continue;
        }
        let remaining = dist.hypot(setups[0].circumradius * dheading);
        if progress.0 != target || remaining < progress.1 - PROGRESS_MIN {
            progress = (target, remaining, 0);
        } else if progress.2 >= MAX_POKES_WITHOUT_PROGRESS {
            return Err(format!(
                "{} pokes without bringing the object {:.0} mm closer to waypoint {}: it is at [{:.3}, {:.3}], {:.1} mm away (best {:.1} mm); no reachable poke moved it there",
                progress.2,
                PROGRESS_MIN * 1e3,
                target + 1,
                pose[0],
                pose[1],
                remaining * 1e3,
                progress.1 * 1e3
            ));
        }
        if result.pokes.len() >= task.max_pokes {
            return Err(format!("max_pokes = {} reached before waypoint {}", task.max_pokes, target + 1));
        }
        let from = ctx.froms(set, &mut p)?;
        // Plan with the reachability of the allowed tools at a nominal push length.
        let (t0, cpu0) = (Instant::now(), poke_runtime::time::thread_cpu_ns());
        let moved = (pose[0] - dead_at[0]).hypot(pose[1] - dead_at[1]) > DEAD_POKE_MOTION
            || (learner::angles::wrap_pi(pose[2] - dead_at[2])).abs() > DEAD_POKE_MOTION_RAD;
        if moved {
            dead.clear();
        }
        strayed.retain(|(at, _)| {
            (pose[0] - at[0]).hypot(pose[1] - at[1]) < STRAYED_POKE_NEAR && learner::angles::wrap_pi(pose[2] - at[2]).abs() < STRAYED_POKE_NEAR_RAD
        });
        let near_dead = |phi: f64, alpha: f64| {
            dead.iter().chain(strayed.iter().map(|(_, pa)| pa)).any(|&(p, a)| {
                learner::angles::wrap_pi(phi - p).abs() < DEAD_POKE_RADIUS && learner::angles::wrap_pi(alpha - a).abs() < DEAD_POKE_RADIUS
            })
        };
        // The contact geometry is planned where the pusher will meet the object.
        let d = offset.offset();
        let at = [pose[0] + d[0], pose[1] + d[1], pose[2]];
        let caches: Vec<RouteCache> = setups.iter().map(|_| RouteCache::new(at)).collect();
        let reach_with =
            |sized: &[PokeSetup], c: &PokeCandidate| !near_dead(c.phi, c.alpha) && any_tool_reaches(sized, allowed, at, &from, &caches, c);
        // Follow the segment from the previous waypoint (the start for the first).
        let seg_from = if target == 0 { [task.start[0], task.start[1]] } else { task.waypoints[target - 1] };
        let aim = aim_point(seg_from, wp, [pose[0], pose[1]], task.lookahead);
        let corrected = local.corrected(&*model);
        let (mut plan, mut push) = planner
            .plan_towards_pose(&corrected, pose, aim, want_heading, |c| reach_with(&longest, c))
            .map_err(|e| format!("planning: {e}"))?;
        if !plan.reachable {
            (plan, push) = planner
                .plan_towards_pose(&corrected, pose, aim, want_heading, |c| reach_with(&shortest, c))
                .map_err(|e| format!("planning: {e}"))?;
        }
        let plan_us = (poke_runtime::time::thread_cpu_ns() - cpu0) as f64 * 1e-3;
        let plan_wall_us = t0.elapsed().as_secs_f64() * 1e6;
        // The push with the expected contact delay added; if its end leaves
        // every tool's reach, the push as planned, then shorter ones down to
        // the shortest.
        let push_min = planner.config().push_min;
        let picked = [push + offset.extra_travel(), push, 0.75 * push, 0.5 * push, 0.25 * push, push_min]
            .iter()
            .filter(|&&travel| travel >= push_min)
            .find_map(|&travel| pick_tool(&with_travel(setups, travel), allowed, ctx.tool, at, plan.phi, plan.alpha, &from));
        let Some((tool, g)) = picked else {
            // Nothing reachable from here: the way around the object depends
            // on where the pusher stands. Park (alternately at the two
            // corners) and plan again; give up after a few tries.
            unreachable += 1;
            if unreachable > MAX_UNREACHABLE_IN_A_ROW {
                return Err(format!(
                    "no allowed tool reaches the planned poke (phi {:.1} deg, alpha {:.1} deg) with the object at [{:.3}, {:.3}]",
                    plan.phi.to_degrees(),
                    plan.alpha.to_degrees(),
                    pose[0],
                    pose[1]
                ));
            }
            println!("  no tool reaches a poke from here: parking and planning again");
            ctx.park_attempt(set, &mut p, Some(pose), unreachable - 1)?;
            after_ns = 0;
            continue;
        };
        unreachable = 0;
        if tool != ctx.tool {
            // The new tool's approach starts where its tip is and is routed
            // around the object with every tip of the hand kept clear of it.
            println!("  tool {} -> {} (the planned poke is out of the current tool's reach)", desc.tools[ctx.tool].name, desc.tools[tool].name);
            ctx.tool = tool;
        }
        next_id += 1;
        let reply = send_poke(&mut p, &g, tool, speed, id_base + next_id)?;
        if reply.accepted != 1 {
            return Err(format!(
                "poke refused: {:?} (value {}, limit {})",
                PokeRejection::from_code(reply.reason),
                reply.value,
                reply.limit
            ));
        }
        // The push ends early once the object, as perceived, has moved as
        // far as the waypoint was, moves away from it, or strays out of the
        // task's corridor.
        // A task that also turns the object pokes it near the waypoint: there
        // only the corridor rule applies.
        let max_move = task.headings.is_none().then_some(dist);
        let watch = PushWatch::new(seg_from, wp, [pose[0], pose[1]], max_move, task.corridor);
        let mut why = None;
        let (outcome, cut_sent) = follow_watching(set, &mut p, id_base + next_id, |s| {
            why = watch.should_cut([s.pose[0], s.pose[1]]);
            why.is_some()
        })?;
        let mut cut = false;
        let (flags, response, status, travel) = match outcome {
            Outcome::Aborted(s) => (quality::ABORTED, [f64::NAN; 3], s, g.travel_after_contact),
            Outcome::Done(s) => {
                // How far the push went, from its phase's duration.
                let seconds = s.push_end_ns.saturating_sub(s.push_start_ns) as f64 * 1e-9;
                let pushed = poke_kinematics::push_travel(g.push_length, speed, seconds);
                // A cut that came after the push had ended changed nothing.
                cut = cut_sent && pushed < g.push_length - CUT_MARGIN;
                let after_contact = if cut { pushed - g.gap } else { g.travel_after_contact };
                let push_min = planner.config().push_min;
                match measure(set, &mut p, &mut ctx, &s, pose, after_contact.clamp(push_min, g.travel_after_contact), &mcfg)? {
                    // Cut before (nearly) the planned contact: the response per
                    // travel after contact is not defined; kept, but not valid.
                    Ok(m) if after_contact < push_min => (m.flags & !quality::VALID, m.response, s, after_contact.max(0.0)),
                    Ok(m) => (m.flags, m.response, s, after_contact),
                    Err(_) => (quality::MARKER_LOST, [f64::NAN; 3], s, after_contact.max(0.0)),
                }
            }
        };
        let why = if cut { why } else { None };
        if matches!(why, Some(CutReason::Away | CutReason::Corridor)) {
            strayed.push((pose, (plan.phi, plan.alpha)));
        }
        let cut_why = why.map_or("", CutReason::as_str);
        after_ns = p.poses.latest_t_ns;
        if flags & quality::VALID != 0 {
            if response[0].hypot(response[1]) < NO_MOTION {
                offset.missed(g.direction, plan.alpha);
            } else {
                offset.observe(g.direction, g.gap, &p.poses.samples, pose, status.push_start_ns, status.push_end_ns, speed);
            }
        }
        if flags & quality::VALID != 0 && response[0].hypot(response[1]) < NO_MOTION {
            if dead.is_empty() {
                dead_at = pose;
            }
            dead.push((plan.phi, plan.alpha));
        }
        if task.local_correction && flags & quality::VALID != 0 {
            // Against the model's own prediction: plan.predicted is corrected.
            let _ = local.observe(plan.phi, plan.alpha, model.predict(plan.phi, plan.alpha), response);
        }
        let tp = TaskPoke {
            t_s: status.push_start_ns as f64 * 1e-9,
            tool,
            pose,
            plan,
            push_length: travel,
            cut: why,
            plan_us,
            plan_wall_us,
        };
        let _ = writeln!(
            pokes_file,
            "{},{:.3},{},{},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.4},{:.4},{:.3},{:.4},{:.4},{:.3},{},{:.0},{:.4},{:.4},{:.4},{}",
            result.pokes.len() + 1,
            tp.t_s,
            target,
            tool,
            pose[0],
            pose[1],
            pose[2],
            plan.phi,
            plan.alpha,
            tp.push_length,
            plan.predicted[0],
            plan.predicted[1],
            plan.predicted[2],
            response[0],
            response[1],
            response[2],
            flags,
            plan_us,
            d[0],
            d[1],
            offset.lag(),
            cut_why
        );
        let _ = pokes_file.flush();
        println!(
            "  poke {:>3} -> waypoint {}: object [{:.3}, {:.3}, {:5.1} deg] (true [{:.3}, {:.3}], evaluation only) {:.1} mm away; phi {:6.1} deg, alpha {:6.1} deg, push {:.1} mm{}, tool {}, predicted direction error {:.1} deg; measured [{:.3}, {:.3}, {:.2}] (plan {:.0} us CPU)",
            result.pokes.len() + 1,
            target + 1,
            pose[0],
            pose[1],
            pose[2].to_degrees(),
            truth_now[0],
            truth_now[1],
            dist * 1000.0,
            plan.phi.to_degrees(),
            plan.alpha.to_degrees(),
            tp.push_length * 1000.0,
            if cut_why.is_empty() { String::new() } else { format!(" (cut: {cut_why})") },
            desc.tools[tool].name,
            plan.direction_error.to_degrees(),
            response[0],
            response[1],
            response[2],
            plan_us
        );
        if opts.online_update && flags & quality::VALID != 0 {
            training.push(PokeRecord {
                object: model.object.clone(),
                phi: plan.phi,
                alpha: plan.alpha,
                speed,
                push_length: tp.push_length,
                vx: response[0],
                vy: response[1],
                omega: response[2],
                flags,
                t_start_ns: status.push_start_ns,
                t_end_ns: status.push_end_ns.max(status.push_start_ns),
                source: Source::Commanded,
            });
            since_retrain += 1;
            if since_retrain >= opts.retrain_every {
                since_retrain = 0;
                let cfg = SearchConfig { hidden1: [1, 6], hidden2: [1, 4], ensemble_members: 0, seed: opts.seed, threads: 2, ..SearchConfig::default() };
                let t = Instant::now();
                let r = p.pacer.parked(|| search(&model.object, training, &cfg));
                match r {
                    Ok(r) => {
                        *model = r.model;
                        local.rebase(&*model);
                        result.retrainings += 1;
                        println!("  model updated online on {} pokes in {:.1} s", model.meta.n_pokes, t.elapsed().as_secs_f64());
                    }
                    Err(e) => println!("  online update skipped: {e}"),
                }
            }
        }
        result.pokes.push(tp);
        progress.2 += 1;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use learner::baseline::QuasiStaticModel;
    use learner::ResponseModel;
    use poke_description::RobotDescription;

    /// The in-loop planning time on the Hoap-3 (two tools, each keeping the
    /// other's tip clear of the object), with the task's planner settings
    /// and reachability hook, over object poses across the pokeable region,
    /// aimed at the task's waypoint. Two models: the quasi-static baseline,
    /// and networks of the paper's size (11-6 hidden neurons) trained on the
    /// PA-10 test data set (their cost per evaluation is what counts here,
    /// not what they predict for this object). The same plans without the
    /// hook are the baseline of the run.
    /// `cargo test --release -p poke --bin poke hoap3_planning_benchmark -- --nocapture`
    #[test]
    fn hoap3_planning_benchmark() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let task = TaskDescription::load(root.join("tasks/hoap3_point.toml")).unwrap();
        let desc = RobotDescription::load(&root.join("robots/hoap3.toml")).unwrap();
        let object = ObjectDescription::load(root.join("objects/small_square.toml")).unwrap();
        let setups = tool_setups(&desc, &object).unwrap();
        assert!(setups.iter().all(|s| !s.companions.is_empty()), "each Hoap-3 stick keeps the other clear");
        let footprint = Footprint { vertices: object.vertices().to_vec() };
        let planner = Planner::new(&footprint, task.planner.clone()).unwrap();
        let baseline = QuasiStaticModel::new(&footprint, 0.3).unwrap();
        let records = PokeDataset::load(root.join("tests/data/pokes_square_pa10_random.csv")).unwrap();
        let cfg = SearchConfig { hidden1: [11, 11], hidden2: [6, 6], ensemble_members: 0, ..SearchConfig::default() };
        let learned = search("square", &records, &cfg).unwrap().model;
        let longest = with_travel(&setups, planner.config().push_max);
        let allowed = [0usize, 1];
        // Each tool's tip where the last poke left it: the near stick beside
        // the object (the far stick's tip from the companion map), on
        // alternate sides; or parked.
        let park = desc.park.as_ref().unwrap().points[0];
        let tips = |near: [f64; 2]| {
            let far = setups[0].companions[0].offset(near);
            [near, [near[0] + far[0], near[1] + far[1]]]
        };
        let beside = |pose: &[f64; 3], k: usize| {
            let a = k as f64 * 2.1;
            let r = setups[0].circumradius + setups[0].pusher_radius + 0.01;
            tips([pose[0] + r * a.cos(), pose[1] + r * a.sin()])
        };
        let wp = task.waypoints[0];
        let mut poses = Vec::new();
        for i in 0..6 {
            for j in 0..4 {
                let heading = (i * 4 + j) as f64 * 0.4;
                poses.push([-0.17 + 0.02 * i as f64, -0.15 + 0.02 * j as f64, heading]);
            }
        }
        let time = |model: &dyn ResponseModel, hooked: bool, parked: bool| {
            let (mut cpu, mut checks, mut reachable) = (Vec::new(), 0, 0);
            for (k, pose) in poses.iter().enumerate() {
                let from = if parked { tips(park) } else { beside(pose, k) };
                let c0 = poke_runtime::time::thread_cpu_ns();
                let caches = [RouteCache::new(*pose), RouteCache::new(*pose)];
                let (plan, _) = planner
                    .plan_towards_pose(model, *pose, wp, None, |c| {
                        !hooked || any_tool_reaches(&longest, &allowed, *pose, &from, &caches, c)
                    })
                    .unwrap();
                cpu.push((poke_runtime::time::thread_cpu_ns() - c0) as f64 * 1e-3);
                checks += plan.reach_checks;
                reachable += plan.reachable as usize;
            }
            cpu.sort_by(f64::total_cmp);
            (cpu[cpu.len() / 2], cpu[cpu.len() - 1], checks / poses.len(), reachable)
        };
        for (model_name, model) in [("baseline", &baseline as &dyn ResponseModel), ("learned_11_6", &learned)] {
            let (free_med, _, _, _) = time(model, false, false);
            for (name, parked) in [("beside", false), ("parked", true)] {
                let (med, max, checks, reachable) = time(model, true, parked);
                println!(
                    "hoap3 planning, {model_name} model, tips {name}, {} poses: {med:.0} us CPU median, {max:.0} us max, {checks} hook calls per plan, {reachable} reachable; without the hook {free_med:.0} us ({:.1}x)",
                    poses.len(),
                    med / free_med
                );
                println!(
                    "{{\"bench\":\"hoap3_plan_time\",\"model\":\"{model_name}\",\"tips\":\"{name}\",\"poses\":{},\"cpu_median_us\":{med:.1},\"cpu_max_us\":{max:.1},\"hook_calls\":{checks},\"reachable\":{reachable},\"no_hook_median_us\":{free_med:.1}}}",
                    poses.len()
                );
                assert!(reachable > 0, "some poke is reachable from the pokeable region");
            }
        }
    }
}
