//! The recorder process: subscribes to the set's topics off the real-time
//! path and writes them to an MCAP file (`poke_recorder`).
//!
//! One thread receives: it wakes on the hardware's joint-state event (or
//! every 5 ms), drains every subscription and serializes what it got. A
//! second thread writes the MCAP file (compression, disk I/O). What the
//! recorder cannot keep is counted: samples that a full subscriber buffer
//! overwrote (gaps in the sequence numbers) and messages the writer thread
//! had no room for.

use crate::json_message::JsonMessage;
use crate::mcap_log::{Channel, Encoded, ImageChannel, McapLog};
use anyhow::{anyhow, Context};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ZeroCopySend;
use poke_contract::messages::FrameHeader;
use poke_contract::services::{self, Ipc};
use poke_contract::Domain;
use poke_runtime::process;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::Duration;

/// The recorder's options: the `poke_recorder` command line, and the
/// launcher's `--record` flags.
#[derive(Debug, Clone, clap::Args)]
pub struct RecordArgs {
    /// The MCAP file to write.
    #[arg(long, value_name = "FILE.mcap")]
    pub out: PathBuf,
    /// Camera frames per second of robot time to keep (0: none).
    #[arg(long, default_value_t = 5.0, value_parser = parse_rate)]
    pub camera_hz: f64,
    /// Also record the simulator's ground truth (evaluation only, 1 kHz).
    #[arg(long)]
    pub ground_truth: bool,
    /// iceoryx2 domain of the set.
    #[arg(long, default_value = "default", value_parser = crate::parse_domain)]
    pub domain: Domain,
}

impl RecordArgs {
    /// The `poke_recorder` arguments for these options (what a launcher spawns).
    pub fn to_argv(&self) -> Vec<String> {
        let mut v = vec![
            "--domain".to_string(),
            self.domain.name().to_string(),
            "--out".into(),
            self.out.display().to_string(),
            "--camera-hz".into(),
            self.camera_hz.to_string(),
        ];
        if self.ground_truth {
            v.push("--ground-truth".into());
        }
        v
    }
}

fn parse_rate(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && (0.0..=1000.0).contains(&v) => Ok(v),
        _ => Err(format!("{s:?}: allowed a rate in frames per second, 0..=1000 (0: no frames)")),
    }
}

/// The line the recorder prints to stderr once all its subscriptions exist.
pub const READY_LINE: &str = "poke_recorder: recording";

/// Messages the writer thread may have queued.
const QUEUE: usize = 16_384;
/// Camera frames the writer thread may have queued (each holds its pixels).
const FRAMES_QUEUED: usize = 32;

/// What a recording kept and lost, per topic.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RecordCounts {
    /// Messages written.
    pub written: BTreeMap<String, u64>,
    /// Samples lost before the recorder got them (sequence gaps).
    pub lost: BTreeMap<String, u64>,
    /// Messages received but not written: the writer thread was behind.
    pub dropped: BTreeMap<String, u64>,
    /// Camera frames received and left out by `--camera-hz`.
    pub frames_skipped: u64,
}

/// One subscription of the recorder.
struct Sub<M: core::fmt::Debug + ZeroCopySend + 'static> {
    topic: &'static str,
    sub: Subscriber<Ipc, M, ()>,
    channel: Channel<M>,
    next_seq: Option<u64>,
    /// Several publishers (heartbeats): no sequence gap counting.
    many_publishers: bool,
}

impl<M: JsonMessage + core::fmt::Debug + ZeroCopySend + 'static> Sub<M> {
    fn drain(&mut self, out: &mut Output) {
        while let Ok(Some(s)) = self.sub.receive() {
            let m = *s.payload();
            drop(s);
            if !self.many_publishers {
                count_gap(&mut self.next_seq, m.stamp().seq, self.topic, &mut out.counts);
            }
            out.send(self.topic, Pending::Encoded(self.channel.encode(&m)));
        }
    }
}

fn count_gap(next: &mut Option<u64>, seq: u64, topic: &str, counts: &mut RecordCounts) {
    if let Some(n) = *next {
        if seq > n {
            *counts.lost.entry(topic.to_string()).or_default() += seq - n;
        }
    }
    *next = Some(seq + 1);
}

/// What the receiving thread hands the writer: a message serialized, or a
/// camera frame's pixels (base64 and JSON take a few ms a frame: the
/// writer thread does that, so the receiving thread keeps up).
enum Pending {
    Encoded(Encoded),
    Frame(ImageChannel, FrameHeader, Vec<u8>),
}

/// The receiving thread's side of the writer queue.
struct Output {
    queue: mpsc::SyncSender<Pending>,
    counts: RecordCounts,
    /// Frames queued and not yet written.
    frames: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

impl Output {
    fn send(&mut self, topic: &str, m: Pending) {
        use std::sync::atomic::Ordering::SeqCst;
        let frame = matches!(m, Pending::Frame(..));
        if frame && self.frames.fetch_add(1, SeqCst) >= FRAMES_QUEUED {
            self.frames.fetch_sub(1, SeqCst);
            *self.counts.dropped.entry(topic.to_string()).or_default() += 1;
            return;
        }
        if self.queue.try_send(m).is_err() {
            if frame {
                self.frames.fetch_sub(1, SeqCst);
            }
            *self.counts.dropped.entry(topic.to_string()).or_default() += 1;
        }
    }
}

/// Type-erased subscription, to drain them all in one loop.
trait Drain {
    fn drain(&mut self, out: &mut Output);
}

impl<M: JsonMessage + core::fmt::Debug + ZeroCopySend + 'static> Drain for Sub<M> {
    fn drain(&mut self, out: &mut Output) {
        Sub::drain(self, out)
    }
}

fn subscribe<M: JsonMessage + core::fmt::Debug + ZeroCopySend + 'static>(
    node: &iceoryx2::node::Node<Ipc>,
    log: &mut McapLog<std::io::BufWriter<std::fs::File>>,
    topic: &'static str,
    open: crate::topic::Opener<M>,
) -> anyhow::Result<Box<dyn Drain>> {
    let sub = open(node)?.subscriber_builder().create().map_err(|e| anyhow!("cannot subscribe to {topic}: {e:?}"))?;
    let channel = log.channel::<M>(topic)?;
    Ok(Box::new(Sub { topic, sub, channel, next_seq: None, many_publishers: topic == services::HEARTBEAT }))
}

/// Records until SIGINT or SIGTERM (install the handler first), then
/// closes the file; returns what was kept and lost.
pub fn record(args: &RecordArgs) -> anyhow::Result<RecordCounts> {
    use services as s;
    let node = s::create_node(&args.domain, "recorder").context("cannot create the recorder's node")?;
    let mut log = McapLog::create(&args.out)?;
    let mut subs: Vec<Box<dyn Drain>> = vec![
        subscribe(&node, &mut log, s::JOINT_STATE, s::joint_state)?,
        subscribe(&node, &mut log, s::JOINT_COMMAND, s::joint_command)?,
        subscribe(&node, &mut log, s::CONTROLLER_STATUS, s::controller_status)?,
        subscribe(&node, &mut log, s::POKE_STATUS, s::poke_status)?,
        subscribe(&node, &mut log, s::OBJECT_POSE, s::object_pose)?,
        subscribe(&node, &mut log, s::PUSHER_ESTIMATE, s::pusher_estimate)?,
        subscribe(&node, &mut log, s::FRAME_DONE, s::frame_done)?,
        subscribe(&node, &mut log, s::HEARTBEAT, s::heartbeat)?,
    ];
    if args.ground_truth {
        subs.push(subscribe(&node, &mut log, s::GROUND_TRUTH, s::ground_truth)?);
    }
    let camera = if args.camera_hz > 0.0 {
        let sub = s::camera_image(&node)?
            .subscriber_builder()
            .create()
            .map_err(|e| anyhow!("cannot subscribe to {}: {e:?}", s::CAMERA_IMAGE))?;
        Some((sub, log.image_channel(s::CAMERA_IMAGE)?))
    } else {
        None
    };
    let wake = s::joint_state_ready(&node)?
        .listener_builder()
        .create()
        .map_err(|e| anyhow!("cannot listen on {}: {e:?}", s::JOINT_STATE_READY))?;

    let (queue, receiver) = mpsc::sync_channel::<Pending>(QUEUE);
    let frames = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let frames_written = frames.clone();
    let writer = std::thread::Builder::new()
        .name("recorder.writer".into())
        .spawn(move || -> anyhow::Result<BTreeMap<String, u64>> {
            for m in receiver {
                match m {
                    Pending::Encoded(m) => log.write(&m)?,
                    Pending::Frame(channel, h, pixels) => {
                        log.write(&channel.encode(&h, &pixels))?;
                        frames_written.fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
                    }
                }
            }
            Ok(log.finish()?)
        })
        .context("cannot start the writer thread")?;
    let mut out = Output { queue, counts: RecordCounts::default(), frames };
    eprintln!("{READY_LINE} domain {} to {} (camera {} Hz)", args.domain, args.out.display(), args.camera_hz);

    let frame_period_ns = if args.camera_hz > 0.0 { (1e9 / args.camera_hz) as u64 } else { u64::MAX };
    let mut next_frame_ns = 0u64;
    let mut frame_seq = None;
    while !process::termination_requested() {
        // Woken by each joint state, or every 5 ms without a hardware.
        let _ = wake.timed_wait(|_| {}, Duration::from_millis(5));
        for sub in subs.iter_mut() {
            sub.drain(&mut out);
        }
        if let Some((sub, channel)) = &camera {
            drain_frames(sub, channel, frame_period_ns, &mut next_frame_ns, &mut frame_seq, &mut out);
        }
    }
    let Output { queue, mut counts, .. } = out;
    drop(queue);
    counts.written = writer.join().map_err(|_| anyhow!("the MCAP writer thread panicked"))??;
    Ok(counts)
}

fn drain_frames(
    sub: &Subscriber<Ipc, [u8], FrameHeader>,
    channel: &ImageChannel,
    period_ns: u64,
    next_ns: &mut u64,
    seq: &mut Option<u64>,
    out: &mut Output,
) {
    while let Ok(Some(s)) = sub.receive() {
        let h = *s.user_header();
        count_gap(seq, h.stamp.seq, services::CAMERA_IMAGE, &mut out.counts);
        if h.stamp.t_ns < *next_ns {
            out.counts.frames_skipped += 1;
            continue;
        }
        *next_ns = h.stamp.t_ns.saturating_add(period_ns);
        let m = Pending::Frame(*channel, h, s.payload().to_vec());
        drop(s);
        out.send(services::CAMERA_IMAGE, m);
    }
}

/// `main` of `poke_recorder`: parses the command line, records, prints
/// the counts.
pub fn main() -> std::process::ExitCode {
    use clap::Parser;
    #[derive(clap::Parser)]
    #[command(name = "poke_recorder", about = "Records the topics of a poke set to an MCAP file (Foxglove)")]
    struct Cli {
        #[command(flatten)]
        record: RecordArgs,
    }
    process::install_termination_handler();
    let cli = Cli::parse();
    match record(&cli.record) {
        Ok(c) => {
            eprintln!("poke_recorder: closed {}", cli.record.out.display());
            for (topic, n) in &c.written {
                let lost = c.lost.get(topic).copied().unwrap_or(0);
                let dropped = c.dropped.get(topic).copied().unwrap_or(0);
                eprintln!("poke_recorder:   {topic}: {n} written, {lost} lost, {dropped} dropped");
            }
            eprintln!("poke_recorder:   camera frames left out by --camera-hz: {}", c.frames_skipped);
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("poke_recorder: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
