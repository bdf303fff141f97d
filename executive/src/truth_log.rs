//! Diagnosis only (simulation): a thread that writes the simulator's ground
//! truth and every tool's tip to a CSV file, for finding out afterwards what
//! the pushers did to the object. Nothing it reads flows back into control:
//! it only writes the file.
//!
//! Columns: `t_s, x, y, heading, z, in_contact, gt_tip0_x, gt_tip0_y, gt_tip0_z
//! (the simulator's own tip of tool 0), tip0_x, tip0_y, tip0_z, ...`
//! (one tip per tool, from the joint encoders through the simulator's true
//! kinematics (`sim_error` of the description, off with
//! `--no-kinematic-error`)). A row every [`DECIMATION`] ticks and at every
//! tick where `in_contact` changes.

use poke_contract::*;
use poke_description::RobotDescription;
use poke_kinematics::kinematic_chain::KinematicChain;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Ticks between rows (1 kHz ticks).
pub const DECIMATION: u64 = 10;

/// Why the truth log failed.
#[derive(Debug, thiserror::Error)]
pub enum TruthLogError {
    /// The robot's kinematics could not be built.
    #[error("truth log: {0}")]
    Kinematics(String),
    /// The file could not be created or written.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: csv::Error,
    },
    /// The thread's ports could not be opened.
    #[error("truth log thread: {0}")]
    Ports(String),
    /// The thread did not start or panicked.
    #[error("truth log thread {0}")]
    Thread(&'static str),
}

/// The running logger; [`TruthLog::finish`] stops it and flushes the file.
pub struct TruthLog {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<Result<(), TruthLogError>>>,
}

/// The columns of the file for `tools` tools.
fn header(tools: usize) -> Vec<String> {
    let mut h: Vec<String> =
        "t_s,x,y,heading,z,in_contact,gt_tip0_x,gt_tip0_y,gt_tip0_z".split(',').map(String::from).collect();
    for t in 0..tools {
        h.extend([format!("tip{t}_x"), format!("tip{t}_y"), format!("tip{t}_z")]);
    }
    h
}

/// One row: the ground truth and each chain's tip at joint positions `q`.
fn row(g: &GroundTruth, chains: &[KinematicChain], q: &poke_kinematics::JointVector) -> Vec<String> {
    let mut r = vec![
        format!("{:.4}", g.stamp.t_ns as f64 * 1e-9),
        format!("{:.5}", g.object_pose[0]),
        format!("{:.5}", g.object_pose[1]),
        format!("{:.4}", g.object_pose[2]),
        format!("{:.5}", g.object_z),
        g.in_contact.to_string(),
        format!("{:.5}", g.pusher[0]),
        format!("{:.5}", g.pusher[1]),
        format!("{:.5}", g.pusher[2]),
    ];
    for c in chains {
        let p = c.tip(q).position;
        r.extend([format!("{:.5}", p.x), format!("{:.5}", p.y), format!("{:.5}", p.z)]);
    }
    r
}

type Ports = (iceoryx2::node::Node<Ipc>, GroundTruthSubscriber, JointStateSubscriber);
type GroundTruthSubscriber = iceoryx2::port::subscriber::Subscriber<Ipc, GroundTruth, ()>;
type JointStateSubscriber = iceoryx2::port::subscriber::Subscriber<Ipc, JointState, ()>;

fn open(domain: &Domain) -> Result<Ports, String> {
    let node = create_node(domain, "poke_truth_log").map_err(|e| e.to_string())?;
    let gt = ground_truth(&node)
        .map_err(|e| e.to_string())?
        .subscriber_builder()
        .create()
        .map_err(|e| format!("ground truth subscriber: {e:?}"))?;
    let js = joint_state(&node)
        .map_err(|e| e.to_string())?
        .subscriber_builder()
        .create()
        .map_err(|e| format!("joint state subscriber: {e:?}"))?;
    Ok((node, gt, js))
}

impl TruthLog {
    /// Starts the thread writing `path` from the ground truth of `domain`;
    /// the tips through the true kinematics if `true_arm`, else the nominal.
    pub fn start(domain: &Domain, desc: &RobotDescription, true_arm: bool, path: &Path) -> Result<Self, TruthLogError> {
        let chains = (0..desc.tools.len())
            .map(|t| if true_arm { KinematicChain::perturbed(desc, t) } else { KinematicChain::nominal(desc, t) })
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| TruthLogError::Kinematics(e.to_string()))?;
        let werr = |source| TruthLogError::Write { path: path.to_path_buf(), source };
        let mut out = csv::WriterBuilder::new().from_path(path).map_err(werr)?;
        out.write_record(header(chains.len())).map_err(werr)?;
        let stop = Arc::new(AtomicBool::new(false));
        let (s, d, file) = (stop.clone(), domain.clone(), path.to_path_buf());
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || -> Result<(), TruthLogError> {
            let werr = |source| TruthLogError::Write { path: file.clone(), source };
            let (_node, gt, js) = match open(&d) {
                Ok(p) => {
                    let _ = ready_tx.send(Ok(()));
                    p
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                    return Ok(());
                }
            };
            let mut q = poke_kinematics::JointVector::zeros();
            let mut last_contact = 0u32;
            while !s.load(Ordering::Relaxed) {
                let mut any = false;
                while let Ok(Some(j)) = js.receive() {
                    let j = j.payload();
                    for i in 0..(j.n_joints as usize).min(q.len()) {
                        q[i] = j.position[i];
                    }
                }
                while let Ok(Some(g)) = gt.receive() {
                    let g = *g.payload();
                    any = true;
                    if g.tick % DECIMATION != 0 && g.in_contact == last_contact {
                        continue;
                    }
                    last_contact = g.in_contact;
                    out.write_record(row(&g, &chains, &q)).map_err(werr)?;
                }
                if !any {
                    std::thread::sleep(Duration::from_micros(500));
                }
            }
            out.flush().map_err(|e| werr(e.into()))
        });
        match ready_rx.recv_timeout(Duration::from_secs(30)) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(TruthLogError::Ports(e)),
            Err(_) => return Err(TruthLogError::Thread("did not start")),
        }
        Ok(TruthLog { stop, thread: Some(thread) })
    }

    /// Stops the thread and flushes the file.
    pub fn finish(mut self) -> Result<(), TruthLogError> {
        self.stop.store(true, Ordering::Relaxed);
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(TruthLogError::Thread("panicked")),
            None => Ok(()),
        }
    }
}
