//! The paper's loop on hardware: calibrate -> explore -> train -> task in
//! realtime, each executive attached (`--attach DOMAIN`) to a set started by
//! `poke run --hardware CMD --idle`, with sim_robot as the command: plain
//! realtime hardware, no step permits, and no simulator service used by
//! the executives.
//!
//! When an executive asks for the object to be put somewhere (a line
//! starting with `PLACE_REQUEST`, the pose in the table's frame), the test
//! plays the person: its "hand" moves the object there through sim_robot's
//! reset service. The hand is the test's, not the executive's: at the end
//! the simulator's reset counter must equal the hand's moves.
//!
//! Asserted: what must hold whatever the timing: the data set complete with
//! each poke once, a model file, a task result with the waypoints reached
//! (or not) and the perceived error of each reached one. Not the timing.

mod common;

use common::*;
use iceoryx2::prelude::*;
use learner::PokeDataset;
use poke_contract::*;
use poke_description::RobotDescription;
use poke_executive::{PLACED_LINE, PLACE_REQUEST};
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Pokes of the exploration.
const POKES: usize = 30;
/// The task's pose budget: pokes before it stops.
const TASK_MAX_POKES: usize = 12;

/// `poke ARGS` with its stdout read line by line into `log` (and shown to
/// `each`); returns its exit status.
fn poke(log: &Path, args: &[String], mut each: impl FnMut(&str)) -> (std::process::ExitStatus, String) {
    let mut child = Command::new(bin("poke"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(log.with_extension("stderr")).unwrap())
        .spawn()
        .unwrap();
    let mut text = String::new();
    let mut file = std::fs::File::create(log).unwrap();
    for line in BufReader::new(child.stdout.take().unwrap()).lines() {
        let Ok(line) = line else { break };
        let _ = writeln!(file, "{line}");
        each(&line);
        text.push_str(&line);
        text.push('\n');
    }
    (child.wait().unwrap(), text)
}

/// A set of `poke run --hardware CMD --idle`, stopped (SIGTERM) on drop.
struct HardwareSet(Child);

impl HardwareSet {
    fn start(domain: &Domain, hardware: &str, extra: &[&str], log: &Path) -> HardwareSet {
        let mut child = Command::new(bin("poke"))
            .args(["run", "--hardware", hardware, "--idle", "--duration", "0", "--robot", "pa10", "--object", "square"])
            .args(["--domain", domain.name()])
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(log.with_extension("stderr")).unwrap())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        let start = Instant::now();
        loop {
            match lines.next() {
                Some(Ok(l)) if l.contains("processes ready") => break,
                Some(Ok(_)) => {}
                _ => panic!("poke run --hardware ended before the set was ready; see {}", log.with_extension("stderr").display()),
            }
            assert!(start.elapsed() < Duration::from_secs(60), "set not ready in 60 s");
        }
        // Keep draining its stdout (status lines) so that it never blocks.
        std::thread::spawn(move || for _ in lines {});
        HardwareSet(child)
    }
}

impl Drop for HardwareSet {
    fn drop(&mut self) {
        unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(20) {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The test's hand: puts the object where an executive asked (the pose after
/// `PLACE_REQUEST ... = [`, table frame = the simulator's world), through
/// sim_robot's reset service.
struct Hand {
    client: iceoryx2::port::client::Client<Ipc, SimReset, (), SimResetReply, ()>,
    moves: Arc<AtomicU64>,
    _node: Node<Ipc>,
}

impl Hand {
    fn new(domain: &Domain) -> Hand {
        let node = node(domain);
        let client = sim_reset(&node).unwrap().client_builder().create().unwrap();
        Hand { client, moves: Arc::new(AtomicU64::new(0)), _node: node }
    }

    /// Acts on one line of an executive's output.
    fn on_line(&self, line: &str) {
        let Some(rest) = line.strip_prefix(PLACE_REQUEST) else { return };
        let inner = rest.split("= [").nth(1).and_then(|r| r.split(']').next()).expect("a pose in the request");
        let v: Vec<f64> = inner.split(',').map(|x| x.trim().parse().unwrap()).collect();
        let n = self.moves.fetch_add(1, Ordering::SeqCst) + 1;
        let pending = self.client.send_copy(SimReset { request_id: n, object_pose: [v[0], v[1], v[2]] }).unwrap();
        let t = Instant::now();
        loop {
            if let Ok(Some(r)) = pending.receive() {
                assert_eq!(r.payload().accepted, 1, "the simulator refused the hand's pose {v:?}");
                return;
            }
            assert!(t.elapsed() < Duration::from_secs(10), "no reply of the simulator to the hand");
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    fn moves(&self) -> u64 {
        self.moves.load(Ordering::SeqCst)
    }
}

/// The simulator's reset counter (its heartbeat's counter 6).
fn sim_resets(domain: &Domain) -> u64 {
    let node = node(domain);
    let sub = heartbeat(&node).unwrap().subscriber_builder().create().unwrap();
    let t = Instant::now();
    loop {
        while let Ok(Some(h)) = sub.receive() {
            if h.payload().process == ProcessKind::Hardware.code() {
                return h.payload().counters[6];
            }
        }
        assert!(t.elapsed() < Duration::from_secs(5), "no hardware heartbeat");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn calibrate_explore_train_and_task_run_in_realtime_on_hardware() {
    let wall = Instant::now();
    let domain = unique_domain("realtime_pipeline");
    let dir = log_dir(&domain);
    let out = dir.join("out");
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let s = |x: &str| x.to_string();
    let d = s(domain.name());
    // The hardware runs at real-time priority, as a bridge would (below
    // rt_control's 40): at normal priority on this loaded machine its ticks
    // stall for more than the stale limit now and then.
    let sim = format!("chrt -f 30 {}", bin("sim_robot").display());

    // 1. Calibrate on a clear table: the person set the object aside (at the
    // table corner farthest from the reach box) before starting.
    let desc = RobotDescription::load(&data_dir().join("robots/pa10.toml")).unwrap();
    let t = &desc.tools[0];
    let c = [(t.reach_min[0] + t.reach_max[0]) * 0.5, (t.reach_min[1] + t.reach_max[1]) * 0.5];
    let far = [[0.22, 0.32], [0.22, -0.32], [-0.22, 0.32], [-0.22, -0.32]]
        .into_iter()
        .max_by(|a: &[f64; 2], b| ((a[0] - c[0]).hypot(a[1] - c[1])).total_cmp(&(b[0] - c[0]).hypot(b[1] - c[1])))
        .unwrap();
    let cal = out.join("calibration_pa10.toml");
    let t0 = Instant::now();
    {
        let hw = format!("{sim} --realtime --domain {{domain}} --robot pa10 --object square --object-pose {},{},0", far[0], far[1]);
        let _set = HardwareSet::start(&domain, &hw, &[], &dir.join("set_calibrate.log"));
        let (st, text) = poke(
            &dir.join("calibrate.log"),
            &[s("calibrate"), s("--attach"), d.clone(), s("--robot"), s("pa10"), s("--grid"), s("4"), s("--out"), cal.display().to_string()],
            |_| {},
        );
        println!("{text}");
        assert!(st.success(), "poke calibrate --attach failed ({st}):\n{text}");
        assert!(text.contains("points") && cal.is_file(), "{text}");
    }
    let calibrate_s = t0.elapsed().as_secs_f64();

    // 2. Explore on a set whose perception maps with that calibration; the
    // object stands outside the pokeable region, so the campaign's first
    // step asks for it to be put back.
    let hw = format!("{sim} --realtime --domain {{domain}} --robot pa10 --object square --seed 1 --object-pose 0.19,0.21,0");
    let set = HardwareSet::start(&domain, &hw, &["--calibration", &cal.display().to_string()], &dir.join("set.log"));
    let hand = Hand::new(&domain);
    let t1 = Instant::now();
    let (st, text) = poke(
        &dir.join("explore.log"),
        &[
            s("explore"),
            s("--attach"),
            d.clone(),
            s("--pokes"),
            POKES.to_string(),
            s("--robot"),
            s("pa10"),
            s("--object"),
            s("square"),
            s("--out"),
            out.display().to_string(),
            s("--calibration"),
            cal.display().to_string(),
        ],
        |l| hand.on_line(l),
    );
    let explore_s = t1.elapsed().as_secs_f64();
    println!("{text}");
    assert!(st.success(), "poke explore --attach failed ({st}):\n{text}");
    let csv = out.join("pokes_square.csv");
    let records = PokeDataset::load(&csv).unwrap();
    assert_eq!(records.len(), POKES, "every poke recorded");
    // Each poke once: push start times strictly increasing, every row complete.
    for w in records.windows(2) {
        assert!(w[1].t_start_ns > w[0].t_start_ns, "a poke recorded twice or out of order: {:?} / {:?}", w[0], w[1]);
    }
    for r in &records {
        assert!(r.phi.is_finite() && r.alpha.is_finite() && r.speed > 0.0 && r.t_end_ns >= r.t_start_ns, "{r:?}");
        assert!(!r.is_valid() || (r.vx.is_finite() && r.vy.is_finite() && r.omega.is_finite()), "a valid row without a response: {r:?}");
    }
    let valid = records.iter().filter(|r| r.is_valid()).count();
    assert!(text.contains(&format!("{POKES} pokes recorded")), "{text}");
    let explore_moves = hand.moves();
    assert!(explore_moves >= 1 && text.contains(PLACED_LINE), "the campaign asked for the object to be put back:\n{text}");

    // 3. Train.
    let t2 = Instant::now();
    let o = Command::new(bin("poke"))
        .args(["train", "--data-set", &csv.display().to_string(), "--out", &out.display().to_string(), "--grid", "6,4"])
        .output()
        .unwrap();
    let train_s = t2.elapsed().as_secs_f64();
    assert!(o.status.success(), "poke train failed:\n{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let model = out.join("model_square.toml");
    assert!(model.is_file(), "no model written");

    // 4. A short task: a two-waypoint line from the square task's start, a
    // budget of TASK_MAX_POKES pokes.
    let square = std::fs::read_to_string(data_dir().join("tasks/square.toml")).unwrap();
    let line: String = square
        .lines()
        .map(|l| {
            if l.starts_with("name =") {
                "name = \"rt_line\"".to_string()
            } else if l.starts_with("waypoints =") {
                "waypoints = [[-0.03, 0.0], [-0.08, 0.0]]".to_string()
            } else if l.starts_with("tolerance =") {
                "tolerance = 0.008".to_string()
            } else if l.starts_with("max_pokes =") {
                format!("max_pokes = {TASK_MAX_POKES}")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let task_file = out.join("rt_line.toml");
    std::fs::write(&task_file, line).unwrap();
    let t3 = Instant::now();
    let (st, text) = poke(
        &dir.join("task.log"),
        &[
            s("task"),
            s("--attach"),
            d.clone(),
            s("--task"),
            task_file.display().to_string(),
            s("--model"),
            model.display().to_string(),
            s("--calibration"),
            cal.display().to_string(),
            s("--out"),
            out.display().to_string(),
        ],
        |l| hand.on_line(l),
    );
    let task_s = t3.elapsed().as_secs_f64();
    println!("{text}");
    let resets = sim_resets(&domain);
    let moves = hand.moves();
    drop(hand);
    drop(set);
    // The task's exit status says whether every waypoint was reached; either
    // way it must have run and written its result.
    let json = read_json(&out.join("task_rt_line.json"));
    let reached = json_number(&json, "waypoints_reached") as usize;
    let perceived: Vec<f64> = json["perceived_errors_m"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let pokes = json_number(&json, "pokes") as usize;
    let failure = json["failure"].as_str().unwrap_or("").to_string();
    assert!(failure.is_empty() || !failure.contains("interrupted"), "{failure}");
    assert_eq!(st.success(), reached == 2 && failure.is_empty(), "exit status against the result: {failure}\n{text}");
    assert_eq!(perceived.len(), reached, "a perceived error per reached waypoint");
    assert!(perceived.iter().all(|e| e.is_finite() && *e <= 0.008 + 1e-9), "{perceived:?}");
    assert!(pokes <= TASK_MAX_POKES, "the task kept its pose budget");
    assert!(text.contains(PLACED_LINE), "the task waited for the object placed at its start:\n{text}");
    assert!(text.contains("perceived (perception, always measured)"), "{text}");
    // The executives used no simulator reset: every reset is the hand's.
    assert_eq!(resets, moves, "sim resets {resets} vs the test's hand moves {moves}");
    assert!(moves > explore_moves, "the task asked for the object at its start");
    println!(
        "{{\"test\":\"realtime_pipeline\",\"pokes_recorded\":{},\"valid\":{valid},\"hand_moves\":{moves},\"explore_hand_moves\":{explore_moves},\"task_waypoints_reached\":{reached},\"task_pokes\":{pokes},\"perceived_errors_m\":{perceived:?},\"failure\":{:?},\"calibrate_s\":{calibrate_s:.1},\"explore_s\":{explore_s:.1},\"train_s\":{train_s:.1},\"task_s\":{task_s:.1},\"wall_s\":{:.1}}}",
        records.len(),
        failure,
        wall.elapsed().as_secs_f64()
    );
}
