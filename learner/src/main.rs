//! `learner`: the offline learner process.
//!
//! In a running set it observes what perception reports (object pose and
//! pusher estimates; never the simulator's ground truth) and counts it in its
//! heartbeat. With `--observe FILE.csv` it also records the pokes someone
//! else does (a human demonstrator; in the simulation the scripted external
//! pusher of `sim_robot --demonstrator`): it feeds perception's object poses
//! and demonstrator-stick positions to [`learner::observed::ObservedPokeDetector`]
//! and appends every observed poke to the data set. Exploration campaigns and
//! training are the `poke explore` and `poke train` commands, which use this
//! crate's library.

use learner::dataset::PokeDataset;
use learner::measure::PoseSample;
use learner::observed::{ObservedPokeDetector, ObserverConfig, StickSample};
use learner::record::PokeRecord;
use poke_runtime::process::{self, Args, HeartbeatPublisher};
use poke_contract::*;
use poke_description::ObjectDescription;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

const USAGE: &str = "\
learner: the offline learner process

usage: learner [options]

  --domain NAME        iceoryx2 domain (default: default)
  --object NAME|FILE   the object on the table: objects/NAME.toml or a path
                       (default: square); its footprint for --observe
  --observe FILE.csv   record the pokes of a demonstrator (someone else's
                       stick, seen by perception on poke/perception/demonstrator)
                       into this data set (created, or continued if it exists)
  --stick-radius M     radius of the demonstrator's stick, m (default: the
                       [demonstrator] stick_radius of the perception config)
  --perception-config FILE  perception settings (default: config/perception.toml)
  --lockstep | --realtime   accepted for symmetry with the other processes
  --data DIR           data directory
";

/// Most samples of one stream held while waiting for the other stream.
const MAX_PENDING: usize = 256;

fn main() -> ExitCode {
    process::process_main("learner", USAGE, parse, run)
}

/// What `--observe` needs.
struct Observe {
    csv: PathBuf,
    vertices: Vec<[f64; 2]>,
    stick_radius: f64,
}

struct Config {
    domain: Domain,
    object: String,
    observe: Option<Observe>,
}

/// The `[demonstrator] stick_radius` of a perception configuration file.
fn stick_radius_from(path: &Path) -> Result<f64, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let value: toml::Value = toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    match value.get("demonstrator").and_then(|d| d.get("stick_radius")).and_then(|r| r.as_float()) {
        Some(r) => Ok(r),
        None => Err(format!(
            "{}: no [demonstrator] stick_radius: give --stick-radius M or configure the demonstrator marker",
            path.display()
        )),
    }
}

fn parse(argv: Vec<String>) -> Result<Config, String> {
    let mut a = Args::parse(argv, &["--lockstep", "--realtime"]).map_err(|e| e.to_string())?;
    let domain = a.domain().map_err(|e| e.to_string())?;
    let data = process::data_root(a.value("--data"));
    let object_arg = a.value("--object").unwrap_or_else(|| "square".into());
    let observe_csv: Option<PathBuf> = a.value("--observe").map(Into::into);
    let stick = a.value("--stick-radius");
    let perception_config =
        a.value("--perception-config").map(Into::into).unwrap_or_else(|| data.join("config/perception.toml"));
    let _ = (a.flag("--lockstep"), a.flag("--realtime"));
    a.finish().map_err(|e| e.to_string())?;
    let object_path = process::data_file(&data, "objects", &object_arg);
    // The object's name (as recorded in the data set): the description's
    // when it is loaded (for --observe), else the argument.
    let (object, observe) = match observe_csv {
        None => (object_arg, None),
        Some(csv) => {
            let object = ObjectDescription::load(&object_path).map_err(|e| e.to_string())?;
            let (stick_radius, origin) = match stick {
                Some(s) => (s.parse::<f64>().unwrap_or(f64::NAN), format!("--stick-radius {s:?}")),
                None => {
                    let r = stick_radius_from(&perception_config)?;
                    (r, format!("{}: demonstrator.stick_radius = {r}", perception_config.display()))
                }
            };
            if !(stick_radius.is_finite() && stick_radius > 0.0 && stick_radius <= 0.05) {
                return Err(format!("{origin}: must be a number in (0, 0.05] m"));
            }
            (object.name().to_string(), Some(Observe { csv, vertices: object.vertices().to_vec(), stick_radius }))
        }
    };
    Ok(Config { domain, object, observe })
}

/// The detector, the data set and the two input streams merged in time order.
struct Observer {
    detector: ObservedPokeDetector,
    dataset: PokeDataset,
    poses: VecDeque<PoseSample>,
    sticks: VecDeque<StickSample>,
    recorded: u64,
}

impl Observer {
    /// Feeds the pending samples in exposure-time order (a pose before the
    /// stick of the same frame); a sample is held until the other stream has
    /// one as recent, unless too many pile up (the other stream is silent).
    fn feed(&mut self) -> Result<(), String> {
        loop {
            let next_pose = match (self.poses.front(), self.sticks.front()) {
                (Some(p), Some(s)) => p.t_ns <= s.t_ns,
                (Some(_), None) if self.poses.len() > MAX_PENDING => true,
                (None, Some(_)) if self.sticks.len() > MAX_PENDING => false,
                _ => return Ok(()),
            };
            if next_pose {
                let Some(p) = self.poses.pop_front() else { return Ok(()) };
                if let Some(poke) = self.detector.push_pose(p) {
                    self.record(&poke)?;
                }
            } else if let Some(s) = self.sticks.pop_front() {
                self.detector.push_stick(s);
            }
        }
    }

    fn record(&mut self, poke: &PokeRecord) -> Result<(), String> {
        match self.dataset.append(poke) {
            Ok(()) => {
                self.recorded += 1;
                eprintln!(
                    "learner: observed poke {} ({} in {}): phi {:.1} deg, alpha {:.1} deg, travel {:.4} m at {:.3} m/s, response [{:.3}, {:.3}, {:.3}], flags {:#x}",
                    self.recorded,
                    self.dataset.len(),
                    self.dataset.path().display(),
                    poke.phi.to_degrees(),
                    poke.alpha.to_degrees(),
                    poke.push_length,
                    poke.speed,
                    poke.vx,
                    poke.vy,
                    poke.omega,
                    poke.flags
                );
                Ok(())
            }
            Err(learner::dataset::DatasetError::Record(e)) => {
                eprintln!("learner: observed poke not recorded: {e}");
                Ok(())
            }
            Err(e) => Err(e.to_string()),
        }
    }
}

fn run(config: Config) -> Result<(), String> {
    let Config { domain, object, observe } = config;
    let node = create_node(&domain, "learner").map_err(|e| e.to_string())?;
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
    let sticks = match &observe {
        Some(_) => Some(
            demonstrator_estimate(&node)
                .map_err(|e| e.to_string())?
                .subscriber_builder()
                .create()
                .map_err(|e| format!("cannot subscribe to {DEMONSTRATOR_ESTIMATE}: {e:?}"))?,
        ),
        None => None,
    };
    let mut observer = match observe {
        Some(o) => {
            let cfg = ObserverConfig { pusher_radius: o.stick_radius, ..ObserverConfig::default() };
            let detector = ObservedPokeDetector::new(&object, &o.vertices, cfg).map_err(|e| e.to_string())?;
            let dataset = PokeDataset::open_or_create(&o.csv).map_err(|e| e.to_string())?;
            if let Some(r) = dataset.repair() {
                eprintln!("learner: {}: cut a truncated last row (line {})", o.csv.display(), r.line);
            }
            eprintln!(
                "learner: observing the demonstrator's pokes of {object} into {} ({} rows so far), stick radius {} m",
                o.csv.display(),
                dataset.len(),
                o.stick_radius
            );
            Some(Observer {
                detector,
                dataset,
                poses: VecDeque::with_capacity(MAX_PENDING + 64),
                sticks: VecDeque::with_capacity(MAX_PENDING + 64),
                recorded: 0,
            })
        }
        None => None,
    };
    // Perception notifies with each frame it processed; the learner wakes on
    // the camera's event, so it does not spin.
    let frames = camera_image_ready(&node)
        .map_err(|e| e.to_string())?
        .listener_builder()
        .create()
        .map_err(|e| format!("cannot listen on {CAMERA_IMAGE_READY}: {e:?}"))?;
    let what = if observer.is_some() { "observing and recording" } else { "observing" };
    heartbeat.set_state(ProcessState::Ready, &format!("{what} {object}"));
    eprintln!("learner: ready: {what} object {object} in domain {domain}");
    let mut seen = 0u64;
    let mut valid = 0u64;
    let mut robot_time = 0u64;
    while !process::termination_requested() {
        let _ = frames.timed_wait(|_| {}, Duration::from_millis(100));
        while let Ok(Some(s)) = poses.receive() {
            let e = s.payload();
            seen += 1;
            valid += e.valid as u64;
            robot_time = robot_time.max(e.stamp.t_ns);
            if let Some(o) = &mut observer {
                o.poses.push_back(PoseSample::from(e));
            }
        }
        while let Ok(Some(_)) = pushers.receive() {
            seen += 1;
        }
        if let (Some(sub), Some(o)) = (&sticks, &mut observer) {
            while let Ok(Some(s)) = sub.receive() {
                let e = s.payload();
                seen += 1;
                let ok = e.valid == 1 && e.position[0].is_finite() && e.position[1].is_finite();
                o.sticks.push_back(StickSample { t_ns: e.stamp.t_ns, valid: ok, xy: [e.position[0], e.position[1]] });
            }
            if let Err(e) = o.feed() {
                heartbeat.set_state(ProcessState::Fault, &e);
                return Err(e);
            }
        }
        let recorded = observer.as_ref().map_or(0, |o| o.recorded);
        heartbeat.set_counters(robot_time, &[seen, recorded, valid]);
        heartbeat.tick();
    }
    if let Some(o) = &observer {
        eprintln!("learner: stopped: {} observed pokes recorded in {}", o.recorded, o.dataset.path().display());
    }
    heartbeat.set_state(ProcessState::Stopping, "terminated");
    Ok(())
}
