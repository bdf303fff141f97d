//! System tests of `poke task`: the real process set in lockstep pushes the
//! object to a waypoint with a model trained on recorded pokes; the metrics
//! come from the simulator's ground truth. (The planner is unit-tested in
//! `learner::planner`, the metrics in `task_metrics`.)

mod common;

use common::*;
use std::path::Path;
use std::process::Command;

fn run(args: &[&str]) -> (std::process::ExitStatus, String, String) {
    let o = Command::new(bin("poke")).args(args).output().unwrap();
    (o.status, String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

fn json_number(json: &str, key: &str) -> f64 {
    let v: serde_json::Value = serde_json::from_str(json).unwrap_or_else(|e| panic!("not JSON ({e}): {json}"));
    v.get(key).unwrap_or_else(|| panic!("no key {key} in {json}")).as_f64().unwrap_or_else(|| panic!("{key}: {:?} is not a number", v[key]))
}

#[test]
fn a_bad_task_file_is_refused_naming_the_field() {
    let domain = unique_domain("task_bad");
    let dir = log_dir(&domain);
    let task = dir.join("bad.toml");
    std::fs::write(
        &task,
        "name = \"t\"\nrobot = \"pa10\"\nobject = \"square\"\nstart = [0.0, 0.0, 0.0]\nwaypoints = [[0.05, 0.0]]\ntolerance = -1.0\n",
    )
    .unwrap();
    let (status, _, stderr) = run(&["task", "--task", &task.display().to_string(), "--model", "none.toml"]);
    assert_eq!(status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("task tolerance = -1: must be in (0, 0.5] m"), "{stderr}");
}

fn write_task(path: &Path) {
    std::fs::write(
        path,
        "name = \"one_step\"\nrobot = \"pa10\"\nobject = \"square\"\nstart = [0.02, 0.0, 0.0]\n\
         waypoints = [[-0.05, 0.02]]\ntolerance = 0.008\nmax_pokes = 15\nlocal_correction = true\n\
         [planner]\nmin_response = 0.3\npush_max = 0.04\npush_gain = 0.6\n",
    )
    .unwrap();
}

/// The pokes file without its CPU-time column (`plan_us`, the one column a
/// paced run does not repeat).
fn pokes_without_cpu_time(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let skip = header.iter().position(|h| *h == "plan_us").expect("a plan_us column");
    text.lines()
        .map(|l| l.split(',').enumerate().filter(|(i, _)| *i != skip).map(|(_, f)| f).collect::<Vec<_>>().join(","))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The arm matches its nominal model here (`--no-kinematic-error`), so the
/// calibrated camera frame is the true frame and the true error at the
/// waypoint is bounded by the tolerance plus perception's error.
///
/// Then the same task runs twice more at the same time, in two other domains
/// (the three runs compete for the two CPUs): paced lockstep makes every run
/// the same, poke for poke and ground-truth sample for sample. (Before the
/// simulator waited for perception, and perception read the arm's states
/// before each frame, runs side by side differed from the 22nd poke of
/// `square` on.)
#[test]
fn the_object_is_pushed_to_a_waypoint_with_a_trained_model_and_runs_side_by_side_repeat_it() {
    let domain = unique_domain("task_one");
    let dir = log_dir(&domain).join("task");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let d = dir.display().to_string();
    let data = data_dir().join("tests/data/pokes_square_pa10_random.csv");
    let (s, out, err) = run(&["train", "--data-set", &data.display().to_string(), "--out", &d, "--grid", "6,4", "--encoding", "periodic"]);
    assert!(s.success(), "poke train failed:\n{out}\n{err}");
    let cal = dir.join("calibration_exact.toml");
    let (s, out, err) = run(&[
        "calibrate",
        "--robot",
        "pa10",
        "--grid",
        "5",
        "--no-kinematic-error",
        "--out",
        &cal.display().to_string(),
        "--domain",
        domain.name(),
    ]);
    assert!(s.success(), "poke calibrate failed:\n{out}\n{err}");
    let task = dir.join("one_step.toml");
    write_task(&task);
    let task_args = |out: &Path, domain: &str| -> Vec<String> {
        let (model, cal) = (dir.join("model_square.toml"), cal.display().to_string());
        let (task, model, out) = (task.display().to_string(), model.display().to_string(), out.display().to_string());
        ["task", "--task", &task, "--model", &model, "--calibration", &cal, "--no-kinematic-error", "--out", &out, "--domain", domain]
            .map(String::from)
            .to_vec()
    };
    let args = task_args(&dir, domain.name());
    let (s, out, err) = run(&args.iter().map(String::as_str).collect::<Vec<_>>());
    println!("{out}");
    assert!(s.success(), "poke task failed ({s}):\n{out}\n{err}");
    let json = std::fs::read_to_string(dir.join("task_one_step.json")).unwrap();
    assert_eq!(json_number(&json, "waypoints_reached"), 1.0, "{json}");
    let pokes = json_number(&json, "pokes");
    assert!((1.0..=15.0).contains(&pokes), "{json}");
    let e = json_number(&json, "max_waypoint_error_m");
    assert!(e < 0.010, "true distance from the waypoint when declared reached: {e} m (tolerance 8 mm on the perceived pose)");
    // The path error is sampled at camera rate over the whole run.
    let truth = std::fs::read_to_string(dir.join("task_one_step_truth.csv")).unwrap();
    assert!(truth.lines().count() > 30, "{truth}");
    let mean = json_number(&json, "mean_path_error_m");
    assert!(mean.is_finite() && mean >= 0.0 && mean < 0.05, "{json}");
    // One poke row per poke, written as it happened.
    let rows = std::fs::read_to_string(dir.join("task_one_step_pokes.csv")).unwrap();
    assert_eq!(rows.lines().count() as f64, pokes + 1.0, "{rows}");

    // Two more runs, side by side.
    let runs: Vec<_> = ["a", "b"]
        .iter()
        .map(|k| {
            let out = dir.join(format!("repeat_{k}"));
            std::fs::create_dir_all(&out).unwrap();
            let child = Command::new(bin("poke"))
                .args(task_args(&out, &format!("{}_{k}", domain.name())))
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap();
            (out, child)
        })
        .collect();
    // Both finish before anything is asserted: no run outlives the test.
    let runs: Vec<_> = runs.into_iter().map(|(out, child)| (out, child.wait_with_output().unwrap())).collect();
    for (out, o) in runs {
        assert!(o.status.success(), "repeat run failed:\n{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(
            pokes_without_cpu_time(&out.join("task_one_step_pokes.csv")),
            pokes_without_cpu_time(&dir.join("task_one_step_pokes.csv")),
            "a paced run made other pokes ({})",
            out.display()
        );
        assert_eq!(
            std::fs::read_to_string(out.join("task_one_step_truth.csv")).unwrap(),
            truth,
            "a paced run moved the object otherwise ({})",
            out.display()
        );
    }
}
