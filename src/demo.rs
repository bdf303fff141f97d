//! `poke demo`: the whole paper in simulation, one stage after another.
//!
//! 1. PA-10: calibrate the camera (robot-driven);
//! 2. explore the square object: a random campaign and an active one
//!    (half of `--pokes` each; a rerun with the same `--out` continues them);
//! 3. train the three networks on both campaigns' pokes, with the learning
//!    curve of random against active exploration;
//! 4. run the task `square` on the PA-10;
//! 5. Hoap-3: calibrate, explore the small square, train, run `hoap3_point`
//!    (two tools, chosen by reachability);
//! 6. write `report.md`, `timing.md`, `summary.json` and the figures.
//!
//! Every stage runs the real process set in paced lockstep time: the same
//! command gives the same `report.md` (everything but wall and CPU times,
//! which `timing.md` and `summary.json` hold), byte for byte.

use crate::explore::{explore, ExploreOptions};
use poke_executive::{CampaignOptions, TaskResult};
use crate::plots::{fig10_rotation_svg, fig11_contacts_svg, fig8_path_svg};
use crate::set::SetOptions;
use crate::calibrate::ensure_calibration;
use crate::task::{load_task, print_task, run_task, TaskJson, TaskOptions};
use anyhow::{anyhow, Context as _};
use learner::{PokeDataset, PokeModel};
use poke_contract::Domain;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `poke demo`: the whole paper in simulation: calibrate, explore, train,
/// push along the tasks, report.
#[derive(clap::Args, Debug)]
pub struct DemoArgs {
    /// Output directory; a rerun continues its data sets
    #[arg(long, value_name = "DIR", default_value = "out/demo")]
    out: PathBuf,
    /// Exploratory pokes of the square on the PA-10, half random, half active
    #[arg(long, value_name = "N", default_value_t = 400, value_parser = clap::value_parser!(u64).range(40..=100_000))]
    pokes: u64,
    /// Exploratory pokes of the small square on the Hoap-3
    #[arg(long, value_name = "M", default_value_t = 100, value_parser = clap::value_parser!(u64).range(20..=100_000))]
    hoap3_pokes: u64,
    /// Run the PA-10 part only
    #[arg(long)]
    skip_hoap3: bool,
    /// Simulation only: the simulated arms match their nominal models (no deliberate kinematic error) in every stage
    #[arg(long)]
    accurate_arm: bool,
    /// Seed of every stage
    #[arg(long, value_name = "S", default_value_t = 1)]
    seed: u64,
    /// iceoryx2 domain prefix
    #[arg(long, value_name = "NAME", default_value = "demo", value_parser = crate::cli::domain)]
    domain: Domain,
    /// Directory with robots/ objects/ config/ tasks/
    #[arg(long, value_name = "DIR")]
    data: Option<String>,
    /// Record each stage's set to MCAP (Foxglove): one file per stage beside FILE, named FILE's stem, the robot and the stage: STEM_pa10_calibrate.mcap, STEM_pa10_explore_random.mcap, STEM_pa10_explore_active.mcap, STEM_pa10_task.mcap, STEM_hoap3_... (a calibration the demo finds already made is not recorded)
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Camera frames per second of robot time in the recordings (0: none)
    #[arg(long, value_name = "HZ", default_value_t = 5.0, value_parser = crate::cli::frame_rate, requires = "record")]
    record_camera_hz: f64,
}

struct DemoOptions {
    out: PathBuf,
    pokes: usize,
    hoap3_pokes: usize,
    skip_hoap3: bool,
    accurate_arm: bool,
    seed: u64,
    domain: String,
    data: Option<String>,
    record: Option<crate::set::Recording>,
}

fn options(a: DemoArgs) -> DemoOptions {
    DemoOptions {
        out: a.out,
        pokes: a.pokes as usize,
        hoap3_pokes: a.hoap3_pokes as usize,
        skip_hoap3: a.skip_hoap3,
        accurate_arm: a.accurate_arm,
        seed: a.seed,
        domain: a.domain.name().to_string(),
        data: a.data,
        record: crate::set::Recording::from_flags(a.record, a.record_camera_hz),
    }
}

/// A stage's status line.
struct Stages {
    n: usize,
    k: usize,
    t: Instant,
    wall: Instant,
    times: Vec<(String, f64)>,
}

impl Stages {
    fn begin(&mut self, what: &str) {
        self.k += 1;
        self.t = Instant::now();
        println!("\n== poke demo [{}/{}] {what} (wall {:.0} s)", self.k, self.n, self.wall.elapsed().as_secs_f64());
        self.times.push((what.to_string(), 0.0));
    }
    fn end(&mut self) {
        let s = self.t.elapsed().as_secs_f64();
        if let Some(last) = self.times.last_mut() {
            last.1 = s;
        }
        println!("== done in {s:.1} s");
    }
}

/// What one robot's part of the demo produced.
struct Part {
    calibration_points: usize,
    calibration_rms_m: f64,
    pokes_explored: usize,
    model: Option<PokeModel>,
    task: Option<TaskResult>,
    error: Option<String>,
    /// What went wrong without stopping the part (a campaign that ended early).
    notes: Vec<String>,
}

/// A campaign that stopped early with at least this many pokes on disk: the
/// demo trains on them and goes on.
const MIN_POKES_TO_GO_ON: usize = 30;

fn set_for(o: &DemoOptions, suffix: &str, robot: &str, object: &str) -> anyhow::Result<SetOptions> {
    let (domain, data) = (&o.domain, &o.data);
    let d = Domain::new(&format!("{domain}_{suffix}"))?;
    let mut s = SetOptions::new(d);
    s.robot = robot.into();
    s.object = object.into();
    s.data = data.clone();
    s.lockstep = true;
    // Every stage runs paced (the simulator waits for the client's step
    // permits), the explorations too: the same command gives the same data
    // sets, models, tasks and report, bit for bit. (`poke calibrate` and
    // `poke task` pace themselves; this pacing is the explorations'.)
    s.paced = true;
    s.full_set = true;
    s.camera = true;
    if o.accurate_arm {
        s.sim_args.push("--no-kinematic-error".into());
    }
    Ok(s)
}

fn calibration_numbers(path: &Path) -> (usize, f64) {
    match perception::Calibration::load(path) {
        Ok(c) => (c.n_points, c.residuals.rms_m),
        Err(_) => (0, f64::NAN),
    }
}

/// Writes the rows of the data sets `parts` into `out` (replacing it).
fn union(out: &Path, parts: &[PathBuf]) -> anyhow::Result<usize> {
    let mut text = format!("{}\n", PokeDataset::HEADER);
    let mut n = 0;
    for p in parts {
        for r in PokeDataset::load(p).with_context(|| p.display().to_string())? {
            text.push_str(&learner::format_row(&r));
            n += 1;
        }
    }
    std::fs::write(out, text).with_context(|| format!("cannot write {}", out.display()))?;
    Ok(n)
}

fn train(data_set: &Path, out: &Path, seed: u64, curve: Option<(&Path, &Path)>, data: &Option<String>) -> anyhow::Result<PokeModel> {
    let mut argv = vec![
        "--data-set".to_string(),
        data_set.display().to_string(),
        "--out".into(),
        out.display().to_string(),
        "--seed".into(),
        seed.to_string(),
    ];
    if let Some((r, a)) = curve {
        argv.extend(["--curve-random".into(), r.display().to_string(), "--curve-active".into(), a.display().to_string()]);
    }
    if let Some(d) = data {
        argv.extend(["--data".into(), d.clone()]);
    }
    let args = <crate::TrainCli as clap::Parser>::try_parse_from(std::iter::once("train".to_string()).chain(argv))
        .context("poke train")?;
    crate::train::main(args.args).context("poke train")?;
    let obj = PokeDataset::load(data_set).ok().and_then(|r| r.first().map(|r| r.object.clone())).unwrap_or_default();
    let path = out.join(format!("model_{obj}.toml"));
    PokeModel::load(&path).with_context(|| path.display().to_string())
}

#[allow(clippy::too_many_arguments)]
fn robot_part(
    o: &DemoOptions,
    st: &mut Stages,
    robot: &str,
    object: &str,
    task_name: &str,
    campaigns: &[(&str, usize, usize)],
    dir: &Path,
) -> Part {
    let mut part =
        Part { calibration_points: 0, calibration_rms_m: f64::NAN, pokes_explored: 0, model: None, task: None, error: None, notes: Vec::new() };
    let r = (|| -> anyhow::Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        st.begin(&format!(
            "{robot}: calibrate the camera ({})",
            if o.accurate_arm { "robot-driven, the arm matching its model" } else { "robot-driven: the fit absorbs the arm's kinematic error" }
        ));
        let mut set = set_for(o, robot, robot, object)?;
        set.record = o.record.as_ref().map(|r| r.with_suffix(robot));
        let cal = ensure_calibration(&None, dir, &set, 8)?;
        (part.calibration_points, part.calibration_rms_m) = calibration_numbers(&cal);
        st.end();
        let mut sets = Vec::new();
        for &(name, pokes, active_after) in campaigns {
            st.begin(&format!("{robot}: explore {object}, {name} ({pokes} pokes)"));
            let cdir = dir.join(format!("explore_{name}"));
            let seed = o.seed.wrapping_add(sets.len() as u64 * 1000);
            let mut eset = set.clone();
            eset.record = o.record.as_ref().map(|r| r.with_suffix(&format!("{robot}_explore_{name}")));
            let opts = ExploreOptions {
                set: eset,
                out: cdir.clone(),
                calibration: Some(cal.clone()),
                calibration_grid: 8,
                campaign: CampaignOptions { pokes, active_after, retrain_every: 25, candidates: 200, speed: 0.05, seed },
                seed,
                truth: None,
                accurate_arm: o.accurate_arm,
                attach: None,
            };
            match explore(&opts) {
                Ok(s) => {
                    part.pokes_explored += s.pokes_recorded + s.pokes_before;
                    sets.push(s.data_set);
                }
                // A campaign that stopped early: go on with the pokes it
                // recorded (every row is on disk before the next poke), if
                // there are enough to train on, and say so.
                Err(e) if !interrupted(&e) => {
                    let file = cdir.join(format!("pokes_{object}.csv"));
                    let n = PokeDataset::load(&file).map_or(0, |rows| rows.len());
                    if n < MIN_POKES_TO_GO_ON {
                        return Err(e);
                    }
                    let note = format!("{robot} exploration ({name}) stopped after {n} of {pokes} pokes ({e:#}); trained on those");
                    println!("== poke demo: {note}");
                    part.notes.push(note);
                    part.pokes_explored += n;
                    sets.push(file);
                }
                Err(e) => return Err(e),
            }
            st.end();
        }
        st.begin(&format!("{robot}: train the networks of {object}"));
        let all = dir.join(format!("pokes_{object}.csv"));
        union(&all, &sets)?;
        let curve = if sets.len() == 2 { Some((sets[0].as_path(), sets[1].as_path())) } else { None };
        let model = match train(&all, dir, o.seed, curve, &o.data) {
            Err(e) if curve.is_some() && format!("{e:#}").contains("learning curve") => {
                println!("== poke demo: no learning curve ({e:#}); training without it");
                train(&all, dir, o.seed, None, &o.data)?
            }
            r => r?,
        };
        let model_path = dir.join(format!("model_{object}.toml"));
        part.model = Some(model);
        st.end();
        st.begin(&format!("{robot}: task {task_name}"));
        let task = load_task(task_name, o.data.clone())?;
        let topts = TaskOptions {
            online_update: task.online_update,
            task,
            model: model_path,
            calibration: Some(cal),
            out: dir.to_path_buf(),
            retrain_every: 10,
            data_set: Some(all),
            seed: o.seed,
            registration: true,
            set: SetOptions {
                record: o.record.as_ref().map(|r| r.with_suffix(&format!("{robot}_task"))),
                ..set_for(o, &format!("{robot}_task"), robot, object)?
            },
            realtime: false,
            attach: None,
        };
        let r = run_task(&topts)?;
        print_task(&r);
        let fig_dir = dir;
        let title = format!("{} on {}: the object's path", r.object, r.robot);
        let poses: Vec<[f64; 3]> = r.pokes.iter().map(|p| p.pose).collect();
        let w = |name: String, text: String| std::fs::write(fig_dir.join(&name), text).with_context(|| name.clone());
        w(format!("fig8_{}.svg", r.name), fig8_path_svg(&title, &r.polyline, &r.metrics.samples, &poses))?;
        w(format!("fig10_{}.svg", r.name), fig10_rotation_svg(&format!("{}: the object's rotation", r.name), &r.metrics.samples))?;
        let contacts: Vec<(f64, f64)> = r.pokes.iter().map(|p| (p.plan.phi, p.plan.alpha)).collect();
        w(format!("fig11_{}.svg", r.name), fig11_contacts_svg(&format!("{}: point and angle of contact of each poke", r.name), &contacts))?;
        part.task = Some(r);
        st.end();
        Ok(())
    })();
    if let Err(e) = r {
        let e = format!("{e:#}");
        if e == "interrupted" {
            part.error = Some(e);
            return part;
        }
        println!("== poke demo: {robot} stage failed: {e}");
        st.end();
        part.error = Some(e);
    }
    part
}


/// Whether a stage's error is a requested stop.
fn interrupted(e: &anyhow::Error) -> bool {
    format!("{e:#}") == "interrupted"
}

/// One network of the demo's `summary.json` `models`.
#[derive(serde::Serialize)]
struct NetJson {
    hidden: [usize; 2],
    val_rmse: f64,
}

/// The three networks of the PA-10's model.
#[derive(serde::Serialize)]
struct ModelsJson {
    vx: NetJson,
    vy: NetJson,
    omega: NetJson,
}

/// The PA-10's calibration in `summary.json`.
#[derive(serde::Serialize)]
struct CalibrationJson {
    points: usize,
    rms_error_m: f64,
}

/// Why a part stopped, per robot (absent: it did not).
#[derive(serde::Serialize)]
struct ErrorsJson<'a> {
    #[serde(skip_serializing_if = "Option::is_none")]
    pa10: Option<&'a str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    hoap3: Option<&'a str>,
}

/// The demo's `summary.json` (non-finite numbers become null).
#[derive(serde::Serialize)]
struct Summary<'a> {
    pokes_explored: usize,
    calibration: CalibrationJson,
    models: Option<ModelsJson>,
    tasks: Vec<TaskJson<'a>>,
    wall_s: f64,
    pokes_requested: usize,
    hoap3_pokes_explored: usize,
    errors: ErrorsJson<'a>,
    notes: Vec<&'a str>,
}

impl<'a> Summary<'a> {
    fn new(o: &DemoOptions, pa10: &'a Part, hoap3: Option<&'a Part>, wall_s: f64) -> Self {
        let net = |m: &PokeModel, i: usize| NetJson {
            hidden: [m.nets[i].hidden1(), m.nets[i].hidden2()],
            val_rmse: m.meta.validation_rmse[i],
        };
        let parts = || std::iter::once(pa10).chain(hoap3);
        Summary {
            pokes_explored: pa10.pokes_explored + hoap3.map_or(0, |h| h.pokes_explored),
            calibration: CalibrationJson { points: pa10.calibration_points, rms_error_m: pa10.calibration_rms_m },
            models: pa10.model.as_ref().map(|m| ModelsJson { vx: net(m, 0), vy: net(m, 1), omega: net(m, 2) }),
            tasks: parts().filter_map(|p| p.task.as_ref().map(TaskJson::new)).collect(),
            wall_s,
            pokes_requested: o.pokes,
            hoap3_pokes_explored: hoap3.map_or(0, |h| h.pokes_explored),
            errors: ErrorsJson { pa10: pa10.error.as_deref(), hoap3: hoap3.and_then(|h| h.error.as_deref()) },
            notes: parts().flat_map(|p| p.notes.iter().map(String::as_str)).collect(),
        }
    }
}

/// The heading of the training report's section of wall times.
const TRAINING_TIME: &str = "## Training time";

/// The lines of the PA-10's training report (`train_report.md`) but those of
/// its section `TRAINING_TIME` (`timing`: false), or those only (true).
fn training_report_lines(o: &DemoOptions, timing: bool) -> Vec<String> {
    let Ok(t) = std::fs::read_to_string(o.out.join("pa10").join("train_report.md")) else { return Vec::new() };
    let mut in_timing = false;
    let mut lines = Vec::new();
    for line in t.lines() {
        if line.starts_with('#') {
            in_timing = line == TRAINING_TIME;
        }
        if in_timing == timing {
            lines.push(line.to_string());
        }
    }
    lines
}

/// `report.md`: what the demo found. Every stage is paced, so the same
/// command gives the same report, byte for byte; the wall and CPU times,
/// which vary from run to run, are in `timing.md`.
fn report_md(o: &DemoOptions, pa10: &Part, hoap3: Option<&Part>) -> String {
    let mut s = String::from("# poke demo: results\n\n");
    s += &format!(
        "All stages ran the real process set in paced lockstep simulated time (the same command gives this report again, byte for byte; wall and CPU times are in `timing.md`). Seed {}. Exploratory pokes requested on the PA-10: {} (half random, half active). Simulated arms: {}.\n\n",
        o.seed,
        o.pokes,
        if o.accurate_arm {
            "matching their nominal models (`--accurate-arm`)"
        } else {
            "with the deliberate kinematic error of the robot files (PA-10 ~22 mm RMS at the tip); the camera calibration is robot-driven and absorbs it"
        }
    );
    s += "## Tasks\n\nMetrics from the simulator's ground truth (the controller saw perception only). Waypoint error: true distance of the object's centre from the waypoint when the controller declared it reached. Path error: true distance from the segment between the previous and the current waypoint, sampled at ~30 Hz.\n\n";
    s += "| task | robot | object | model pokes | waypoints reached | max waypoint error (mm) | mean path error (mm) | max path error (mm) | pokes (pushes cut) | simulated s |\n|---|---|---|---|---|---|---|---|---|---|\n";
    for p in std::iter::once(pa10).chain(hoap3) {
        if let Some(t) = &p.task {
            s += &format!(
                "| {} | {} | {} | {} | {}/{} | {:.1} | {:.1} | {:.1} | {} ({}) | {:.1} |\n",
                t.name,
                t.robot,
                t.object,
                t.model_pokes,
                t.waypoints_reached,
                t.waypoints,
                t.max_waypoint_error() * 1e3,
                t.mean_path_error * 1e3,
                t.max_path_error * 1e3,
                t.pokes.len(),
                t.pokes.iter().filter(|p| p.cut.is_some()).count(),
                t.sim_s,
            );
        }
    }
    for (n, p) in std::iter::once(("PA-10", pa10)).chain(hoap3.map(|h| ("Hoap-3", h))) {
        if let Some(e) = &p.error {
            s += &format!("\n**{n} part stopped:** {e}\n");
        }
        for note in &p.notes {
            s += &format!("\n**{n}:** {note}\n");
        }
        if let Some(t) = &p.task {
            if let Some(fl) = &t.failure {
                s += &format!("\n**Task {} stopped early:** {fl}\n", t.name);
            }
            s += &format!(
                "\nTask {}: per-waypoint true errors (mm): {}.\n",
                t.name,
                t.waypoint_errors.iter().map(|e| format!("{:.1}", e * 1e3)).collect::<Vec<_>>().join(", ")
            );
        }
    }
    s += "\n## Calibration\n\n";
    s += &format!("PA-10: {} points, {:.2} mm RMS residual on the table plane.\n", pa10.calibration_points, pa10.calibration_rms_m * 1e3);
    if let Some(h) = hoap3 {
        s += &format!("Hoap-3: {} points, {:.2} mm RMS residual.\n", h.calibration_points, h.calibration_rms_m * 1e3);
    }
    s += "\n## Training (PA-10, square)\n\n";
    // Demote the included report's headings by one level.
    for line in training_report_lines(o, false) {
        if line.starts_with('#') {
            s.push('#');
        }
        s += &line;
        s.push('\n');
    }
    s += "\n## Figures\n\n- `pa10/fig8_square.svg`, `pa10/fig10_square.svg`, `pa10/fig11_square.svg`: path, rotation, contacts (paper Figs. 8, 10, 11)\n- `pa10/fig7_square.svg`: learned and measured responses (Fig. 7)\n- `pa10/learning_curve.svg`: error against pokes, random vs active\n";
    if hoap3.is_some() {
        s += "- `hoap3/fig8_hoap3_point.svg`, `hoap3/fig10_hoap3_point.svg`, `hoap3/fig11_hoap3_point.svg`\n";
    }
    s
}

/// `timing.md`: the wall time of the demo and of each stage, the tasks'
/// planning CPU time and the training time (they vary from run to run).
fn timing_md(pa10: &Part, hoap3: Option<&Part>, times: &[(String, f64)], wall_s: f64, o: &DemoOptions) -> String {
    let mut s = format!("# poke demo: times\n\nWall time {wall_s:.0} s.\n\n## Tasks\n\n");
    s += "| task | planning CPU median (ms) | simulated s | wall s |\n|---|---|---|---|\n";
    for t in std::iter::once(pa10).chain(hoap3).filter_map(|p| p.task.as_ref()) {
        s += &format!("| {} | {:.2} | {:.1} | {:.1} |\n", t.name, t.plan_median_us() * 1e-3, t.sim_s, t.wall_s);
    }
    s += "\n## Stages\n\n| stage | wall s |\n|---|---|\n";
    for (n, t) in times {
        s += &format!("| {n} | {t:.1} |\n");
    }
    s += "\n";
    for line in training_report_lines(o, true) {
        s += line.replacen(TRAINING_TIME, "## Training time (PA-10, square)", 1).as_str();
        s.push('\n');
    }
    s
}

/// `poke demo ARGS`.
pub fn main(args: DemoArgs) -> anyhow::Result<()> {
    let o = options(args);
    std::fs::create_dir_all(&o.out).with_context(|| format!("cannot create {}", o.out.display()))?;
    let logs = o.out.join("logs");
    println!("poke demo: the processes' logs go to {}", logs.display());
    crate::supervisor::set_child_log_dir(Some(logs));
    let wall = Instant::now();
    let n_stages = 5 + if o.skip_hoap3 { 0 } else { 4 };
    let mut st = Stages { n: n_stages, k: 0, t: Instant::now(), wall, times: Vec::new() };
    let half = o.pokes / 2;
    let pa10 = robot_part(
        &o,
        &mut st,
        "pa10",
        "square",
        "square",
        &[("random", half, usize::MAX), ("active", o.pokes - half, 50.min(o.pokes - half))],
        &o.out.join("pa10"),
    );
    if pa10.error.as_deref() == Some("interrupted") {
        return Err(anyhow!("interrupted"));
    }
    let hoap3 = if o.skip_hoap3 {
        None
    } else {
        let h = robot_part(
            &o,
            &mut st,
            "hoap3",
            "small_square",
            "hoap3_point",
            &[("active", o.hoap3_pokes, 50.min(o.hoap3_pokes))],
            &o.out.join("hoap3"),
        );
        if h.error.as_deref() == Some("interrupted") {
            return Err(anyhow!("interrupted"));
        }
        Some(h)
    };
    let wall_s = wall.elapsed().as_secs_f64();
    let w = |name: &str, text: String| {
        std::fs::write(o.out.join(name), text).with_context(|| name.to_string())
    };
    w("summary.json", serde_json::to_string_pretty(&Summary::new(&o, &pa10, hoap3.as_ref(), wall_s))? + "\n")?;
    w("report.md", report_md(&o, &pa10, hoap3.as_ref()))?;
    w("timing.md", timing_md(&pa10, hoap3.as_ref(), &st.times, wall_s, &o))?;
    println!("\n== poke demo: results (wall {wall_s:.0} s; report.md, timing.md and summary.json in {})", o.out.display());
    for p in std::iter::once(&pa10).chain(hoap3.as_ref()) {
        if let Some(t) = &p.task {
            print_task(t);
        }
        if let Some(e) = &p.error {
            println!("stopped: {e}");
        }
    }
    Ok(())
}
