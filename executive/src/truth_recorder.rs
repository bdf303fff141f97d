//! The task's evaluation thread over the simulator's ground truth.

use crate::task_metrics::TaskMetrics;
use crate::task_run::Evaluation;
use poke_contract::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Ticks between ground-truth samples of the path (1 kHz ticks; ~30 Hz).
pub const TRUTH_DECIMATION: u64 = 33;

/// Why the evaluation thread did not start.
#[derive(Debug, thiserror::Error)]
pub enum TruthRecorderError {
    /// Its ports could not be opened.
    #[error("evaluation thread: {0}")]
    Ports(String),
    /// It did not answer within 30 s.
    #[error("evaluation thread did not start")]
    NotStarted,
}

/// The evaluation thread: subscribes to the simulator's ground truth and
/// samples the true object pose at camera rate (every 33rd tick) into
/// [`TaskMetrics`]. Nothing it reads reaches the planner.
pub struct TruthRecorder {
    metrics: Arc<Mutex<TaskMetrics>>,
    latest: Arc<Mutex<Option<GroundTruth>>>,
    /// The ticks from which each next waypoint is the target: a sample's
    /// target is the number of them at or before its tick, so a late-read
    /// sample is labelled as it would have been on time.
    target_from: Arc<Mutex<Vec<u64>>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    /// [`Evaluation::at`] waits for the tick asked for (lockstep); in
    /// realtime it takes the latest.
    waits: bool,
}

type TruthSubscriber = iceoryx2::port::subscriber::Subscriber<Ipc, GroundTruth, ()>;

fn open(domain: &Domain) -> Result<(iceoryx2::node::Node<Ipc>, TruthSubscriber), String> {
    let node = create_node(domain, "poke_task_evaluation").map_err(|e| e.to_string())?;
    let sub = ground_truth(&node)
        .map_err(|e| e.to_string())
        .and_then(|t| t.subscriber_builder().create().map_err(|e| format!("ground truth subscriber: {e:?}")))?;
    Ok((node, sub))
}

impl TruthRecorder {
    /// Starts the thread on `domain`, scoring the path `polyline` (the
    /// start, then the waypoints, in the table's frame).
    pub fn start(domain: &Domain, polyline: Vec<[f64; 2]>) -> Result<Self, TruthRecorderError> {
        Self::start_with(domain, polyline, true)
    }

    /// [`TruthRecorder::start`] for a realtime set: [`Evaluation::at`]
    /// takes the latest ground truth without waiting for a tick.
    pub fn start_realtime(domain: &Domain, polyline: Vec<[f64; 2]>) -> Result<Self, TruthRecorderError> {
        Self::start_with(domain, polyline, false)
    }

    /// Whether `domain` has a ground truth: a simulator's truth topic
    /// (`poke/sim/ground_truth`) exists. Hardware has none.
    pub fn exists(domain: &Domain) -> bool {
        use iceoryx2::prelude::{MessagingPattern, ServiceName};
        use iceoryx2::service::Service as _;
        let Ok(name) = ServiceName::new(GROUND_TRUTH) else { return false };
        iceoryx2::service::ipc::Service::does_exist(&name, &domain.config(), MessagingPattern::PublishSubscribe).unwrap_or(false)
    }

    /// The recorder of a set without a ground truth (hardware): it opens no
    /// port and measures nothing; [`Evaluation::at`] is `None`.
    pub fn none(polyline: Vec<[f64; 2]>) -> Self {
        TruthRecorder {
            metrics: Arc::new(Mutex::new(TaskMetrics::new(polyline))),
            latest: Arc::new(Mutex::new(None)),
            target_from: Arc::new(Mutex::new(Vec::new())),
            stop: Arc::new(AtomicBool::new(false)),
            thread: None,
            waits: false,
        }
    }

    fn start_with(domain: &Domain, polyline: Vec<[f64; 2]>, waits: bool) -> Result<Self, TruthRecorderError> {
        let metrics = Arc::new(Mutex::new(TaskMetrics::new(polyline)));
        let latest = Arc::new(Mutex::new(None));
        let target_from = Arc::new(Mutex::new(Vec::<u64>::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let (m, l, t, s, d) = (metrics.clone(), latest.clone(), target_from.clone(), stop.clone(), domain.clone());
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || {
            let (_node, sub) = match open(&d) {
                Ok(p) => p,
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                    return;
                }
            };
            let _ = ready_tx.send(Ok(()));
            while !s.load(Ordering::Relaxed) {
                let mut any = false;
                while let Ok(Some(g)) = sub.receive() {
                    let g = *g.payload();
                    any = true;
                    if g.tick % TRUTH_DECIMATION == 0 {
                        let target = t.lock().map_or(0, |from| from.iter().filter(|&&k| k <= g.tick).count());
                        if let Ok(mut m) = m.lock() {
                            m.sample_with(g.stamp.t_ns as f64 * 1e-9, g.object_pose, target, g.object_z, g.in_contact == 1, g.pusher);
                        }
                    }
                    if let Ok(mut l) = l.lock() {
                        *l = Some(g);
                    }
                }
                if !any {
                    std::thread::sleep(Duration::from_micros(500));
                }
            }
        });
        match ready_rx.recv_timeout(Duration::from_secs(30)) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(TruthRecorderError::Ports(e)),
            Err(_) => return Err(TruthRecorderError::NotStarted),
        }
        Ok(TruthRecorder { metrics, latest, target_from, stop, thread: Some(thread), waits })
    }

    fn latest(&self) -> Option<GroundTruth> {
        self.latest.lock().ok().and_then(|g| *g)
    }

    /// Stops the thread; the metrics of the run.
    pub fn finish(mut self) -> TaskMetrics {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.metrics.lock().map(|m| m.clone()).unwrap_or_else(|e| e.into_inner().clone())
    }
}

impl Evaluation for TruthRecorder {
    /// The ground truth of `tick` (the tick the simulator is parked at), once
    /// the thread has read that far; the latest one after 5 s of wall time.
    fn at(&self, tick: u64) -> Option<GroundTruth> {
        let wall = Instant::now();
        loop {
            let g = self.latest();
            if !self.waits || g.is_some_and(|g| g.tick >= tick) || wall.elapsed() > Duration::from_secs(5) {
                return g;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }

    fn reached(&self, target: usize, pose: [f64; 3]) {
        if self.thread.is_none() {
            return; // no ground truth
        }
        if let Ok(mut m) = self.metrics.lock() {
            m.reached(target, pose);
        }
    }

    fn next_target_from(&self, tick: u64) {
        if let Ok(mut from) = self.target_from.lock() {
            from.push(tick);
        }
    }
}
