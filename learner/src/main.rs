//! `learner`: the offline learner process.
//!
//! In a running set it observes what perception reports (object pose and
//! pusher estimates; never the simulator's ground truth) and counts it in its
//! heartbeat. Exploration campaigns and training are the `poke explore` and
//! `poke train` commands, which use this crate's library.

use poke_contract::process::{self, Args, HeartbeatPublisher};
use poke_contract::*;
use std::process::ExitCode;
use std::time::Duration;

const USAGE: &str = "\
learner: the offline learner process

usage: learner [options]

  --domain NAME   iceoryx2 domain (default: default)
  --object NAME   the object on the table (recorded with observations)
  --lockstep | --realtime   accepted for symmetry with the other processes
  --data DIR      data directory
";

fn main() -> ExitCode {
    process::install_termination_handler();
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if argv.iter().any(|a| a == "--help" || a == "-h") {
        print!("{USAGE}");
        return ExitCode::SUCCESS;
    }
    let parsed = (|| {
        let mut a = Args::parse(argv, &["--lockstep", "--realtime"]).map_err(|e| e.to_string())?;
        let domain = a.domain().map_err(|e| e.to_string())?;
        let object = a.value("--object").unwrap_or_else(|| "square".into());
        let _ = (a.flag("--lockstep"), a.flag("--realtime"), a.value("--data"));
        a.finish().map_err(|e| e.to_string())?;
        Ok::<_, String>((domain, object))
    })();
    let (domain, object) = match parsed {
        Ok(v) => v,
        Err(e) => {
            eprintln!("learner: error: {e}");
            return ExitCode::from(2);
        }
    };
    match run(&domain, &object) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("learner: error: {e}");
            ExitCode::from(1)
        }
    }
}

fn run(domain: &Domain, object: &str) -> Result<(), String> {
    let node = create_node(domain, "learner").map_err(|e| e.to_string())?;
    let mut heartbeat = HeartbeatPublisher::new(&node, ProcessKind::Learner).map_err(|e| e.to_string())?;
    let poses = object_pose(&node)
        .map_err(|e| e.to_string())?
        .subscriber_builder()
        .create()
        .map_err(|e| format!("cannot subscribe to {OBJECT_POSE}: {e:?}"))?;
    let pushers = pusher_estimate(&node)
        .map_err(|e| e.to_string())?
        .subscriber_builder()
        .create()
        .map_err(|e| format!("cannot subscribe to {PUSHER_ESTIMATE}: {e:?}"))?;
    // Perception notifies with each frame it processed; the learner wakes on
    // the camera's event, so it does not spin.
    let frames = camera_image_ready(&node)
        .map_err(|e| e.to_string())?
        .listener_builder()
        .create()
        .map_err(|e| format!("cannot listen on {CAMERA_IMAGE_READY}: {e:?}"))?;
    heartbeat.set_state(ProcessState::Ready, &format!("observing {object}"));
    eprintln!("learner: ready: observing object {object} in domain {domain}");
    let mut seen = 0u64;
    let mut valid = 0u64;
    while !process::termination_requested() {
        let _ = frames.timed_wait(|_| {}, Duration::from_millis(100));
        while let Ok(Some(s)) = poses.receive() {
            seen += 1;
            valid += s.payload().valid as u64;
        }
        while let Ok(Some(_)) = pushers.receive() {
            seen += 1;
        }
        heartbeat.set_counters(0, &[seen, 0, valid]);
        heartbeat.tick();
    }
    heartbeat.set_state(ProcessState::Stopping, "terminated");
    Ok(())
}
