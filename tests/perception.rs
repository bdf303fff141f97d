//! System tests of perception with real processes: robustness to bad camera
//! input, and accuracy against the simulator's ground truth after the
//! robot-driven calibration.

mod common;

use common::*;
use poke_contract::*;
use std::process::Command;
use std::time::{Duration, Instant};

fn heartbeat_of(
    sub: &iceoryx2::port::subscriber::Subscriber<Ipc, Heartbeat, ()>,
    kind: ProcessKind,
    last: &mut Option<Heartbeat>,
) {
    while let Ok(Some(s)) = sub.receive() {
        if s.payload().process == kind.code() {
            *last = Some(*s.payload());
        }
    }
}

#[test]
fn perception_reports_bad_frames_and_a_silent_camera_and_carries_on() {
    let domain = unique_domain("badframes");
    let mut per = Proc::start_in(&domain, "perception", &["--robot", "pa10"]);
    let n = node(&domain);
    wait_ready(&n, &[ProcessKind::Perception], &mut [&mut per], Duration::from_secs(30));
    // The test is the camera.
    let camera = camera_image(&n)
        .unwrap()
        .publisher_builder()
        .initial_max_slice_len(640 * 480 * 3)
        .create()
        .unwrap();
    let ready = camera_image_ready(&n).unwrap().notifier_builder().create().unwrap();
    let beats = heartbeat(&n).unwrap().subscriber_builder().create().unwrap();
    let send = |h: FrameHeader, len: usize, fill: u8| {
        let s = camera.loan_slice_uninit(len).unwrap();
        let mut s = s.write_from_fn(|_| fill);
        *s.user_header_mut() = h;
        s.send().unwrap();
        ready.notify().unwrap();
        std::thread::sleep(Duration::from_millis(30));
    };
    let good = FrameHeader { width: 640, height: 480, stride: 1920, format: PixelFormat::Rgb8.code(), ..Default::default() };
    send(FrameHeader { width: 800, ..good }, 640 * 480 * 3, 0); // wrong size
    send(FrameHeader { format: 9, ..good }, 640 * 480 * 3, 0); // unknown format
    send(good, 1000, 0); // truncated
    send(FrameHeader { stride: 100, ..good }, 640 * 480 * 3, 0); // stride below width x 3
    send(good, 640 * 480 * 3, 90); // a valid frame of a grey table: no markers
    std::thread::sleep(Duration::from_millis(400));
    let mut last = None;
    heartbeat_of(&beats, ProcessKind::Perception, &mut last);
    let hb = last.expect("no heartbeat");
    assert_eq!(hb.counters[1], 4, "frames rejected, heartbeat {:?}\n{}", hb.counters, per.log_text());
    assert_eq!(hb.counters[0], 1, "frames processed, heartbeat {:?}", hb.counters);
    // The camera goes silent: perception says so and keeps running.
    let start = Instant::now();
    loop {
        heartbeat_of(&beats, ProcessKind::Perception, &mut last);
        if last.as_ref().is_some_and(|h| h.detail().contains("camera silent")) {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(10), "no report of the silent camera: {:?}", last.map(|h| h.detail()));
        std::thread::sleep(Duration::from_millis(50));
    }
    send(good, 640 * 480 * 3, 90);
    assert!(per.child.try_wait().unwrap().is_none(), "perception died:\n{}", per.log_text());
    let log = per.log_text();
    for needle in ["width", "format", "Truncated", "stride"] {
        assert!(log.to_lowercase().contains(&needle.to_lowercase()), "no reason naming {needle} in:\n{log}");
    }
    assert!(log.contains("no camera frame for 2 s"), "{log}");
    assert!(log.contains("arriving again"), "{log}");
}

/// Calibrates, then places the object at poses over the reachable region
/// (sim-only reset) and compares perception's poses with the truth.
/// Returns (position RMS m, heading RMS rad, n, invalid, position RMS m of
/// the poses taken into the table frame by the calibration's registration).
fn pose_accuracy(kinematic_error: bool) -> (f64, f64, usize, usize, Option<f64>) {
    let domain = unique_domain(if kinematic_error { "acc_err" } else { "acc_noerr" });
    let cal = log_dir(&domain).join("calibration.toml");
    let mut cal_args = vec![
        "calibrate".to_string(),
        "--robot".into(),
        "pa10".into(),
        "--domain".into(),
        domain.name().into(),
        "--out".into(),
        cal.display().to_string(),
    ];
    if !kinematic_error {
        cal_args.push("--no-kinematic-error".into());
    }
    let out = Command::new(bin("poke")).args(&cal_args).output().unwrap();
    assert!(out.status.success(), "calibrate failed:\n{}\n{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    println!("{}", String::from_utf8_lossy(&out.stdout).lines().filter(|l| l.contains("residuals") || l.contains("evaluation")).collect::<Vec<_>>().join("\n"));

    let registration = perception::Calibration::load(&cal).unwrap().registration;
    let mut sq_reg = 0.0;
    let mut sim_args = vec!["--lockstep", "--robot", "pa10"];
    if !kinematic_error {
        sim_args.push("--no-kinematic-error");
    }
    let mut sim = Proc::start_in(&domain, "sim_robot", &sim_args);
    let mut rt = Proc::start_in(&domain, "rt_control", &["--lockstep", "--robot", "pa10"]);
    let cal_s = cal.display().to_string();
    let mut per = Proc::start_in(&domain, "perception", &["--robot", "pa10", "--calibration", &cal_s]);
    let n = node(&domain);
    wait_ready(
        &n,
        &[ProcessKind::Hardware, ProcessKind::RtControl, ProcessKind::Perception],
        &mut [&mut sim, &mut rt, &mut per],
        Duration::from_secs(30),
    );
    // Park the pusher high in the far corner, out of the way of the object
    // and of the camera's view of it.
    let mut client = poke_runtime::client::ControllerClient::new(&n).unwrap();
    let park = send_park_goal(&mut client);
    client.wait_goal(park, Duration::from_secs(60), |_| {}).unwrap();
    let reset = sim_reset(&n).unwrap().client_builder().create().unwrap();
    let poses = object_pose(&n).unwrap().subscriber_builder().create().unwrap();
    // Evaluation only.
    let truth = ground_truth(&n).unwrap().subscriber_builder().create().unwrap();
    let (mut sq_pos, mut sq_head, mut count, mut invalid) = (0.0, 0.0, 0usize, 0usize);
    let mut k = 0;
    for ix in 0..4 {
        for iy in 0..4 {
            k += 1;
            let x = -0.12 + 0.08 * ix as f64;
            let y = -0.12 + 0.08 * iy as f64;
            let heading = -1.5 + 0.2 * k as f64;
            let pending = reset.send_copy(SimReset { request_id: k, object_pose: [x, y, heading] }).unwrap();
            let start = Instant::now();
            let reply = loop {
                if let Some(r) = pending.receive().unwrap() {
                    break *r.payload();
                }
                assert!(start.elapsed() < Duration::from_secs(10), "no reset reply");
                std::thread::sleep(Duration::from_millis(1));
            };
            assert_eq!(reply.accepted, 1);
            // Frames exposed at least 200 ms after the reset.
            let after_ns = reply.tick * TICK_NS + 200_000_000;
            let mut got = None;
            let mut last_truth = None;
            let start = Instant::now();
            while got.is_none() {
                while let Ok(Some(t)) = truth.receive() {
                    last_truth = Some(*t.payload());
                }
                while let Ok(Some(p)) = poses.receive() {
                    if p.payload().stamp.t_ns >= after_ns && p.payload().valid == 1 {
                        got = Some(*p.payload());
                    }
                }
                if start.elapsed() > Duration::from_secs(5) {
                    break;
                }
                std::thread::sleep(Duration::from_millis(2));
            }
            let Some(p) = got else {
                invalid += 1;
                continue;
            };
            let t = last_truth.unwrap();
            let d = ((p.pose[0] - t.object_pose[0]).powi(2) + (p.pose[1] - t.object_pose[1]).powi(2)).sqrt();
            let mut dh = p.pose[2] - t.object_pose[2];
            dh = (dh + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            sq_pos += d * d;
            sq_head += dh * dh;
            if let Some(r) = &registration {
                let q = r.to_table([p.pose[0], p.pose[1]]);
                sq_reg += (q[0] - t.object_pose[0]).powi(2) + (q[1] - t.object_pose[1]).powi(2);
            }
            count += 1;
        }
    }
    let n = count.max(1) as f64;
    ((sq_pos / n).sqrt(), (sq_head / n).sqrt(), count, invalid, registration.map(|_| (sq_reg / n).sqrt()))
}

#[test]
fn object_pose_accuracy_after_calibration_against_ground_truth() {
    // Vision itself: the simulator's arm equals the nominal model, so the
    // robot-driven calibration maps to true table coordinates.
    let (pos, head, n, invalid, _) = pose_accuracy(false);
    println!(
        "{{\"test\":\"pose_accuracy\",\"kinematic_error\":false,\"poses\":{n},\"invalid\":{invalid},\"position_rms_mm\":{:.3},\"heading_rms_deg\":{:.3}}}",
        pos * 1e3,
        head.to_degrees()
    );
    // With the deliberate kinematic error the calibration maps to the robot's
    // nominal frame (paper Sec. III): poses are consistent with what the
    // robot commands, and differ from the truth by the uncorrected part of
    // the arm's error. The registration to the table's reference marks
    // (config/table.toml) takes them into the table's frame.
    let (pos_e, head_e, n_e, invalid_e, reg_e) = pose_accuracy(true);
    let reg_e = reg_e.expect("the calibration with the kinematic error has a registration to the table");
    println!(
        "{{\"test\":\"pose_accuracy\",\"kinematic_error\":true,\"poses\":{n_e},\"invalid\":{invalid_e},\"position_rms_mm\":{:.3},\"registered_position_rms_mm\":{:.3},\"heading_rms_deg\":{:.3}}}",
        pos_e * 1e3,
        reg_e * 1e3,
        head_e.to_degrees()
    );
    assert!(reg_e < 0.5 * pos_e, "registration: {reg_e} m RMS vs {pos_e} m in the robot's frame");
    assert_eq!(invalid, 0, "object poses refused with the object in plain view");
    assert!(pos <= 1e-3, "object position error {pos} m RMS > 1 mm");
    assert!(head <= 0.5f64.to_radians(), "heading error {} deg RMS > 0.5", head.to_degrees());
}

/// Moves the pusher to each of `targets` in turn (table points of the near
/// stick, at pushing height) and returns the true tip's distance from each
/// after a 3 s hold (evaluation by ground truth), with or without visual
/// servoing, and the vision offset at the last.
fn reach_errors(domain: &Domain, calibration: &std::path::Path, rt_flags: &[&str], targets: &[[f64; 2]], seed: u64) -> (Vec<f64>, f64) {
    let desc = poke_description::RobotDescription::load(&data_dir().join("robots/hoap3.toml")).unwrap();
    // Paced lockstep (the simulator parked from tick 0, advanced a camera
    // period at a time): which frames find the arm where is the same in
    // every run, so a run's numbers are those of its seed alone.
    let seed = seed.to_string();
    let mut sim = Proc::start_in(domain, "sim_robot", &["--lockstep", "--park", "--robot", "hoap3", "--object-pose", "0.2,0.3,0", "--seed", &seed]);
    let servo = !rt_flags.contains(&"--no-visual-servoing");
    let mut rt_args = vec!["--lockstep", "--robot", "hoap3"];
    rt_args.extend_from_slice(rt_flags);
    let mut rt = Proc::start_in(domain, "rt_control", &rt_args);
    let cal = calibration.display().to_string();
    let mut per = Proc::start_in(domain, "perception", &["--robot", "hoap3", "--calibration", &cal]);
    let n = node(domain);
    wait_ready(
        &n,
        &[ProcessKind::Hardware, ProcessKind::RtControl, ProcessKind::Perception],
        &mut [&mut sim, &mut rt, &mut per],
        Duration::from_secs(30),
    );
    let truth = ground_truth(&n).unwrap().subscriber_builder().create().unwrap();
    let mut client = poke_runtime::client::ControllerClient::new(&n).unwrap();
    let mut gate = poke_runtime::client::StepGate::new(&n).unwrap();
    // The first park after the gate exists: it sees rt_control's command.
    let mut tick = gate.park_at(33, Duration::from_secs(30)).unwrap().tick;
    let mut errors = Vec::new();
    let mut offset = 0.0;
    for xy in targets {
        let target = [xy[0], xy[1], desc.control.pushing_height];
        let id = send_point_goal(&mut client, target, 0.05);
        // A camera period at a time until the goal is done.
        let done_tick = loop {
            tick = gate.park_at(tick + 33, Duration::from_secs(60)).unwrap().tick;
            if let Some(done) = client.poll_goal(id, |_| {}) {
                break done.unwrap_or_else(|e| panic!("goal to {xy:?}: {e}")).tick;
            }
            assert!(tick < 600_000, "goal {id} to {xy:?} not done in 10 min of robot time");
        };
        // Hold for 3 s of robot time: vision updates the offset at 30 Hz.
        tick = gate.park_at(done_tick + 3000, Duration::from_secs(60)).unwrap().tick;
        let mut last = None;
        while last.is_none_or(|g: GroundTruth| g.tick < tick) {
            while let Ok(Some(g)) = truth.receive() {
                last = Some(*g.payload());
            }
        }
        let g = last.unwrap();
        let s = client.poll_status(|_| {}).unwrap();
        errors.push(((g.pusher[0] - target[0]).powi(2) + (g.pusher[1] - target[1]).powi(2)).sqrt());
        offset = (s.vision_offset[0].powi(2) + s.vision_offset[1].powi(2)).sqrt();
        if servo {
            assert_eq!(s.vision_active, 1, "visual servoing was not active at {xy:?}:\n{}", per.log_text());
        }
    }
    gate.release();
    (errors, offset)
}

#[test]
fn visual_servoing_corrects_a_kinematic_error_that_arose_after_calibration() {
    // Calibrated while the arm matched its model; then the arm's kinematics
    // drifted (the simulator's deliberate error is on for the runs below).
    let domain = unique_domain("servo_cal");
    let cal = log_dir(&domain).join("calibration.toml");
    let out = Command::new(bin("poke"))
        .args(["calibrate", "--robot", "hoap3", "--no-kinematic-error", "--domain", domain.name(), "--out"])
        .arg(&cal)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // Ten table points over the near stick's box (the calibrated region):
    // a 3 x 3 grid over its middle 60 % and the point the test used first.
    let desc = poke_description::RobotDescription::load(&data_dir().join("robots/hoap3.toml")).unwrap();
    let t = &desc.tools[0];
    let at = |fx: f64, fy: f64| [t.reach_min[0] + fx * (t.reach_max[0] - t.reach_min[0]), t.reach_min[1] + fy * (t.reach_max[1] - t.reach_min[1])];
    let mut targets = vec![at(0.7, 0.31)];
    for fy in [0.2, 0.5, 0.8] {
        for fx in [0.2, 0.5, 0.8] {
            targets.push(at(fx, fy));
        }
    }
    let (without, _) = reach_errors(&unique_domain("servo_off"), &cal, &["--no-visual-servoing"], &targets, 1);
    let (marker, _) = reach_errors(&unique_domain("servo_marker"), &cal, &[], &targets, 1);
    let (with, offset) = reach_errors(&unique_domain("servo_on"), &cal, &["--joint-error-estimate"], &targets, 1);
    // The estimate depends on the vision samples it learns from: two more
    // camera noise and lighting seeds.
    let others: Vec<Vec<f64>> =
        [2u64, 3].iter().map(|&seed| reach_errors(&unique_domain("servo_seed"), &cal, &["--joint-error-estimate"], &targets, seed).0).collect();
    let mm = |v: &[f64]| v.iter().map(|e| format!("{:.2}", e * 1e3)).collect::<Vec<_>>().join(",");
    let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    let rms = |v: &[f64]| (v.iter().map(|e| e * e).sum::<f64>() / v.len() as f64).sqrt();
    println!(
        "{{\"test\":\"visual_servoing\",\"points\":{},\"true_error_kinematics_only_mm\":[{}],\"true_error_marker_offset_only_mm\":[{}],\"true_error_visual_servoing_mm\":[{}],\"max_kinematics_only_mm\":{:.2},\"max_marker_offset_only_mm\":{:.2},\"max_visual_servoing_mm\":{:.2},\"rms_marker_offset_only_mm\":{:.2},\"rms_visual_servoing_mm\":{:.2},\"correction_mm\":{:.2},\"max_visual_servoing_seeds_2_3_mm\":[{}]}}",
        targets.len(),
        mm(&without),
        mm(&marker),
        mm(&with),
        max(&without) * 1e3,
        max(&marker) * 1e3,
        max(&with) * 1e3,
        rms(&marker) * 1e3,
        rms(&with) * 1e3,
        offset * 1e3,
        others.iter().map(|o| format!("{:.2}", max(o) * 1e3)).collect::<Vec<_>>().join(",")
    );
    assert!(without.iter().all(|&e| e > 3e-3), "kinematics alone should miss by the arm's error, missed by {without:?} m");
    // The target is 2 mm. On the marker's offset alone: 1.22-2.10 mm
    // (RMS 1.70-1.71 mm over eight camera seeds; over 2 mm at one point of
    // ten), the two terms one marker cannot see (the drifted arm tilts the
    // tool, x the 30 mm marker height; the marker sits up to 2.4 mm lower
    // than the model says, which moves its image along the camera's line of
    // sight). With the joint errors identified from the vision samples taken
    // while the arm stood still (rt_control --joint-error-estimate): the
    // worst point 1.15-1.64 mm, RMS 0.60-0.93 mm, over the same eight seeds.
    // The runs are paced, so each seed's numbers repeat exactly; asserted
    // for seeds 1-3: within 2 mm at every point with the estimate, at least
    // 40 % off the kinematic error at every point, and the estimate's RMS
    // below the marker offset's.
    for errors in std::iter::once(&with).chain(&others) {
        assert!(max(errors) <= 2e-3, "visual servoing with the joint-error estimate: {errors:?} m, the target is 2 mm");
    }
    assert!(rms(&with) < rms(&marker), "with the joint-error estimate {with:?} m vs the marker offset alone {marker:?} m");
    for (w, k) in with.iter().zip(&without) {
        assert!(*w < 0.6 * k, "visual servoing: {with:?} m vs kinematics alone {without:?} m");
    }
}
