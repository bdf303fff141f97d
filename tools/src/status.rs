//! `poke status`: the processes of a domain, their heartbeats, and the
//! topic rates, measured over a short window.

use crate::json_message::JsonMessage;
use crate::topic::{dispatch, exists, Opener, Topic, TopicHandler};
use anyhow::Context;
use iceoryx2::node::{Node, NodeState, NodeView};
use iceoryx2::prelude::{CallbackProgression, ZeroCopySend};
use poke_contract::messages::{Heartbeat, ProcessKind, ProcessState, TimingStatistics};
use poke_contract::services::{self, Ipc};
use poke_contract::Domain;
use poke_runtime::time::monotonic_ns;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// A heartbeat older than this marks its process as frozen (stale).
pub const STALE_AFTER_NS: u64 = 500_000_000;

/// Node names of the processes that publish heartbeats.
const HEARTBEAT_NODES: &[&str] = &["sim_robot", "hardware", "rt_control", "perception", "learner"];

/// `poke status`: what runs in a domain.
#[derive(Debug, Clone, clap::Args)]
pub struct StatusArgs {
    /// How long to listen for heartbeats and messages, ms.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(100..=60_000))]
    pub window_ms: u64,
    /// iceoryx2 domain of the set.
    #[arg(long, default_value = "default", value_parser = crate::parse_domain)]
    pub domain: Domain,
}

/// An iceoryx2 node of the domain.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// Its name (`rt_control`, `rt_control.io`, `poke`, ...).
    pub name: String,
    /// Its process id, if iceoryx2 can tell.
    pub pid: Option<u32>,
    /// `alive`, `dead` (crashed, resources left), `inaccessible` or `undefined`.
    pub state: &'static str,
}

/// The measured rate of one topic.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicRate {
    /// The topic.
    pub topic: Topic,
    /// Messages received in the window.
    pub received: u64,
    /// Messages published in the window, from the sequence numbers (also
    /// those the tool's buffer could not hold).
    pub published: u64,
    /// Messages per wall-clock second.
    pub per_wall_s: f64,
    /// Messages per second of robot time (from their stamps), if it passed.
    pub per_robot_s: Option<f64>,
}

/// The latest heartbeat of one process and its age.
#[derive(Debug, Clone, PartialEq)]
pub struct ProcessHeartbeat {
    /// The heartbeat.
    pub heartbeat: Heartbeat,
    /// Age at the end of the window, ns.
    pub age_ns: u64,
}

impl ProcessHeartbeat {
    /// True if the heartbeat is older than [`STALE_AFTER_NS`].
    pub fn is_stale(&self) -> bool {
        self.age_ns > STALE_AFTER_NS
    }
}

/// What `poke status` found.
#[derive(Debug, Clone, PartialEq)]
pub struct StatusReport {
    /// The domain.
    pub domain: String,
    /// The window, s.
    pub window_s: f64,
    /// Every node of the domain (except the tool's own).
    pub nodes: Vec<NodeInfo>,
    /// The latest heartbeat per process id.
    pub heartbeats: BTreeMap<u32, ProcessHeartbeat>,
    /// Topics that exist in the domain.
    pub rates: Vec<TopicRate>,
    /// The latest timing statistics per process kind code (realtime mode).
    pub timing: BTreeMap<u32, TimingStatistics>,
}

impl StatusReport {
    /// The processes shown as frozen: a heartbeat older than 500 ms, or a
    /// live process of the set (by node name) with no heartbeat in the window.
    /// Returns their names.
    pub fn frozen(&self) -> Vec<String> {
        let mut out: Vec<String> = self
            .heartbeats
            .values()
            .filter(|h| h.is_stale())
            .map(|h| process_name(h.heartbeat.process))
            .collect();
        for n in &self.nodes {
            let silent = n.pid.is_none_or(|p| !self.heartbeats.contains_key(&p));
            if n.state == "alive" && HEARTBEAT_NODES.contains(&n.name.as_str()) && silent && !out.contains(&n.name) {
                out.push(n.name.clone());
            }
        }
        out
    }

    /// The report as text, one item per line.
    pub fn render(&self) -> String {
        let mut s = format!("domain {} ({:.1} s window)\n", self.domain, self.window_s);
        if self.nodes.is_empty() {
            s += "  no nodes: nothing runs in this domain\n";
            return s;
        }
        s += "nodes:\n";
        for n in &self.nodes {
            let pid = n.pid.map_or_else(|| "?".to_string(), |p| p.to_string());
            s += &format!("  {:<16} pid {:<8} {}\n", n.name, pid, n.state);
        }
        s += "heartbeats:\n";
        if self.heartbeats.is_empty() {
            s += "  none in the window\n";
        }
        for (pid, h) in &self.heartbeats {
            let hb = &h.heartbeat;
            let state = ProcessState::from_code(hb.state).map_or_else(|| format!("state {}", hb.state), |p| format!("{p:?}"));
            let n = (hb.n_counters as usize).min(8);
            s += &format!(
                "  {:<12} pid {:<8} {:<8} age {:>6.0} ms{} robot time {:.3} s counters {:?} {:?}\n",
                process_name(hb.process),
                pid,
                state,
                h.age_ns as f64 * 1e-6,
                if h.is_stale() { " FROZEN (stale heartbeat)" } else { "" },
                hb.robot_time_ns as f64 * 1e-9,
                &hb.counters[..n],
                hb.detail()
            );
        }
        for name in self.frozen() {
            if !self.heartbeats.values().any(|h| process_name(h.heartbeat.process) == name) {
                s += &format!("  {name:<12} FROZEN: alive, but no heartbeat within the window\n");
            }
        }
        if !self.timing.is_empty() {
            s += "timing (p50 / p99 / p99.9 / max, us):\n";
        }
        for t in self.timing.values() {
            s += &render_timing(t);
        }
        s += "topics:\n";
        for r in &self.rates {
            let robot = r.per_robot_s.map_or_else(|| "-".to_string(), |v| format!("{v:.1}"));
            s += &format!(
                "  {:<30} {:>9.1} /s wall {:>9} /s robot time  ({} received, {} published)\n",
                r.topic.name(),
                r.per_wall_s,
                robot,
                r.received,
                r.published
            );
        }
        let frozen = self.frozen();
        if !frozen.is_empty() {
            s += &format!("FROZEN: {}\n", frozen.join(", "));
        }
        s
    }
}

/// A process kind's name (`rt_control`), or `kind N` for an unknown code.
pub fn process_name(code: u32) -> String {
    match ProcessKind::from_code(code) {
        Some(ProcessKind::Hardware) => "hardware".into(),
        Some(ProcessKind::RtControl) => "rt_control".into(),
        Some(ProcessKind::Perception) => "perception".into(),
        Some(ProcessKind::Learner) => "learner".into(),
        None => format!("kind {code}"),
    }
}

/// The nodes of `domain`.
pub fn list_nodes(domain: &Domain) -> Vec<NodeInfo> {
    let config = domain.config();
    let mut nodes = Vec::new();
    let _ = Node::<Ipc>::list(&config, |state| {
        let info = match &state {
            NodeState::Alive(v) => node_info(v, "alive"),
            NodeState::Dead(v) => node_info(v, "dead"),
            NodeState::Inaccessible(id) => NodeInfo { name: format!("{id}"), pid: None, state: "inaccessible" },
            NodeState::Undefined(id) => NodeInfo { name: format!("{id}"), pid: None, state: "undefined" },
        };
        nodes.push(info);
        CallbackProgression::Continue
    });
    nodes.sort_by(|a, b| (a.pid, &a.name).cmp(&(b.pid, &b.name)));
    nodes
}

fn node_info(v: &impl NodeView, state: &'static str) -> NodeInfo {
    let name = v.details().as_ref().map_or_else(|| "?".to_string(), |d| d.name().to_string());
    let pid = v.id().pid::<Ipc>().ok().map(|p| p.value() as u32);
    NodeInfo { name, pid, state }
}

/// The names of a process's timing measures (CONTRACT.md, "`TimingStatistics`").
fn measure_names(process: u32) -> &'static [&'static str] {
    match ProcessKind::from_code(process) {
        Some(ProcessKind::RtControl) => &["wake-up", "compute", "state age"],
        Some(ProcessKind::Hardware) => &["servo wake-up", "command delay"],
        Some(ProcessKind::Perception) => &["exposure-to-pose"],
        _ => &[],
    }
}

/// One process's timing statistics, a line per measure.
fn render_timing(t: &TimingStatistics) -> String {
    let sched = if t.sched_policy == 1 { format!("SCHED_FIFO {}", t.sched_priority) } else { "normal scheduling".to_string() };
    let mut s = format!(
        "  {:<12} {sched}, {} cycles, {} late, {} deadlines skipped, {} samples dropped\n",
        process_name(t.process),
        t.cycles,
        t.late_cycles,
        t.overruns,
        t.dropped_samples
    );
    let us = |ns: u64| ns as f64 / 1e3;
    for (i, name) in measure_names(t.process).iter().enumerate().take(t.n_measures as usize) {
        s += &format!(
            "    {name:<18} {:>9.1} {:>9.1} {:>9.1} {:>9.1}  ({} values)\n",
            us(t.p50_ns[i]),
            us(t.p99_ns[i]),
            us(t.p999_ns[i]),
            us(t.max_ns[i]),
            t.count[i]
        );
    }
    s
}

/// Listens to `domain` for `window` and reports.
pub fn collect(domain: &Domain, window: Duration) -> anyhow::Result<StatusReport> {
    let own = std::process::id();
    let mut report = StatusReport {
        domain: domain.name().to_string(),
        window_s: window.as_secs_f64(),
        nodes: list_nodes(domain),
        heartbeats: BTreeMap::new(),
        rates: Vec::new(),
        timing: BTreeMap::new(),
    };
    report.nodes.retain(|n| n.pid != Some(own) || n.name != NODE_NAME);
    if report.nodes.is_empty() {
        return Ok(report);
    }
    let node = services::create_node(domain, NODE_NAME).context("cannot create the status node")?;
    let mut probes: Vec<Box<dyn Probe>> = Vec::new();
    for topic in Topic::ALL {
        if exists(&node, topic.name()) {
            if let Some(p) = dispatch(topic, &mut ProbeMaker { node: &node }) {
                probes.push(p);
            }
        }
    }
    let beats = if exists(&node, services::HEARTBEAT) {
        Some(services::heartbeat(&node)?.subscriber_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?)
    } else {
        None
    };
    let timing = if exists(&node, services::TIMING_STATISTICS) {
        Some(services::timing_statistics(&node)?.subscriber_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?)
    } else {
        None
    };
    let start = Instant::now();
    let mut latest: BTreeMap<u32, Heartbeat> = BTreeMap::new();
    while start.elapsed() < window && !poke_runtime::process::termination_requested() {
        for p in probes.iter_mut() {
            p.poll();
        }
        if let Some(b) = &beats {
            while let Ok(Some(s)) = b.receive() {
                latest.insert(s.payload().pid, *s.payload());
            }
        }
        if let Some(t) = &timing {
            while let Ok(Some(s)) = t.receive() {
                report.timing.insert(s.payload().process, *s.payload());
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let now = monotonic_ns();
    report.heartbeats = latest
        .into_iter()
        .map(|(pid, hb)| (pid, ProcessHeartbeat { age_ns: now.saturating_sub(hb.stamp.t_ns), heartbeat: hb }))
        .collect();
    report.rates = probes.iter().map(|p| p.rate()).collect();
    Ok(report)
}

/// The status tool's node name.
const NODE_NAME: &str = "tools.status";

/// Prints the status of `args.domain`.
pub fn run(args: StatusArgs) -> anyhow::Result<()> {
    let report = collect(&args.domain, Duration::from_millis(args.window_ms))?;
    print!("{}", report.render());
    Ok(())
}

/// Sequence numbers and stamps seen on one topic.
#[derive(Debug, Clone, Default)]
struct SeqWindow {
    first: Option<(u64, u64, Instant)>,
    last: Option<(u64, u64, Instant)>,
    received: u64,
}

impl SeqWindow {
    fn see(&mut self, seq: u64, t_ns: u64) {
        let now = Instant::now();
        self.first.get_or_insert((seq, t_ns, now));
        self.last = Some((seq, t_ns, now));
        self.received += 1;
    }
    fn rate(&self, topic: Topic) -> TopicRate {
        let mut r = TopicRate { topic, received: self.received, published: self.received, per_wall_s: 0.0, per_robot_s: None };
        if let (Some((s0, t0, w0)), Some((s1, t1, w1))) = (self.first, self.last) {
            let n = s1.saturating_sub(s0);
            r.published = n + 1;
            let wall = w1.duration_since(w0).as_secs_f64();
            if wall > 0.0 {
                r.per_wall_s = n as f64 / wall;
            }
            if t1 > t0 {
                r.per_robot_s = Some(n as f64 / ((t1 - t0) as f64 * 1e-9));
            }
        }
        r
    }
}

trait Probe {
    fn poll(&mut self);
    fn rate(&self) -> TopicRate;
}

struct MessageProbe<M: core::fmt::Debug + ZeroCopySend + 'static> {
    topic: Topic,
    sub: iceoryx2::port::subscriber::Subscriber<Ipc, M, ()>,
    seen: SeqWindow,
}

impl<M: JsonMessage + core::fmt::Debug + ZeroCopySend + 'static> Probe for MessageProbe<M> {
    fn poll(&mut self) {
        while let Ok(Some(s)) = self.sub.receive() {
            let st = s.payload().stamp();
            self.seen.see(st.seq, st.t_ns);
        }
    }
    fn rate(&self) -> TopicRate {
        let mut r = self.seen.rate(self.topic);
        if self.topic == Topic::Heartbeat || self.topic == Topic::PokeCut {
            // Several publishers (or no stamp): the sequence numbers do not add up.
            r.published = r.received;
            r.per_robot_s = None;
            let wall = self.seen.last.zip(self.seen.first).map(|(l, f)| l.2.duration_since(f.2).as_secs_f64());
            r.per_wall_s = wall.filter(|w| *w > 0.0).map_or(0.0, |w| (r.received.saturating_sub(1)) as f64 / w);
        }
        r
    }
}

struct ImageProbe {
    sub: iceoryx2::port::subscriber::Subscriber<Ipc, [u8], poke_contract::messages::FrameHeader>,
    seen: SeqWindow,
}

impl Probe for ImageProbe {
    fn poll(&mut self) {
        while let Ok(Some(s)) = self.sub.receive() {
            let h = s.user_header();
            self.seen.see(h.stamp.seq, h.stamp.t_ns);
        }
    }
    fn rate(&self) -> TopicRate {
        self.seen.rate(Topic::CameraImage)
    }
}

struct ProbeMaker<'a> {
    node: &'a Node<Ipc>,
}

impl TopicHandler for ProbeMaker<'_> {
    type Output = Option<Box<dyn Probe>>;
    fn message<M>(&mut self, topic: Topic, open: Opener<M>) -> Self::Output
    where
        M: JsonMessage + core::fmt::Debug + ZeroCopySend + 'static,
    {
        let sub = open(self.node).ok()?.subscriber_builder().create().ok()?;
        Some(Box::new(MessageProbe { topic, sub, seen: SeqWindow::default() }))
    }
    fn image(&mut self, _: Topic) -> Self::Output {
        let sub = services::camera_image(self.node).ok()?.subscriber_builder().create().ok()?;
        Some(Box::new(ImageProbe { sub, seen: SeqWindow::default() }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn beat(kind: ProcessKind, pid: u32) -> Heartbeat {
        Heartbeat { process: kind.code(), pid, state: ProcessState::Ready.code(), ..Heartbeat::default() }
    }

    #[test]
    fn a_stale_heartbeat_and_a_silent_process_are_frozen_by_name() {
        let node = |name: &str, pid| NodeInfo { name: name.into(), pid: Some(pid), state: "alive" };
        let mut report = StatusReport {
            domain: "d".into(),
            window_s: 1.0,
            nodes: vec![node("sim_robot", 10), node("rt_control", 11), node("rt_control.io", 11), node("perception", 12), node("poke", 13)],
            heartbeats: BTreeMap::new(),
            rates: Vec::new(),
            timing: BTreeMap::new(),
        };
        report.heartbeats.insert(10, ProcessHeartbeat { heartbeat: beat(ProcessKind::Hardware, 10), age_ns: 50_000_000 });
        report.heartbeats.insert(11, ProcessHeartbeat { heartbeat: beat(ProcessKind::RtControl, 11), age_ns: 900_000_000 });
        assert_eq!(report.frozen(), vec!["rt_control".to_string(), "perception".to_string()]);
        let text = report.render();
        assert!(text.contains("FROZEN (stale heartbeat)"), "{text}");
        assert!(text.contains("perception   FROZEN: alive, but no heartbeat"), "{text}");
        assert!(text.contains("FROZEN: rt_control, perception"), "{text}");
    }

    #[test]
    fn rates_come_from_sequence_numbers_and_stamps() {
        let mut w = SeqWindow::default();
        w.see(10, 1_000_000_000);
        std::thread::sleep(Duration::from_millis(5));
        w.see(110, 1_100_000_000); // 100 messages in 0.1 s of robot time, 2 received
        let r = w.rate(Topic::JointState);
        assert_eq!(r.received, 2);
        assert_eq!(r.published, 101);
        assert!((r.per_robot_s.unwrap() - 1000.0).abs() < 1e-6);
        assert!(r.per_wall_s > 0.0);
    }

    #[test]
    fn timing_statistics_are_rendered_per_measure() {
        let mut t = TimingStatistics { process: ProcessKind::RtControl.code(), n_measures: 3, sched_policy: 1, sched_priority: 40, cycles: 5000, late_cycles: 3, ..TimingStatistics::default() };
        t.p99_ns = [57_000, 21_000, 140_000, 0];
        let text = render_timing(&t);
        assert!(text.contains("rt_control") && text.contains("SCHED_FIFO 40") && text.contains("3 late"), "{text}");
        assert!(text.contains("state age") && text.contains("140.0"), "{text}");
        assert_eq!(text.lines().count(), 4, "{text}");
    }
}
