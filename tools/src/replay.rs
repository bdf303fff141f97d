//! `poke replay FILE.mcap`: publishes the recorded sensor topics (joint
//! states, camera frames) at the recorded timing, in place of the hardware.

use crate::json_message::{JsonDecodeError, JsonMessage};
use crate::raw_image::{self, ImageDecodeError};
use anyhow::{anyhow, Context};
use iceoryx2::service::port_factory::PortFactory as _;
use poke_contract::messages::{ControllerStatus, FrameHeader, JointState};
use poke_contract::services;
use poke_contract::Domain;
use poke_runtime::process;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// `poke replay`: a recording in place of the hardware.
#[derive(Debug, Clone, clap::Args)]
pub struct ReplayArgs {
    /// The MCAP file (written by `poke_recorder`).
    pub file: PathBuf,
    /// Robot seconds per wall second (1: the recorded timing; 0: as fast as possible).
    #[arg(long, default_value_t = 1.0, value_parser = parse_speed)]
    pub speed: f64,
    /// After each frame, wait (up to 10 s) until perception has published
    /// its results of it (its `FrameDone`), as a lockstep simulator does: no
    /// frame is lost however busy the machine is.
    #[arg(long)]
    pub wait_frame_done: bool,
    /// Also publish the recorded controller status (perception then tracks
    /// the tool that was active, as in the recording).
    #[arg(long)]
    pub controller_status: bool,
    /// Leave out the camera frames.
    #[arg(long)]
    pub no_camera: bool,
    /// iceoryx2 domain to publish into.
    #[arg(long, default_value = "default", value_parser = crate::parse_domain)]
    pub domain: Domain,
}

fn parse_speed(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("{s:?}: allowed a factor >= 0 (0: as fast as possible)")),
    }
}

/// Why a recording cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file cannot be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The file is not valid MCAP.
    #[error("{path}: MCAP: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The mcap library's error.
        source: mcap::McapError,
    },
    /// A message is not valid JSON.
    #[error("{topic} message {index}: not JSON: {reason}")]
    Json {
        /// The topic.
        topic: String,
        /// Its index in the file.
        index: usize,
        /// The parser's error.
        reason: String,
    },
    /// A message is not the topic's type.
    #[error("{topic} message {index}: {source}")]
    Message {
        /// The topic.
        topic: String,
        /// Its index in the file.
        index: usize,
        /// What is wrong.
        source: JsonDecodeError,
    },
    /// A camera frame cannot be decoded.
    #[error("{topic} message {index}: {source}")]
    Image {
        /// The topic.
        topic: String,
        /// Its index in the file.
        index: usize,
        /// What is wrong.
        source: ImageDecodeError,
    },
}

/// One message to publish.
#[derive(Debug, Clone)]
pub enum ReplayEvent {
    /// A joint state.
    JointState(JointState),
    /// A camera frame and its pixels.
    Frame(FrameHeader, Vec<u8>),
    /// A controller status.
    ControllerStatus(ControllerStatus),
}

/// Which recorded topics to load.
#[derive(Debug, Clone, Copy)]
pub struct ReplayTopics {
    /// Camera frames.
    pub camera: bool,
    /// Controller status.
    pub controller_status: bool,
}

/// The events of a recording to replay, in order of robot time (`log_time`;
/// messages of equal time keep the file's order), each with its time.
pub fn load(path: &Path, topics: ReplayTopics) -> Result<Vec<(u64, ReplayEvent)>, ReplayError> {
    let bytes = std::fs::read(path).map_err(|source| ReplayError::Io { path: path.into(), source })?;
    let mcap_err = |source| ReplayError::Mcap { path: path.into(), source };
    let mut events = Vec::new();
    for (index, m) in mcap::MessageStream::new(&bytes).map_err(mcap_err)?.enumerate() {
        let m = m.map_err(mcap_err)?;
        let topic = m.channel.topic.as_str();
        let wanted = topic == services::JOINT_STATE
            || (topic == services::CAMERA_IMAGE && topics.camera)
            || (topic == services::CONTROLLER_STATUS && topics.controller_status);
        if !wanted {
            continue;
        }
        let value: serde_json::Value = serde_json::from_slice(&m.data)
            .map_err(|e| ReplayError::Json { topic: topic.into(), index, reason: e.to_string() })?;
        let message_err = |source| ReplayError::Message { topic: topic.into(), index, source };
        let event = match topic {
            services::JOINT_STATE => ReplayEvent::JointState(JointState::from_json(&value).map_err(message_err)?),
            services::CONTROLLER_STATUS => {
                ReplayEvent::ControllerStatus(ControllerStatus::from_json(&value).map_err(message_err)?)
            }
            _ => {
                let (h, pixels) = raw_image::from_json(&value, m.sequence as u64)
                    .map_err(|source| ReplayError::Image { topic: topic.into(), index, source })?;
                ReplayEvent::Frame(h, pixels)
            }
        };
        events.push((m.log_time, event));
    }
    events.sort_by_key(|(t, _)| *t);
    Ok(events)
}

/// What a replay published.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReplayCounts {
    /// Joint states published.
    pub joint_states: u64,
    /// Camera frames published.
    pub frames: u64,
    /// Controller statuses published.
    pub statuses: u64,
    /// `--wait-frame-done`: frames perception did not finish within 10 s.
    pub frame_done_timeouts: u64,
}

/// How long `--wait-frame-done` waits for one frame (and for perception to
/// subscribe before the first).
const FRAME_DONE_TIMEOUT: Duration = Duration::from_secs(10);

/// Publishes the recording into `args.domain`; stops early on a
/// termination signal.
pub fn replay(args: &ReplayArgs) -> anyhow::Result<ReplayCounts> {
    let topics = ReplayTopics { camera: !args.no_camera, controller_status: args.controller_status };
    let events = load(&args.file, topics)?;
    let node = services::create_node(&args.domain, "replay").context("cannot create the replay node")?;
    let states = services::joint_state(&node)?.publisher_builder().create().map_err(ipc_err(services::JOINT_STATE))?;
    let state_ready = services::joint_state_ready(&node)?.notifier_builder().create().map_err(ipc_err(services::JOINT_STATE_READY))?;
    let status_pub = if args.controller_status {
        let p = services::controller_status(&node)?.publisher_builder().create().map_err(ipc_err(services::CONTROLLER_STATUS))?;
        let n = services::controller_status_ready(&node)?.notifier_builder().create().map_err(ipc_err(services::CONTROLLER_STATUS_READY))?;
        Some((p, n))
    } else {
        None
    };
    let max_frame = events.iter().map(|(_, e)| if let ReplayEvent::Frame(_, p) = e { p.len() } else { 0 }).max().unwrap_or(0);
    let camera_service = services::camera_image(&node)?;
    let camera = if max_frame > 0 {
        let p = camera_service.publisher_builder().initial_max_slice_len(max_frame).create().map_err(ipc_err(services::CAMERA_IMAGE))?;
        let n = services::camera_image_ready(&node)?.notifier_builder().create().map_err(ipc_err(services::CAMERA_IMAGE_READY))?;
        Some((p, n))
    } else {
        None
    };
    let done = if args.wait_frame_done {
        let s = services::frame_done(&node)?.subscriber_builder().create().map_err(ipc_err(services::FRAME_DONE))?;
        let l = services::frame_done_ready(&node)?.listener_builder().create().map_err(ipc_err(services::FRAME_DONE_READY))?;
        // The frames' subscriber (perception) must be there before the first frame.
        let start = Instant::now();
        while camera.is_some() && camera_service.dynamic_config().number_of_subscribers() == 0 {
            if start.elapsed() > FRAME_DONE_TIMEOUT || process::termination_requested() {
                return Err(anyhow!("no subscriber of {} in domain {} within 10 s", services::CAMERA_IMAGE, args.domain));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        Some((s, l))
    } else {
        None
    };

    let mut counts = ReplayCounts::default();
    let t0 = events.first().map_or(0, |(t, _)| *t);
    let mut clock = Instant::now();
    let mut clock_t = t0;
    for (t, event) in &events {
        if process::termination_requested() {
            break;
        }
        if args.speed > 0.0 {
            let due = clock + Duration::from_secs_f64(t.saturating_sub(clock_t) as f64 * 1e-9 / args.speed);
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        match event {
            ReplayEvent::JointState(s) => {
                states.send_copy(*s).map_err(ipc_err(services::JOINT_STATE))?;
                let _ = state_ready.notify();
                counts.joint_states += 1;
            }
            ReplayEvent::ControllerStatus(s) => {
                if let Some((p, n)) = &status_pub {
                    p.send_copy(*s).map_err(ipc_err(services::CONTROLLER_STATUS))?;
                    let _ = n.notify();
                    counts.statuses += 1;
                }
            }
            ReplayEvent::Frame(h, pixels) => {
                let Some((p, n)) = &camera else { continue };
                let sample = p.loan_slice_uninit(pixels.len()).map_err(ipc_err(services::CAMERA_IMAGE))?;
                let mut sample = sample.write_from_slice(pixels);
                *sample.user_header_mut() = *h;
                sample.send().map_err(ipc_err(services::CAMERA_IMAGE))?;
                let _ = n.notify();
                counts.frames += 1;
                if let Some((sub, listener)) = &done {
                    if !wait_done(sub, listener, h.stamp.seq) {
                        counts.frame_done_timeouts += 1;
                    }
                    // The pacing goes on from here: waiting is not recorded time.
                    clock = Instant::now();
                    clock_t = *t;
                }
            }
        }
    }
    Ok(counts)
}

/// An iceoryx2 error on `what`, for `map_err`.
fn ipc_err<E: core::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> anyhow::Error {
    move |e| anyhow!("{what}: {e:?}")
}

/// Waits until a `FrameDone` for frame `seq` (or a later one) arrives; false on timeout.
fn wait_done(
    sub: &iceoryx2::port::subscriber::Subscriber<services::Ipc, poke_contract::messages::FrameDone, ()>,
    listener: &iceoryx2::port::listener::Listener<services::Ipc>,
    seq: u64,
) -> bool {
    let start = Instant::now();
    loop {
        while let Ok(Some(d)) = sub.receive() {
            if d.payload().frame_seq >= seq {
                return true;
            }
        }
        if start.elapsed() > FRAME_DONE_TIMEOUT || process::termination_requested() {
            return false;
        }
        let _ = listener.timed_wait(|_| {}, Duration::from_millis(20));
    }
}

/// Replays and prints what was published.
pub fn run(args: ReplayArgs) -> anyhow::Result<()> {
    let c = replay(&args)?;
    println!(
        "replay: {} joint states, {} camera frames, {} controller statuses published into domain {}{}",
        c.joint_states,
        c.frames,
        c.statuses,
        args.domain,
        if args.wait_frame_done { format!("; {} frames without perception's answer within 10 s", c.frame_done_timeouts) } else { String::new() }
    );
    Ok(())
}
