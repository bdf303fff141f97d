//! System test: the real sim_robot, rt_control, perception and poke_recorder
//! binaries record a short lockstep run with the object in view; the
//! recording is replayed into a fresh perception, whose object poses must
//! match the recorded ones. `status` is checked on the running set, also
//! with a frozen (stopped) perception.
//!
//! Needs the workspace's binaries next to this test's directory
//! (`cargo build` first, or `cargo test --workspace`).

use poke_contract::*;
use poke_runtime::client::{ControllerClient, StepGate};
use poke_tools::replay::{replay, ReplayArgs};
use poke_tools::{status, Topic};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn bin(name: &str) -> PathBuf {
    let dir = std::env::current_exe().unwrap().parent().unwrap().parent().unwrap().to_path_buf();
    let p = dir.join(name);
    assert!(p.is_file(), "{} is not built; run `cargo build` (the workspace) first", p.display());
    p
}

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

struct TestDomain(Domain);
impl Drop for TestDomain {
    fn drop(&mut self) {
        let _ = release_domain(&self.0);
    }
}

fn domain(name: &str) -> TestDomain {
    TestDomain(Domain::new(&format!("t{}_{name}", std::process::id())).unwrap())
}

fn log_dir(d: &Domain) -> PathBuf {
    let p = std::env::temp_dir().join("poke-tools-tests").join(d.name());
    std::fs::create_dir_all(&p).unwrap();
    p
}

/// A child stopped with SIGTERM (then SIGKILL) and reaped on drop.
struct Proc {
    name: String,
    child: Child,
    log: PathBuf,
}

impl Proc {
    fn start(d: &Domain, name: &str, args: &[&str]) -> Proc {
        let log = log_dir(d).join(format!("{name}.log"));
        let out = std::fs::File::create(&log).unwrap();
        let child = Command::new(bin(name))
            .args(["--domain", d.name()])
            .args(args)
            .env("POKE_DATA", data_dir())
            .stdin(Stdio::null())
            .stdout(out.try_clone().unwrap())
            .stderr(out)
            .spawn()
            .unwrap();
        Proc { name: name.into(), child, log }
    }
    fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
    fn signal(&self, sig: i32) {
        unsafe { libc::kill(self.child.id() as i32, sig) };
    }
    fn stop(&mut self) -> std::process::ExitStatus {
        if let Ok(Some(s)) = self.child.try_wait() {
            return s;
        }
        self.signal(libc::SIGTERM);
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(10) {
            if let Ok(Some(s)) = self.child.try_wait() {
                return s;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.child.kill();
        self.child.wait().unwrap()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.stop();
    }
}

fn wait_ready(node: &iceoryx2::node::Node<Ipc>, kinds: &[ProcessKind], procs: &mut [&mut Proc]) {
    let sub = heartbeat(node).unwrap().subscriber_builder().create().unwrap();
    let mut ready = vec![false; kinds.len()];
    let start = Instant::now();
    while !ready.iter().all(|r| *r) {
        while let Ok(Some(s)) = sub.receive() {
            for (i, k) in kinds.iter().enumerate() {
                ready[i] |= s.payload().process == k.code() && s.payload().state == ProcessState::Ready.code();
            }
        }
        for p in procs.iter_mut() {
            if let Ok(Some(st)) = p.child.try_wait() {
                panic!("{} exited early ({st}):\n{}", p.name, p.log_text());
            }
        }
        assert!(start.elapsed() < Duration::from_secs(60), "not ready: {kinds:?} {ready:?}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn wait_log(p: &mut Proc, needle: &str) {
    let start = Instant::now();
    while !p.log_text().contains(needle) {
        if let Ok(Some(st)) = p.child.try_wait() {
            panic!("{} exited early ({st}):\n{}", p.name, p.log_text());
        }
        assert!(start.elapsed() < Duration::from_secs(60), "{} did not print {needle:?}:\n{}", p.name, p.log_text());
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Object poses of a recording, by stamp.
fn recorded_poses(path: &std::path::Path) -> BTreeMap<u64, ObjectPoseEstimate> {
    use poke_tools::JsonMessage;
    let bytes = std::fs::read(path).unwrap();
    let mut out = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == OBJECT_POSE {
            let p = ObjectPoseEstimate::from_json(&serde_json::from_slice(&m.data).unwrap()).unwrap();
            out.insert(p.stamp.t_ns, p);
        }
    }
    out
}

#[test]
fn a_recorded_lockstep_run_replays_into_perception_with_the_same_object_poses() {
    let rec = domain("rec");
    let dir = log_dir(&rec.0);
    let cal = dir.join("calibration.toml");
    let cal_s = cal.display().to_string();
    let out = Command::new(bin("poke"))
        .args(["calibrate", "--robot", "pa10", "--grid", "4", "--domain", rec.0.name(), "--out", &cal_s])
        .env("POKE_DATA", data_dir())
        .output()
        .unwrap();
    assert!(out.status.success(), "calibrate failed:\n{}\n{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));

    // Record: the set in lockstep, parked at tick 0 until the recorder is up.
    let file = dir.join("run.mcap");
    let file_s = file.display().to_string();
    let n = create_node(&rec.0, "test").unwrap();
    let mut gate = StepGate::new(&n).unwrap();
    let mut sim = Proc::start(&rec.0, "sim_robot", &["--lockstep", "--robot", "pa10", "--park"]);
    let mut rt = Proc::start(&rec.0, "rt_control", &["--lockstep", "--robot", "pa10"]);
    let mut per = Proc::start(&rec.0, "perception", &["--robot", "pa10", "--calibration", &cal_s]);
    wait_ready(&n, &[ProcessKind::Hardware, ProcessKind::RtControl, ProcessKind::Perception], &mut [&mut sim, &mut rt, &mut per]);
    let mut recorder = Proc::start(&rec.0, "poke_recorder", &["--out", &file_s, "--camera-hz", "1000"]);
    wait_log(&mut recorder, poke_tools::recorder::READY_LINE);
    let mut client = ControllerClient::new(&n).unwrap();
    gate.run_until(10, Duration::from_secs(60)).unwrap();
    // The pusher goes high into the far corner, out of the camera's view of the object.
    let mut goal = PusherGoal { goal_id: client.new_goal_id(), kind: GoalKind::Polyline.code(), n_points: 1, speed: 0.15, ..Default::default() };
    goal.points[0] = [0.18, -0.18, 0.14];
    client.send_goal(&goal, Duration::from_secs(10)).unwrap();
    // status measures while the set runs.
    let status_domain = rec.0.clone();
    let measuring = std::thread::spawn(move || status::collect(&status_domain, Duration::from_millis(1500)).unwrap());
    gate.run_until(2500, Duration::from_secs(120)).unwrap();
    let running = measuring.join().unwrap();
    println!("{}", running.render());
    let names: Vec<&str> = running.nodes.iter().map(|n| n.name.as_str()).collect();
    for want in ["sim_robot", "rt_control", "perception", "recorder"] {
        assert!(names.contains(&want), "status lists no {want}: {names:?}");
    }
    let js = running.rates.iter().find(|r| r.topic == Topic::JointState).expect("joint state rate");
    assert!(js.published > 0 && js.per_robot_s.is_some_and(|r| (990.0..=1010.0).contains(&r)), "{js:?}");

    // A frozen perception (SIGSTOP) is shown by name; the parked set goes on beating.
    per.signal(libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(600));
    let frozen = status::collect(&rec.0, Duration::from_millis(700)).unwrap();
    per.signal(libc::SIGCONT);
    println!("{}", frozen.render());
    assert_eq!(frozen.frozen(), vec!["perception".to_string()], "{}", frozen.render());

    let status = recorder.stop();
    assert!(status.success(), "recorder: {status}\n{}", recorder.log_text());
    println!("{}", recorder.log_text());
    drop((sim, rt, per));
    let recorded = recorded_poses(&file);
    let valid = recorded.values().filter(|p| p.valid == 1).count();
    assert!(valid >= 20, "only {valid} valid object poses recorded of {}", recorded.len());

    // Replay into a fresh perception in its own domain.
    let play = domain("play");
    let n2 = create_node(&play.0, "test").unwrap();
    let poses = object_pose(&n2).unwrap().subscriber_builder().create().unwrap();
    let mut per2 = Proc::start(&play.0, "perception", &["--robot", "pa10", "--calibration", &cal_s]);
    wait_ready(&n2, &[ProcessKind::Perception], &mut [&mut per2]);
    let args = ReplayArgs { file: file.clone(), speed: 0.0, wait_frame_done: true, controller_status: false, no_camera: false, domain: play.0.clone() };
    let player = std::thread::spawn(move || replay(&args).unwrap());
    let mut replayed = BTreeMap::new();
    let drain = |replayed: &mut BTreeMap<u64, ObjectPoseEstimate>| {
        while let Ok(Some(s)) = poses.receive() {
            replayed.insert(s.payload().stamp.t_ns, *s.payload());
        }
    };
    while !player.is_finished() {
        drain(&mut replayed);
        std::thread::sleep(Duration::from_millis(2));
    }
    let counts = player.join().unwrap();
    drain(&mut replayed);
    println!("replay: {counts:?}");
    assert_eq!(counts.frame_done_timeouts, 0);
    let mut max_diff = 0.0f64;
    let mut matched = 0;
    for (t, r) in &replayed {
        let o = recorded.get(t).unwrap_or_else(|| panic!("replayed pose at {t} ns was not recorded"));
        assert_eq!(r.valid, o.valid, "validity differs at {t} ns");
        if r.valid == 1 {
            for i in 0..3 {
                max_diff = max_diff.max((r.pose[i] - o.pose[i]).abs());
            }
            matched += 1;
        }
    }
    println!("{{\"test\":\"replay_object_poses\",\"frames\":{},\"valid_poses_matched\":{matched},\"max_pose_difference\":{max_diff:e}}}", counts.frames);
    assert_eq!(replayed.len() as u64, counts.frames, "one pose per replayed frame");
    assert!(matched >= 20, "only {matched} valid poses compared");
    assert!(max_diff <= 1e-12, "replayed poses differ from the recorded ones by up to {max_diff}");
}
