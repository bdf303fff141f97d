//! System test of observed pokes: a scripted external pusher (sim_robot
//! `--demonstrator`) pokes the square; perception tracks its marker; the
//! learner (`--observe`) records the pokes it sees. Real processes, real
//! iceoryx2, lockstep, one domain.
//!
//! The expected point and angle of contact come from the script's geometry
//! alone: stroke 1 pushes the square centrally along -x (so it only
//! translates, by the stroke's travel past the contact); stroke 2 then pushes
//! the face y = -45 mm off-centre and 20° off its normal; stroke 3 passes
//! beside the object. (The camera looks along +x from x = -0.3 m: the strokes
//! push from the far and the side faces, where the stick's marker does not
//! cover the object's markers in the image.)

mod common;

use common::*;
use poke_runtime::client::StepGate;
use poke_contract::*;
use std::f64::consts::PI;
use std::process::Command;
use std::time::{Duration, Instant};

/// Half side of the square (objects/square.toml), m.
const HALF: f64 = 0.045;
/// The stick's radius, m.
const STICK: f64 = 0.006;
/// The square's initial pose (the PA-10's default).
const OBJECT: [f64; 3] = [0.015, 0.0, 0.0];

/// One stroke: start, direction (deg), length, speed, idle time before.
struct Stroke {
    start: [f64; 2],
    direction_deg: f64,
    length: f64,
    speed: f64,
    after_s: f64,
}

const STROKES: [Stroke; 3] = [
    // Central push along -x into the face x = +45 mm.
    // It waits 5 s: the robot parks its arm out of the camera's view first.
    Stroke { start: [0.13, 0.0], direction_deg: 180.0, length: 0.09, speed: 0.04, after_s: 5.0 },
    // Off-centre push into the face y = -45 mm, 20° off its normal.
    Stroke { start: [-0.0115, -0.1074], direction_deg: 70.0, length: 0.085, speed: 0.04, after_s: 1.5 },
    // Passes 10 cm beside the square: no contact.
    Stroke { start: [-0.10, 0.15], direction_deg: 0.0, length: 0.15, speed: 0.05, after_s: 1.5 },
];

fn script() -> String {
    let mut s = format!("stick_radius = {STICK}\nmarker_rgb = [230, 200, 40]\nmarker_height = 0.06\nmarker_radius = 0.009\n");
    for k in &STROKES {
        s += &format!(
            "[[stroke]]\nstart = [{}, {}]\ndirection_deg = {}\nlength = {}\nspeed = {}\nafter_s = {}\n",
            k.start[0], k.start[1], k.direction_deg, k.length, k.speed, k.after_s
        );
    }
    s
}

/// Expected (phi, alpha) of strokes 1 and 2, rad, from the script geometry.
fn expected() -> [(f64, f64); 2] {
    // Stroke 1: touches the face x = +HALF at its centre (phi = 0, alpha = 0)
    // and pushes the square along -x by the travel past the contact.
    let s1 = &STROKES[0];
    let touch_x = OBJECT[0] + HALF + STICK;
    let shift = touch_x - (s1.start[0] - s1.length);
    assert!(shift > 0.01, "stroke 1 does not reach the square");
    let centre = [OBJECT[0] - shift, OBJECT[1]];
    // Stroke 2: where its path meets the line y = centre_y - HALF - STICK.
    let s2 = &STROKES[1];
    let (sn, cs) = s2.direction_deg.to_radians().sin_cos();
    let y_touch = centre[1] - HALF - STICK;
    let along = (y_touch - s2.start[1]) / sn;
    let x_local = s2.start[0] + along * cs - centre[0];
    assert!(x_local.abs() < HALF, "stroke 2 misses the face");
    let phi2 = (-HALF).atan2(x_local).rem_euclid(2.0 * PI);
    // Inward normal of the face y = -HALF is +y (90°).
    let alpha2 = (s2.direction_deg - 90.0).to_radians();
    [(0.0, 0.0), (phi2, alpha2)]
}

fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(2.0 * PI);
    if d > PI {
        2.0 * PI - d
    } else {
        d
    }
}

#[test]
fn the_learner_records_the_demonstrators_pokes_and_not_its_misses() {
    let domain = unique_domain("observe");
    let dir = log_dir(&domain);
    let cal = dir.join("calibration.toml");
    let out = Command::new(bin("poke"))
        .args(["calibrate", "--robot", "pa10", "--no-kinematic-error", "--grid", "5", "--out"])
        .arg(&cal)
        .args(["--domain", domain.name()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "calibrate failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let script_path = dir.join("demonstrator.toml");
    std::fs::write(&script_path, script()).unwrap();
    let csv = dir.join("observed.csv");
    let _ = std::fs::remove_file(&csv);
    let (script_s, cal_s, csv_s) =
        (script_path.display().to_string(), cal.display().to_string(), csv.display().to_string());
    let pose = format!("{},{},{}", OBJECT[0], OBJECT[1], OBJECT[2]);

    let n = node(&domain);
    let mut gate = StepGate::new(&n).unwrap();
    // Parked at tick 0 until every process is up: the script's clock is the
    // simulator's, so nothing may happen before the learner listens.
    let mut sim = Proc::start_in(
        &domain,
        "sim_robot",
        &["--lockstep", "--park", "--robot", "pa10", "--no-kinematic-error", "--object-pose", &pose, "--demonstrator", &script_s],
    );
    let mut rt = Proc::start_in(&domain, "rt_control", &["--lockstep", "--robot", "pa10"]);
    let mut per = Proc::start_in(&domain, "perception", &["--robot", "pa10", "--calibration", &cal_s]);
    let mut learn = Proc::start_in(&domain, "learner", &["--object", "square", "--observe", &csv_s]);
    wait_ready(
        &n,
        &[ProcessKind::Hardware, ProcessKind::RtControl, ProcessKind::Perception, ProcessKind::Learner],
        &mut [&mut sim, &mut rt, &mut per, &mut learn],
        Duration::from_secs(60),
    );
    // Park the robot's pusher high in the far corner, out of the way of the
    // object and of the camera's view of it, before the first stroke.
    gate.run_until(100, Duration::from_secs(60)).unwrap();
    let mut client = poke_runtime::client::ControllerClient::new(&n).unwrap();
    let park = send_park_goal(&mut client);
    let first_stroke_tick = (STROKES[0].after_s * 1000.0) as u64;
    gate.run_until(first_stroke_tick - 500, Duration::from_secs(120)).unwrap();
    client
        .wait_goal(park, Duration::from_secs(10), |_| {})
        .unwrap_or_else(|e| panic!("the arm did not park before the first stroke: {e:?}
{}", rt.log_text()));
    // Run the whole script plus 2 s for the last settle.
    let end_s: f64 = STROKES.iter().map(|k| k.after_s + k.length / k.speed).sum::<f64>() + 2.0;
    let end_tick = (end_s * 1000.0) as u64;
    gate.run_until(end_tick, Duration::from_secs(600)).unwrap_or_else(|e| {
        panic!("the simulator did not reach tick {end_tick}: {e:?}\n{}\n{}", sim.log_text(), learn.log_text())
    });
    // Let the learner catch up with the last frames (its heartbeat carries
    // the newest exposure time it has read).
    let beats = heartbeat(&n).unwrap().subscriber_builder().create().unwrap();
    let start = Instant::now();
    let last_frame_ns = (end_tick - 100) * 1_000_000;
    loop {
        let mut caught_up = false;
        while let Ok(Some(s)) = beats.receive() {
            let hb = s.payload();
            caught_up |= hb.process == ProcessKind::Learner.code() && hb.robot_time_ns >= last_frame_ns;
        }
        if caught_up {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(60), "the learner did not catch up:\n{}", learn.log_text());
        std::thread::sleep(Duration::from_millis(50));
    }
    learn.stop();
    let learn_log = learn.log_text();
    let rows = learner::dataset::PokeDataset::load(&csv).unwrap_or_else(|e| panic!("{e}\n{learn_log}"));
    let exp = expected();
    let mut json = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        let (phi, alpha) = exp.get(i).copied().unwrap_or((f64::NAN, f64::NAN));
        json.push(format!(
            "{{\"phi_deg\":{:.2},\"expected_phi_deg\":{:.2},\"alpha_deg\":{:.2},\"expected_alpha_deg\":{:.2},\"push_length\":{:.4},\"speed\":{:.4},\"vx\":{:.4},\"vy\":{:.4},\"omega\":{:.4},\"flags\":{},\"source\":\"{}\"}}",
            r.phi.to_degrees(),
            phi.to_degrees(),
            r.alpha.to_degrees(),
            alpha.to_degrees(),
            r.push_length,
            r.speed,
            r.vx,
            r.vy,
            r.omega,
            r.flags,
            r.source.as_str()
        ));
    }
    println!("{{\"test\":\"observe\",\"rows\":{},\"pokes\":[{}]}}", rows.len(), json.join(","));
    assert_eq!(rows.len(), 2, "expected the 2 pokes that touched, not the miss; learner log:\n{learn_log}\nperception log:\n{}", per.log_text());
    for (i, (r, (phi, alpha))) in rows.iter().zip(exp).enumerate() {
        assert_eq!(r.source, learner::record::Source::Observed, "poke {i}");
        assert_eq!(r.object, "square");
        assert!(r.flags & learner::record::quality::VALID != 0, "poke {i} not valid: {r:?}");
        let (dp, da) = (angle_diff(r.phi, phi).to_degrees(), angle_diff(r.alpha, alpha).to_degrees());
        assert!(dp < 5.0, "poke {i}: phi {:.2} deg vs {:.2} deg from the script", r.phi.to_degrees(), phi.to_degrees());
        assert!(da < 5.0, "poke {i}: alpha {:.2} deg vs {:.2} deg from the script", r.alpha.to_degrees(), alpha.to_degrees());
    }
    // Stroke 1 pushes along the object's -x; stroke 2 along +y, right of the
    // centre: the square turns counter-clockwise.
    let (a, b) = (&rows[0], &rows[1]);
    assert!(a.vx < -0.3 && a.vy.abs() < 0.3 * a.vx.abs(), "poke 1 response {:?}", [a.vx, a.vy, a.omega]);
    assert!(b.vy > 0.1 && b.omega > 0.0, "poke 2 response {:?}", [b.vx, b.vy, b.omega]);
    assert!(rows.iter().all(|r| r.t_end_ns > r.t_start_ns));
}
