//! `poke task`: push an object along waypoints with a learned model (paper Sec. V).
//!
//! The loop itself is [`poke_executive::TaskRun`]; this module loads the
//! task, the model and the calibration, starts the set with the object at
//! the task's start, runs the loop (a panic in it is caught and the set
//! stopped), and writes `task_<name>.json`, `task_<name>_pokes.csv` and the
//! ground-truth path `task_<name>_truth.csv`.
//!
//! # What sees what
//!
//! The loop sees the object through perception only. The metrics come from
//! the simulator's ground truth (`poke/sim/ground_truth`), read by a separate
//! evaluation thread ([`poke_executive::TruthRecorder`]) whose data never
//! flow back into planning.

use crate::calibrate::{attached_calibration, ensure_calibration};
use crate::cli::UsageError;
use crate::explore::{load_object, POKING_NEEDS};
use crate::run::load_robot;
use crate::set::{finish, RunningSet, SetOptions, ATTACH_TIMEOUT};
use anyhow::Context as _;
use learner::{Footprint, PokeDataset, PokeModel, PokeRecord};
use poke_planning::{inradius, Planner, TargetError, TargetRegion, TaskDescription};
use poke_contract::Domain;
use poke_description::{ObjectDescription, RobotDescription};
use poke_executive::task_run::POKES_HEADER;
use poke_executive::{tool_setups, TaskMetrics, TaskResult, TaskRun, TaskRunOptions, TruthRecorder};
use poke_runtime::process;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// `poke task`: push the object along the task's waypoints with a learned model.
#[derive(clap::Args, Debug)]
pub struct TaskArgs {
    /// tasks/NAME.toml or a task file (robot, tools, object, waypoints, tolerance, W)
    #[arg(long, value_name = "NAME|FILE")]
    task: String,
    /// The object's response model (from `poke train`)
    #[arg(long, value_name = "FILE")]
    model: PathBuf,
    /// Camera calibration [default: DIR/calibration_<robot>.toml, made if missing]
    #[arg(long, value_name = "FILE")]
    calibration: Option<PathBuf>,
    /// Output directory: task_<name>.json, task_<name>_pokes.csv, task_<name>_truth.csv
    #[arg(long, value_name = "DIR", default_value = "out/task")]
    out: PathBuf,
    /// Retrain the model on the observed pokes while controlling [default: the task file's online_update]
    #[arg(long, requires = "data_set")]
    online_update: bool,
    /// Task pokes between online retrainings
    #[arg(long, value_name = "M", default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=1000))]
    retrain_every: u64,
    /// Exploration data the online update trains on with the task's pokes
    #[arg(long, value_name = "FILE")]
    data_set: Option<PathBuf>,
    /// Simulation only: the simulated arm matches its nominal model (give a calibration made with `poke calibrate --no-kinematic-error`)
    #[arg(long)]
    no_kinematic_error: bool,
    /// Take the task's table-frame waypoints as robot-frame ones (ignore the calibration's [registration] to the table's reference marks)
    #[arg(long)]
    no_registration: bool,
    /// Seed of the simulated camera's noise and lighting and of the online update's randomness; a paced lockstep run is otherwise the same for every seed
    #[arg(long, value_name = "S", default_value_t = 1)]
    seed: u64,
    /// iceoryx2 domain
    #[arg(long, value_name = "NAME", default_value = "task", value_parser = crate::cli::domain)]
    domain: Domain,
    /// Directory with robots/ objects/ config/ tasks/
    #[arg(long, value_name = "DIR")]
    data: Option<String>,    #[command(flatten)]
    record: crate::cli::RecordFlags,
    #[command(flatten)]
    rt: crate::cli::RealtimeFlags,
}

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
    /// Realtime: no step permits, no simulator services.
    pub realtime: bool,
    /// Run on the set already running in this domain (realtime).
    pub attach: Option<Domain>,
}

/// `poke task`: runs the task, prints its result; fails unless every waypoint was reached.
pub fn main(args: TaskArgs) -> anyhow::Result<()> {
    let opts = options(args)?;
    let r = run_task(&opts)?;
    print_task(&r);
    if r.failure.is_some() || r.waypoints_reached < r.waypoints {
        anyhow::bail!(
            "task {}: {} of {} waypoints reached{}",
            r.name,
            r.waypoints_reached,
            r.waypoints,
            r.failure.as_ref().map(|f| format!(" ({f})")).unwrap_or_default()
        );
    }
    Ok(())
}

/// Finds a task by name under `DATA/tasks/` or as a path.
pub fn load_task(name: &str, data: Option<String>) -> anyhow::Result<TaskDescription> {
    let path = if name.ends_with(".toml") || name.contains('/') {
        PathBuf::from(name)
    } else {
        process::data_root(data).join("tasks").join(format!("{name}.toml"))
    };
    let mut task = TaskDescription::load(&path).with_context(|| path.display().to_string())?;
    // A relative object file is the task file's neighbour, not the current
    // directory's.
    if (task.object.ends_with(".toml") || task.object.contains('/')) && Path::new(&task.object).is_relative() {
        if let Some(dir) = path.parent() {
            task.object = dir.join(&task.object).display().to_string();
        }
    }
    Ok(task)
}

fn options(a: TaskArgs) -> anyhow::Result<TaskOptions> {
    let task = load_task(&a.task, a.data.clone()).map_err(|e| UsageError(format!("{e:#}")))?;
    let mut set = SetOptions::new(a.domain);
    set.data = a.data;
    set.record = a.record.recording();
    if a.no_kinematic_error {
        set.sim_args.push("--no-kinematic-error".into());
    }
    // The online update retrains on the exploration data plus the task's
    // pokes: without the data it would retrain on a handful of pokes.
    let online_update = match (a.online_update, task.online_update, &a.data_set) {
        (false, true, None) => {
            eprintln!("poke task: task {} asks for the online update; it stays off without --data-set FILE", task.name);
            false
        }
        (flag, file, _) => flag || file,
    };
    Ok(TaskOptions {
        model: a.model,
        calibration: a.calibration,
        out: a.out,
        online_update,
        retrain_every: a.retrain_every as usize,
        data_set: a.data_set,
        seed: a.seed,
        registration: !a.no_registration,
        set,
        task,
        realtime: a.rt.realtime(),
        attach: a.rt.attach,
    })
}

/// Prints the result table of one task.
pub fn print_task(r: &TaskResult) {
    let mm = |x: f64| x * 1000.0;
    println!(
        "poke task {} ({} on {}): {}/{} waypoints reached in {} pokes; waypoint error max {}; path error mean {:.1} mm, max {:.1} mm; simulated {:.1} s, wall {:.1} s{}",
        r.name,
        r.object,
        r.robot,
        r.waypoints_reached,
        r.waypoints,
        r.pokes.len(),
        // None reached: no error to give (it would be NaN).
        Some(r.max_waypoint_error()).filter(|e| e.is_finite()).map_or("-".to_string(), |e| format!("{:.1} mm", mm(e))),
        mm(r.mean_path_error),
        mm(r.max_path_error),
        r.sim_s,
        r.wall_s,
        r.failure.as_ref().map(|f| format!("; stopped: {f}")).unwrap_or_default()
    );
    println!(
        "  perceived (perception, always measured): waypoint error max {:.1} mm over {} reached; ground truth: {}",
        mm(r.max_perceived_error()),
        r.perceived_errors.len(),
        if r.ground_truth { "a simulator's (the waypoint and path errors above are true errors)" } else { "none (hardware): the true waypoint and path errors are not measured" }
    );
}

/// `task_<name>.json` (and the entries of the demo's `summary.json` `tasks`).
#[derive(serde::Serialize)]
pub struct TaskJson<'a> {
    name: &'a str,
    robot: &'a str,
    object: &'a str,
    model_pokes: usize,
    waypoints: usize,
    waypoints_reached: usize,
    max_waypoint_error_m: f64,
    waypoint_errors_m: &'a [f64],
    perceived_errors_m: &'a [f64],
    ground_truth: bool,
    heading_errors_deg: Vec<f64>,
    mean_path_error_m: f64,
    max_path_error_m: f64,
    pokes: usize,
    pokes_per_tool: Vec<usize>,
    cut_pokes: usize,
    online_retrainings: usize,
    plan_median_us: f64,
    plan_wall_median_us: f64,
    sim_s: f64,
    wall_s: f64,
    failure: Option<&'a str>,
}

impl<'a> TaskJson<'a> {
    /// The JSON of `r` (non-finite numbers become null).
    pub fn new(r: &'a TaskResult) -> Self {
        TaskJson {
            name: &r.name,
            robot: &r.robot,
            object: &r.object,
            model_pokes: r.model_pokes,
            waypoints: r.waypoints,
            waypoints_reached: r.waypoints_reached,
            max_waypoint_error_m: r.max_waypoint_error(),
            waypoint_errors_m: &r.waypoint_errors,
            perceived_errors_m: &r.perceived_errors,
            ground_truth: r.ground_truth,
            heading_errors_deg: r.heading_errors.iter().map(|e| e.to_degrees()).collect(),
            mean_path_error_m: r.mean_path_error,
            max_path_error_m: r.max_path_error,
            pokes: r.pokes.len(),
            pokes_per_tool: r.pokes_per_tool(),
            cut_pokes: r.pokes.iter().filter(|p| p.cut.is_some()).count(),
            online_retrainings: r.retrainings,
            plan_median_us: r.plan_median_us(),
            plan_wall_median_us: r.plan_wall_median_us(),
            sim_s: r.sim_s,
            wall_s: r.wall_s,
            failure: r.failure.as_deref(),
        }
    }
}

/// The task with its start, waypoints and headings (given in the table's
/// frame) taken into the robot's frame through the inverse registration.
fn in_robot_frame(task: &TaskDescription, r: &perception::Registration) -> anyhow::Result<TaskDescription> {
    let to_robot = |p: [f64; 2]| r.to_robot(p).context("the calibration's registration is singular");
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

/// The indices of the tools the task may use (all of the robot's if it names none).
fn allowed_tools(task: &TaskDescription, desc: &RobotDescription) -> anyhow::Result<Vec<usize>> {
    if task.tools.is_empty() {
        return Ok((0..desc.tools.len()).collect());
    }
    task.tools
        .iter()
        .map(|n| {
            desc.tools.iter().position(|t| &t.name == n).with_context(|| {
                format!(
                    "task {}: tool {n:?} is not a tool of {} (tools: {})",
                    task.name,
                    desc.name,
                    desc.tools.iter().map(|t| t.name.as_str()).collect::<Vec<_>>().join(", ")
                )
            })
        })
        .collect()
}

/// The task's start and waypoints (x, y), named as in the task file.
fn targets(task: &TaskDescription) -> Vec<(String, [f64; 2])> {
    let mut v = vec![("start".to_string(), [task.start[0], task.start[1]])];
    v.extend(task.waypoints.iter().enumerate().map(|(i, w)| (format!("waypoints[{i}]"), *w)));
    v
}

/// Where the object's centre may be with all of it on the table
/// (`config/sim.toml` `[table] size`, shrunk by the object's circumradius),
/// table frame.
fn table_region(set: &SetOptions, object: &ObjectDescription) -> anyhow::Result<TargetRegion> {
    #[derive(serde::Deserialize)]
    struct SimFile {
        table: SimTable,
    }
    #[derive(serde::Deserialize)]
    struct SimTable {
        size: [f64; 2],
    }
    let path = process::data_root(set.data.clone()).join("config/sim.toml");
    let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let sim: SimFile = toml::from_str(&text).with_context(|| path.display().to_string())?;
    let h = [sim.table.size[0] / 2.0, sim.table.size[1] / 2.0];
    let r = object.circumradius();
    Ok(TargetRegion::new(
        format!("the table with {} fully on it ({} x {} m, less the object's {:.3} m circumradius)", object.name(), sim.table.size[0], sim.table.size[1], r),
        [-h[0] + r, -h[1] + r],
        [h[0] - r, h[1] - r],
    ))
}

/// Checks every target of `robot_task` (robot frame) against the allowed
/// tools' reach (their reach boxes, grown by the object's inradius: the near
/// side within reach) and the camera's view (the object's top centre inside
/// the image of `cal`).
fn check_reach_and_view(
    robot_task: &TaskDescription,
    desc: &RobotDescription,
    allowed: &[usize],
    object: &ObjectDescription,
    cal: &perception::Calibration,
) -> anyhow::Result<()> {
    let mut min = [f64::INFINITY; 2];
    let mut max = [f64::NEG_INFINITY; 2];
    for &i in allowed {
        for k in 0..2 {
            min[k] = min[k].min(desc.tools[i].reach_min[k]);
            max[k] = max[k].max(desc.tools[i].reach_max[k]);
        }
    }
    let names: Vec<&str> = allowed.iter().map(|&i| desc.tools[i].name.as_str()).collect();
    let grow = inradius(object.vertices());
    let reach = TargetRegion::new(
        format!("the reach of {}'s tools {} (robot frame, grown by the object's {:.3} m inradius)", desc.name, names.join(", "), grow),
        min,
        max,
    )
    .grown(grow);
    let context = || format!("task {} (robot frame)", robot_task.name);
    for (name, p) in targets(robot_task) {
        reach.check(&name, p).with_context(context)?;
        let [w, h] = cal.image_size.map(f64::from);
        let seen = cal.world_to_image([p[0], p[1], object.height()]);
        if !seen.is_some_and(|u| u[0] >= 0.0 && u[0] <= w && u[1] >= 0.0 && u[1] <= h) {
            let why = match seen {
                Some(u) => format!("the object's top centre would be at pixel [{:.0}, {:.0}] of the {w} x {h} image", u[0], u[1]),
                None => "the calibration maps it to no pixel".to_string(),
            };
            return Err(anyhow::Error::new(TargetError::OutOfView { target: name, value: p, why })).with_context(context);
        }
    }
    Ok(())
}

/// What a task needs before the set starts.
struct Prepared {
    set_opts: SetOptions,
    desc: RobotDescription,
    object: ObjectDescription,
    model: PokeModel,
    allowed: Vec<usize>,
    setups: Vec<poke_planning::PokeSetup>,
    planner: Planner,
    robot_task: TaskDescription,
    training: Vec<PokeRecord>,
    /// The set attached to (`--attach`), if any.
    attached: Option<RunningSet>,
    /// The camera calibration perception uses.
    calibration: PathBuf,
}

/// Loads and checks the robot, the object, the model, the tools and the
/// planner; calibrates if needed; takes the task into the robot's frame.
fn prepare(opts: &TaskOptions) -> anyhow::Result<Prepared> {
    let task = &opts.task;
    let mut set_opts = opts.set.clone();
    set_opts.robot = task.robot.clone();
    set_opts.object = task.object.clone();
    set_opts.lockstep = !opts.realtime;
    set_opts.paced = set_opts.lockstep;
    set_opts.full_set = true;
    set_opts.camera = true;
    let desc = load_robot(&set_opts)?;
    let object: ObjectDescription = load_object(&set_opts)?;
    let model = PokeModel::load(&opts.model).with_context(|| format!("--model {}", opts.model.display()))?;
    if model.object != object.name() {
        anyhow::bail!(
            "--model {}: a model of object {:?}, but task {} moves {:?}",
            opts.model.display(),
            model.object,
            task.name,
            object.name()
        );
    }
    let setups = tool_setups(&desc, &object)?;
    let allowed = allowed_tools(task, &desc)?;
    let footprint = Footprint { vertices: object.vertices().to_vec() };
    let planner = Planner::new(&footprint, task.planner.clone()).with_context(|| format!("task {}", task.name))?;
    let table = table_region(&set_opts, &object)?;
    for (name, p) in targets(task) {
        table.check(&name, p).with_context(|| format!("task {} (table frame)", task.name))?;
    }
    std::fs::create_dir_all(&opts.out).with_context(|| format!("cannot create {}", opts.out.display()))?;
    let (attached, calibration) = match &opts.attach {
        Some(d) => {
            let set = RunningSet::attach(d, &POKING_NEEDS, ATTACH_TIMEOUT)?;
            let calibration = attached_calibration(&opts.calibration, &opts.out, &set_opts.robot, &set)?;
            (Some(set), calibration)
        }
        None => (None, ensure_calibration(&opts.calibration, &opts.out, &set_opts, 8)?),
    };
    // The waypoints are in the table's frame; perception reports the robot's.
    let cal = perception::Calibration::load(&calibration).with_context(|| calibration.display().to_string())?;
    let registration = match opts.registration {
        true => cal.registration.clone(),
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
    check_reach_and_view(&robot_task, &desc, &allowed, &object, &cal)?;
    let training: Vec<PokeRecord> = match &opts.data_set {
        Some(p) if opts.online_update => PokeDataset::load(p).with_context(|| format!("--data-set {}", p.display()))?,
        _ => Vec::new(),
    };
    set_opts.perception_args = vec!["--calibration".into(), calibration.display().to_string()];
    set_opts
        .sim_args
        .extend(["--object-pose".to_string(), format!("{},{},{}", task.start[0], task.start[1], task.start[2])]);
    // The seed varies the camera's pixel noise and lighting: a paced run is
    // otherwise the same for every seed (the planner draws nothing).
    set_opts.sim_args.extend(["--seed".to_string(), opts.seed.to_string()]);
    Ok(Prepared { set_opts, desc, object, model, allowed, setups, planner, robot_task, training, attached, calibration })
}

/// An empty result of `task` on `desc` with `object`.
fn empty_result(task: &TaskDescription, desc: &RobotDescription, object: &ObjectDescription, model_pokes: usize) -> TaskResult {
    TaskResult {
        name: task.name.clone(),
        robot: desc.name.clone(),
        object: object.name().to_string(),
        model_pokes,
        waypoints: task.waypoints.len(),
        waypoints_reached: 0,
        waypoint_errors: Vec::new(),
        perceived_errors: Vec::new(),
        ground_truth: false,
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
    }
}

/// Runs one task: starts the set with the object at the task's start, pushes
/// it along the waypoints, stops the set, writes the outputs.
pub fn run_task(opts: &TaskOptions) -> anyhow::Result<TaskResult> {
    let task = &opts.task;
    let mut pr = prepare(opts)?;
    let wall = Instant::now();
    let mut set = match pr.attached.take() {
        Some(set) => set,
        None => RunningSet::start(&pr.set_opts, Duration::from_secs(30))?,
    };
    // Evaluation only where a simulator publishes a ground truth.
    let ground_truth = !set.realtime || TruthRecorder::exists(&set.domain);
    let truth = match set.realtime {
        false => TruthRecorder::start(&set.domain, task.polyline())?,
        true if ground_truth => TruthRecorder::start_realtime(&set.domain, task.polyline())?,
        true => TruthRecorder::none(task.polyline()),
    };
    let pokes_path = opts.out.join(format!("task_{}_pokes.csv", task.name));
    let mut pokes = csv::Writer::from_path(&pokes_path).with_context(|| format!("cannot create {}", pokes_path.display()))?;
    pokes.write_record(POKES_HEADER.split(','))?;
    let mut result = empty_result(task, &pr.desc, &pr.object, pr.model.meta.n_pokes);
    println!(
        "poke task {}: set ready in {:.1} s ({} on {}, {} waypoints, tolerance {:.1} mm, W = {:?}, model of {} pokes{}{})",
        task.name,
        wall.elapsed().as_secs_f64(),
        pr.object.name(),
        pr.desc.name,
        task.waypoints.len(),
        task.tolerance * 1000.0,
        task.planner.weights,
        result.model_pokes,
        if opts.online_update { ", online update on" } else { "" },
        if task.local_correction { ", local correction on" } else { "" }
    );
    let ropts = TaskRunOptions { online_update: opts.online_update, retrain_every: opts.retrain_every, seed: opts.seed };
    let outcome = set.run_executive("the task loop", |set| {
        let run = TaskRun {
            opts: &ropts,
            table_task: task,
            task: &pr.robot_task,
            desc: &pr.desc,
            setups: &pr.setups,
            allowed: &pr.allowed,
            planner: &pr.planner,
        };
        let mut session = crate::explore::session(set, &Default::default(), &pr.calibration)?;
        run.run(&mut session, &mut pr.model, &mut pr.training, &truth, &mut pokes, &mut result, wall)?;
        Ok(())
    });
    let metrics = truth.finish();
    let attached = set.attached;
    let report = set.shutdown();
    let report = finish(set, report);
    // An attached set runs on: its files are not leftovers.
    if !attached && !report.leftovers.is_empty() {
        eprintln!("poke task: {} shared-memory leftovers in domain {}", report.leftovers.len(), pr.set_opts.domain);
    }
    let interrupted = matches!(&outcome, Err(e) if is_interrupted(e));
    if let Err(e) = outcome {
        result.failure = Some(format!("{e:#}"));
    }
    result.wall_s = wall.elapsed().as_secs_f64();
    result.mean_path_error = metrics.mean_path_error();
    result.max_path_error = metrics.max_path_error();
    if let (Some(a), Some(b)) = (metrics.samples.first(), metrics.samples.last()) {
        result.sim_s = b.t_s - a.t_s;
    }
    result.waypoint_errors = metrics.waypoint_errors.clone();
    result.ground_truth = ground_truth;
    result.metrics = metrics;
    write_truth(&opts.out.join(format!("task_{}_truth.csv", task.name)), &result.metrics)?;
    let json_path = opts.out.join(format!("task_{}.json", task.name));
    std::fs::write(&json_path, serde_json::to_string(&TaskJson::new(&result))? + "\n")
        .with_context(|| format!("cannot write {}", json_path.display()))?;
    if interrupted {
        // Everything measured so far is on disk; the caller stops.
        anyhow::bail!("interrupted");
    }
    Ok(result)
}

/// Whether an executive's error is a requested stop.
pub fn is_interrupted(e: &anyhow::Error) -> bool {
    e.downcast_ref::<poke_executive::TaskError>().is_some_and(|t| t.is_interrupted())
        || e.downcast_ref::<poke_executive::SetError>().is_some_and(|s| matches!(s, poke_executive::SetError::Interrupted))
}

/// Writes the ground-truth path of the run, a row per sample.
fn write_truth(path: &Path, metrics: &TaskMetrics) -> anyhow::Result<()> {
    let mut w = csv::Writer::from_path(path).with_context(|| format!("cannot write {}", path.display()))?;
    w.write_record("t_s,target,x,y,heading,path_error,z,in_contact,pusher_x,pusher_y,pusher_z".split(','))?;
    for s in &metrics.samples {
        let f5 = |v: f64| format!("{v:.5}");
        w.write_record([
            format!("{:.3}", s.t_s),
            s.target.to_string(),
            f5(s.pose[0]),
            f5(s.pose[1]),
            f5(s.pose[2]),
            f5(s.path_error),
            f5(s.z),
            (s.in_contact as u8).to_string(),
            f5(s.pusher[0]),
            f5(s.pusher[1]),
            f5(s.pusher[2]),
        ])?;
    }
    w.flush().with_context(|| format!("cannot write {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use poke_planning::RouteCache;
    use learner::{search, Footprint, PokeDataset, SearchConfig};
use poke_planning::{Planner};
    use poke_description::ObjectDescription;
    use poke_executive::task_run::{any_tool_reaches, with_travel};
    use std::path::Path;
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
    /// A benchmark (it trains a network): `cargo test --release -p poke --bin poke hoap3_planning_benchmark -- --ignored --nocapture`
    #[test]
    #[ignore = "benchmark: Hoap-3 planning time (trains a network)"]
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
