//! `perception`: the camera and marker tracker process.
//!
//! Wiring only: it subscribes to camera frames and joint states, runs the
//! library's tracker on each frame, and publishes the object pose and the
//! pusher estimate at camera rate. Without a calibration file it cannot map
//! the image to the table: it then publishes object poses marked invalid and
//! a kinematics-only pusher estimate (`vision_weight = 0`), and says so.
//! With a `[demonstrator]` marker configured it also publishes the
//! demonstrator's stick (someone else's pusher) on
//! `poke/perception/demonstrator`: its marker mapped to the table plane
//! through the calibration at the marker's height.

use anyhow::{anyhow, Context};
use clap::Parser;
use nalgebra::Vector3;
use poke_runtime::timing_statistics::{TimingAggregator, TimingPublisher, TimingSample};
use poke_runtime::process::{self, HeartbeatPublisher};
use poke_contract::*;
use poke_description::RobotDescription;
use perception::{
    Calibration, MarkerGeometry, ObjectMarkers, ObjectPoseEstimator, PerceptionConfig, PusherBlend, height_parallax, Tracker,
    VelocityFilter,
};
use poke_description::ObjectDescription;
use poke_kinematics::KinematicChain;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// perception: the camera and marker tracker process.
#[derive(Debug, Parser)]
#[command(name = "perception", about = "perception: the camera and marker tracker process")]
struct Cli {
    /// iceoryx2 domain
    #[arg(long, value_name = "NAME", default_value = "default", value_parser = parse_domain)]
    domain: Domain,
    /// robot description, for the kinematic pusher position
    #[arg(long, value_name = "NAME|FILE", default_value = "hoap3")]
    robot: String,
    /// object description, for the marker layout
    #[arg(long, value_name = "NAME|FILE", default_value = "square")]
    object: String,
    /// perception settings [default: DATA/config/perception.toml]
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// camera-to-table calibration (from `poke calibrate`)
    #[arg(long, value_name = "FILE")]
    calibration: Option<PathBuf>,
    /// data directory
    #[arg(long, value_name = "DIR")]
    data: Option<String>,
    /// accepted for symmetry with the other processes
    #[arg(long)]
    lockstep: bool,
    /// realtime: stamps are on CLOCK_MONOTONIC; the exposure-to-pose latency
    /// is measured and published (poke/health/timing)
    #[arg(long)]
    realtime: bool,
}

fn parse_domain(s: &str) -> Result<Domain, DomainError> {
    Domain::new(s)
}

fn main() -> ExitCode {
    process::install_termination_handler();
    let cli = Cli::parse();
    let config = match load(cli) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("perception: error: {e:#}");
            return ExitCode::from(2);
        }
    };
    match run(config) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("perception: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

struct Config {
    domain: Domain,
    robot: RobotDescription,
    object: ObjectDescription,
    perception: PerceptionConfig,
    calibration: Option<Calibration>,
    calibration_path: Option<PathBuf>,
    /// Realtime mode: measure and publish the exposure-to-pose latency.
    realtime: bool,
}

/// Loads the files the command line names.
fn load(cli: Cli) -> anyhow::Result<Config> {
    let _ = cli.lockstep;
    let realtime = cli.realtime;
    let data = process::data_root(cli.data);
    let robot_path = process::data_file(&data, "robots", &cli.robot);
    let object_path = process::data_file(&data, "objects", &cli.object);
    let config_path = cli.config.unwrap_or_else(|| data.join("config/perception.toml"));
    let robot = RobotDescription::load(&robot_path)?;
    let object = ObjectDescription::load(&object_path)?;
    let perception = PerceptionConfig::load(&config_path)?;
    let calibration = match &cli.calibration {
        Some(p) => Some(Calibration::load(p).with_context(|| format!("--calibration {}", p.display()))?),
        None => None,
    };
    Ok(Config { domain: cli.domain, robot, object, perception, calibration, calibration_path: cli.calibration, realtime })
}

/// The object's markers as perception needs them: marker A is the red one
/// (class `object_a`), B the blue one (`object_b`).
pub fn object_markers(object: &ObjectDescription) -> ObjectMarkers {
    let m = object.markers();
    let redness = |c: [u8; 3]| c[0] as i32 - c[2] as i32;
    let (a, b) = if redness(m[0].colour) >= redness(m[1].colour) { (&m[0], &m[1]) } else { (&m[1], &m[0]) };
    ObjectMarkers { a: a.position, b: b.position, radius: a.radius, height: object.height() }
}

/// The controller's active tool over recent robot time (from
/// `ControllerStatus`), to pair each frame with the tool in use at its
/// exposure time.
struct ToolHistory {
    /// (robot time, tool index), oldest first.
    changes: heapless::Deque<(u64, usize), 16>,
}

impl ToolHistory {
    fn push(&mut self, t_ns: u64, tool: usize) {
        if self.changes.back().is_some_and(|&(_, t)| t == tool) {
            return;
        }
        if self.changes.is_full() {
            self.changes.pop_front();
        }
        let _ = self.changes.push_back((t_ns, tool));
    }
    /// The tool in use at `t_ns`: the last change at or before it (the
    /// oldest known one for earlier times); `None` before any status.
    fn at(&self, t_ns: u64) -> Option<usize> {
        let mut tool = self.changes.front()?.1;
        for &(t, k) in self.changes.iter() {
            if t <= t_ns {
                tool = k;
            }
        }
        Some(tool)
    }
}

/// Recent joint states, to pair each frame with the arm at its exposure time.
struct StateHistory {
    states: heapless::Deque<JointState, 128>,
}

impl StateHistory {
    fn push(&mut self, s: JointState) {
        if self.states.is_full() {
            self.states.pop_front();
        }
        let _ = self.states.push_back(s);
    }
    /// The state nearest to `t_ns`.
    fn at(&self, t_ns: u64) -> Option<JointState> {
        self.states.iter().min_by_key(|s| s.stamp.t_ns.abs_diff(t_ns)).copied()
    }
}

fn run(config: Config) -> anyhow::Result<()> {
    let node = create_node(&config.domain, "perception")?;
    let mut heartbeat = HeartbeatPublisher::new(&node, ProcessKind::Perception)?;
    let chains: Vec<KinematicChain> = (0..config.robot.tools.len())
        .map(|t| KinematicChain::nominal(&config.robot, t))
        .collect::<Result<_, _>>()?;
    let markers = object_markers(&config.object);
    let mut tracker = Tracker::new(&config.perception)?;
    tracker.set_calibration(config.calibration);
    tracker.set_object_marker_geometry(Some(markers.geometry()));
    let estimator = ObjectPoseEstimator::new(markers, config.perception.pose)?;
    let camera_centre = config.calibration.as_ref().and_then(|c| c.camera_centre());
    let blend = match &config.calibration {
        Some(c) => Some(PusherBlend::new(&config.perception.blend, c.reference_height)?),
        None => None,
    };
    let mut velocity = VelocityFilter::new(&config.perception.velocity);
    // Each tool's marker colour class (the robot description names it).
    let tool_labels: Vec<u8> = config
        .robot
        .tools
        .iter()
        .enumerate()
        .map(|(i, t)| {
            tracker.class_label(&t.marker_class).ok_or_else(|| {
                anyhow!(
                    "robot {} tool[{i}].marker_class = {:?}: no colour class of that name in the perception config ([[class]] name = {:?})",
                    config.robot.name, t.marker_class, t.marker_class
                )
            })
        })
        .collect::<Result<_, _>>()?;

    let frames = camera_image(&node)
        ?
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow!("cannot subscribe to {CAMERA_IMAGE}: {e:?}"))?;
    let frame_ready = camera_image_ready(&node)
        ?
        .listener_builder()
        .create()
        .map_err(|e| anyhow!("cannot listen on {CAMERA_IMAGE_READY}: {e:?}"))?;
    let states = joint_state(&node)
        ?
        .subscriber_builder()
        .buffer_size(128)
        .create()
        .map_err(|e| anyhow!("cannot subscribe to {JOINT_STATE}: {e:?}"))?;
    let statuses = controller_status(&node)
        ?
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow!("cannot subscribe to {CONTROLLER_STATUS}: {e:?}"))?;
    let pose_pub = object_pose(&node)
        ?
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("cannot publish {OBJECT_POSE}: {e:?}"))?;
    let pusher_pub = pusher_estimate(&node)
        ?
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("cannot publish {PUSHER_ESTIMATE}: {e:?}"))?;
    let done_pub = frame_done(&node)
        ?
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("cannot publish {FRAME_DONE}: {e:?}"))?;
    let done_ready = frame_done_ready(&node)
        ?
        .notifier_builder()
        .create()
        .map_err(|e| anyhow!("cannot notify {FRAME_DONE_READY}: {e:?}"))?;
    let mut done_seq = 0u64;
    // After every output of a frame (or its refusal): a lockstep simulator
    // holds robot time until it has this.
    let mut frame_done = |h: &FrameHeader, accepted: bool| {
        let _ = done_pub.send_copy(FrameDone {
            stamp: Stamp { t_ns: h.stamp.t_ns, seq: done_seq },
            frame_seq: h.stamp.seq,
            accepted: accepted as u32,
            reserved: 0,
        });
        done_seq += 1;
        let _ = done_ready.notify();
    };
    let demonstrator = config.perception.demonstrator;
    let demonstrator_pub = match demonstrator {
        Some(_) => Some(
            demonstrator_estimate(&node)
                ?
                .publisher_builder()
                .create()
                .map_err(|e| anyhow!("cannot publish {DEMONSTRATOR_ESTIMATE}: {e:?}"))?,
        ),
        None => None,
    };
    let mut last_demonstrator_error = String::new();
    let status = match &config.calibration_path {
        Some(p) => format!("calibrated ({})", p.display()),
        None => "no calibration: object poses invalid, pusher from kinematics".to_string(),
    };
    heartbeat.set_state(ProcessState::Ready, &status);
    eprintln!("perception: ready ({status}), domain {}", config.domain);

    let mut history = StateHistory { states: heapless::Deque::new() };
    let mut tools = ToolHistory { changes: heapless::Deque::new() };
    let mut c = [0u64; 7]; // heartbeat counters, CONTRACT.md order
    let mut seq = 0u64;
    let mut times = poke_runtime::time::LatencyHistogram::default();
    // Realtime: exposure-to-pose latency, published once a second.
    let mut latency = if config.realtime {
        Some((TimingAggregator::new(1), TimingPublisher::new(&node, ProcessKind::Perception)?))
    } else {
        None
    };
    let mut last_frame_wall = poke_runtime::time::monotonic_ns();
    let mut camera_silent_reported = false;
    let mut last_pose_error = String::new();
    while !process::termination_requested() {
        let _ = frame_ready.timed_wait(|_| {}, Duration::from_millis(100));
        let mut got_frame = false;
        loop {
            // The arm's states and the active tool up to now, before each
            // frame: one that arrives while the last is being processed
            // must still find the arm at its exposure.
            while let Ok(Some(s)) = states.receive() {
                history.push(*s.payload());
            }
            while let Ok(Some(s)) = statuses.receive() {
                // A tool index this robot does not have is not believed.
                if (s.tool as usize) < chains.len() {
                    tools.push(s.stamp.t_ns, s.tool as usize);
                }
            }
            let Ok(Some(frame)) = frames.receive() else { break };
            got_frame = true;
            heartbeat.tick();
            let t0 = poke_runtime::time::monotonic_ns();
            let h = *frame.user_header();
            // The arm and the controller's active tool at the frame's
            // exposure time: the tool's marker colour is the one tracked, its
            // height sets the expected marker size and the vision weight.
            // Before the controller has said which tool is active: the tool
            // whose tip is lowest.
            let kin = history.at(h.stamp.t_ns).map(|js| {
                let q = poke_kinematics::joint_vector(&js);
                let tool = tools.at(h.stamp.t_ns).unwrap_or_else(|| {
                    (0..chains.len())
                        .min_by(|&a, &b| chains[a].tip(&q).position.z.total_cmp(&chains[b].tip(&q).position.z))
                        .unwrap_or(0)
                });
                let tip: Vector3<f64> = chains[tool].tip(&q).position;
                let m: Vector3<f64> = chains[tool].marker_position(&q);
                (tool, [tip.x, tip.y, tip.z], [m.x, m.y, m.z])
            });
            if let Some((tool, _, m)) = kin {
                tracker.set_pusher_label(tool_labels[tool]);
                tracker.set_pusher_marker_geometry(Some(MarkerGeometry {
                    radius: config.robot.tools[tool].marker_radius,
                    height: m[2],
                }));
            }
            let obs = match tracker.process(&h, frame.payload()) {
                Ok(o) => o,
                Err(e) => {
                    c[1] += 1;
                    if c[1] <= 20 || c[1] % 1000 == 0 {
                        eprintln!("perception: frame {} rejected: {e} ({} rejected so far)", h.stamp.seq, c[1]);
                    }
                    frame_done(&h, false);
                    continue;
                }
            };
            c[0] += 1;
            let stamp = Stamp { t_ns: h.stamp.t_ns, seq };
            seq += 1;
            let mut estimate = ObjectPoseEstimate {
                stamp,
                markers_found: obs.object_markers_found(),
                ..Default::default()
            };
            if let Some(cal) = &config.calibration {
                match estimator.estimate(&obs, cal) {
                    Ok(pose) => {
                        estimate.valid = 1;
                        estimate.pose = pose.pose;
                        estimate.pose_std = pose.std;
                        estimate.confidence = pose.confidence;
                        if let Ok(Some(v)) = velocity.update(h.stamp.t_ns, pose.pose) {
                            estimate.velocity = v;
                        }
                        c[2] += 1;
                        last_pose_error.clear();
                    }
                    Err(e) => {
                        c[3] += 1;
                        let text = e.to_string();
                        if text != last_pose_error {
                            eprintln!("perception: frame {}: object pose invalid: {text}", h.stamp.seq);
                            last_pose_error = text;
                        }
                    }
                }
            } else {
                c[3] += 1;
            }
            let _ = pose_pub.send_copy(estimate);
            if let Some((tool, tip, marker)) = kin {
                let (position, weight, found, parallax) = match (&config.calibration, &blend) {
                    (Some(cal), Some(b)) => {
                        let fix = b.estimate(&obs.pusher, cal, tip, marker);
                        let parallax = match (fix.vision_used, fix.vision_marker, camera_centre) {
                            (true, Some(v), Some(c)) => height_parallax(c, v, marker[2], fix.vision_weight),
                            _ => [0.0; 2],
                        };
                        (fix.position, fix.vision_weight, fix.vision_used, parallax)
                    }
                    _ => (tip, 0.0, false, [0.0; 2]),
                };
                let _ = pusher_pub.send_copy(PusherEstimate {
                    stamp,
                    valid: 1,
                    marker_found: obs.pusher.is_found() as u32,
                    tool: tool as u32,
                    reserved: 0,
                    position,
                    position_std: if found { [0.0005, 0.0005, 0.005] } else { [0.005; 3] },
                    vision_weight: weight,
                    height_parallax: parallax,
                });
                c[4] += 1;
                if let Some((aggregator, _)) = latency.as_mut() {
                    let mut sample = TimingSample { valid: 1, ..TimingSample::default() };
                    sample.values_ns[timing_measures::PERCEPTION_LATENCY] = poke_runtime::time::monotonic_ns().saturating_sub(stamp.t_ns);
                    aggregator.record(&sample);
                }
            }
            if let (Some(d), Some(publisher)) = (&demonstrator, &demonstrator_pub) {
                // The stick is vertical: its marker stands over where it
                // touches the table.
                let seen = obs.demonstrator;
                let mut est = PusherEstimate {
                    stamp,
                    valid: 0,
                    marker_found: seen.is_found() as u32,
                    tool: 0,
                    reserved: 0,
                    position: [0.0; 3],
                    position_std: [0.001, 0.001, 0.0],
                    vision_weight: 1.0,
                    height_parallax: [0.0; 2],
                };
                if let (true, Some(cal)) = (seen.is_valid(), &config.calibration) {
                    match cal.image_to_plane(seen.centroid, d.marker_height) {
                        Ok(xy) => {
                            est.valid = 1;
                            est.position = [xy[0], xy[1], 0.0];
                            last_demonstrator_error.clear();
                        }
                        Err(e) => {
                            let text = e.to_string();
                            if text != last_demonstrator_error {
                                eprintln!("perception: frame {}: demonstrator marker not mapped: {text}", h.stamp.seq);
                                last_demonstrator_error = text;
                            }
                        }
                    }
                }
                let _ = publisher.send_copy(est);
            }
            frame_done(&h, true);
            times.record(poke_runtime::time::monotonic_ns() - t0);
        }
        let now = poke_runtime::time::monotonic_ns();
        if got_frame {
            last_frame_wall = now;
            if camera_silent_reported {
                eprintln!("perception: camera frames are arriving again");
                camera_silent_reported = false;
            }
        } else if now - last_frame_wall > 2_000_000_000 && !camera_silent_reported {
            eprintln!("perception: no camera frame for 2 s; waiting (last object pose is stale)");
            heartbeat.set_state(ProcessState::Ready, "camera silent for 2 s");
            camera_silent_reported = true;
        }
        c[5] = times.quantile_ns(0.5) / 1000;
        c[6] = times.max_ns() / 1000;
        heartbeat.set_counters(history.states.back().map(|s| s.stamp.t_ns).unwrap_or(0), &c);
        heartbeat.tick();
        if let Some((aggregator, publisher)) = latency.as_mut() {
            publisher.tick(|| aggregator.statistics(Default::default(), 0));
        }
    }
    if let Some((aggregator, publisher)) = latency.as_mut() {
        publisher.send(aggregator.statistics(Default::default(), 0));
    }
    heartbeat.set_state(ProcessState::Stopping, "terminated");
    eprintln!(
        "perception: stopped: {} frames processed ({} rejected), {} valid object poses, {} invalid; processing time median {} us, max {} us",
        c[0], c[1], c[2], c[3], c[5], c[6]
    );
    Ok(())
}
