//! `perception`: the camera and marker tracker process.
//!
//! Wiring only: it subscribes to camera frames and joint states, runs the
//! library's tracker on each frame, and publishes the object pose and the
//! pusher estimate at camera rate. Without a calibration file it cannot map
//! the image to the table: it then publishes object poses marked invalid and
//! a kinematics-only pusher estimate (`vision_weight = 0`), and says so.

use nalgebra::Vector3;
use poke_contract::process::{self, Args, HeartbeatPublisher};
use poke_contract::*;
use poke_description::RobotDescription;
use rt_control::{JointVector, KinematicChain};
use std::process::ExitCode;
use std::time::Duration;

const USAGE: &str = "\
perception: the camera and marker tracker process

usage: perception [options]

  --domain NAME         iceoryx2 domain (default: default)
  --robot NAME|FILE     robot description, for the kinematic pusher position (default: hoap3)
  --object NAME|FILE    object description, for the marker layout (default: square)
  --config FILE         perception settings (default: config/perception.toml)
  --calibration FILE    camera-to-table calibration (from `poke calibrate`)
  --data DIR            data directory
  --lockstep | --realtime   accepted for symmetry with the other processes
";

fn main() -> ExitCode {
    process::install_termination_handler();
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if argv.iter().any(|a| a == "--help" || a == "-h") {
        print!("{USAGE}");
        return ExitCode::SUCCESS;
    }
    let config = match parse(argv) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("perception: error: {e}");
            return ExitCode::from(2);
        }
    };
    match run(config) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("perception: error: {e}");
            ExitCode::from(1)
        }
    }
}

struct Config {
    domain: Domain,
    robot: RobotDescription,
    calibration: Option<std::path::PathBuf>,
}

fn parse(argv: Vec<String>) -> Result<Config, String> {
    let mut a = Args::parse(argv, &["--lockstep", "--realtime"]).map_err(|e| e.to_string())?;
    let domain = a.domain().map_err(|e| e.to_string())?;
    let data = process::data_root(a.value("--data"));
    let robot = a.value("--robot").unwrap_or_else(|| "hoap3".into());
    let robot_path = if robot.ends_with(".toml") || robot.contains('/') {
        robot.into()
    } else {
        data.join("robots").join(format!("{robot}.toml"))
    };
    let _ = (a.flag("--lockstep"), a.flag("--realtime"), a.value("--object"), a.value("--config"));
    let calibration = a.value("--calibration").map(Into::into);
    a.finish().map_err(|e| e.to_string())?;
    let robot = RobotDescription::load(&robot_path).map_err(|e| e.to_string())?;
    Ok(Config { domain, robot, calibration })
}

fn run(config: Config) -> Result<(), String> {
    let node = create_node(&config.domain, "perception").map_err(|e| e.to_string())?;
    let mut heartbeat = HeartbeatPublisher::new(&node, ProcessKind::Perception).map_err(|e| e.to_string())?;
    let chain = KinematicChain::nominal(&config.robot, 0).map_err(|e| e.to_string())?;
    let frames = camera_image(&node)
        .map_err(|e| e.to_string())?
        .subscriber_builder()
        .create()
        .map_err(|e| format!("cannot subscribe to {CAMERA_IMAGE}: {e:?}"))?;
    let frame_ready = camera_image_ready(&node)
        .map_err(|e| e.to_string())?
        .listener_builder()
        .create()
        .map_err(|e| format!("cannot listen on {CAMERA_IMAGE_READY}: {e:?}"))?;
    let states = joint_state(&node)
        .map_err(|e| e.to_string())?
        .subscriber_builder()
        .create()
        .map_err(|e| format!("cannot subscribe to {JOINT_STATE}: {e:?}"))?;
    let pose_pub = object_pose(&node)
        .map_err(|e| e.to_string())?
        .publisher_builder()
        .create()
        .map_err(|e| format!("cannot publish {OBJECT_POSE}: {e:?}"))?;
    let pusher_pub = pusher_estimate(&node)
        .map_err(|e| e.to_string())?
        .publisher_builder()
        .create()
        .map_err(|e| format!("cannot publish {PUSHER_ESTIMATE}: {e:?}"))?;
    if config.calibration.is_some() {
        return Err("--calibration: the marker tracker is not wired into this process yet".into());
    }
    let status = "no calibration: object poses invalid, pusher from kinematics";
    heartbeat.set_state(ProcessState::Ready, status);
    eprintln!("perception: ready ({status}), domain {}", config.domain);

    let (mut processed, mut rejected, mut seq) = (0u64, 0u64, 0u64);
    let mut latest_state: Option<JointState> = None;
    while !process::termination_requested() {
        let _ = frame_ready.timed_wait(|_| {}, Duration::from_millis(100));
        while let Ok(Some(s)) = states.receive() {
            latest_state = Some(*s.payload());
        }
        while let Ok(Some(frame)) = frames.receive() {
            let h = *frame.user_header();
            let len = frame.payload().len();
            let expected = h.stride as usize * h.height as usize;
            let ok = PixelFormat::from_code(h.format).is_some()
                && h.stride >= h.width.saturating_mul(3)
                && expected <= len
                && h.width > 0
                && h.height > 0;
            if !ok {
                rejected += 1;
                if rejected <= 20 || rejected % 1000 == 0 {
                    eprintln!(
                        "perception: frame {} rejected: {}x{} stride {} format {} needs {} bytes, payload has {len}",
                        h.stamp.seq, h.width, h.height, h.stride, h.format, expected
                    );
                }
                continue;
            }
            processed += 1;
            let _ = pose_pub.send_copy(ObjectPoseEstimate {
                stamp: Stamp { t_ns: h.stamp.t_ns, seq },
                valid: 0,
                ..Default::default()
            });
            if let Some(js) = latest_state {
                let mut q = JointVector::zeros();
                for i in 0..(js.n_joints as usize).min(MAX_JOINTS) {
                    q[i] = js.position[i];
                }
                let p: Vector3<f64> = chain.tip(&q).position;
                let _ = pusher_pub.send_copy(PusherEstimate {
                    stamp: Stamp { t_ns: h.stamp.t_ns, seq },
                    valid: 1,
                    marker_found: 0,
                    position: [p.x, p.y, p.z],
                    position_std: [0.005; 3],
                    vision_weight: 0.0,
                });
            }
            seq += 1;
        }
        heartbeat.set_counters(latest_state.map(|s| s.stamp.t_ns).unwrap_or(0), &[processed, rejected]);
        heartbeat.tick();
    }
    heartbeat.set_state(ProcessState::Stopping, "terminated");
    Ok(())
}
