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
use poke_kinematics::KinematicChain;
use std::io::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Ticks between rows (1 kHz ticks).
const DECIMATION: u64 = 10;

/// The running logger; [`TruthLog::finish`] stops it and flushes the file.
pub(crate) struct TruthLog {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<Result<(), String>>>,
}

impl TruthLog {
    pub(crate) fn start(domain: &Domain, desc: &RobotDescription, true_arm: bool, path: &Path) -> Result<Self, String> {
        let chains = (0..desc.tools.len())
            .map(|t| if true_arm { KinematicChain::perturbed(desc, t) } else { KinematicChain::nominal(desc, t) })
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| e.to_string())?;
        let file = std::fs::File::create(path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
        let mut out = std::io::BufWriter::new(file);
        let mut header = String::from("t_s,x,y,heading,z,in_contact,gt_tip0_x,gt_tip0_y,gt_tip0_z");
        for t in 0..chains.len() {
            header += &format!(",tip{t}_x,tip{t}_y,tip{t}_z");
        }
        writeln!(out, "{header}").map_err(|e| e.to_string())?;
        let stop = Arc::new(AtomicBool::new(false));
        let (s, d) = (stop.clone(), domain.clone());
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || -> Result<(), String> {
            let open = || -> Result<_, String> {
                let node = create_node(&d, "poke_truth_log").map_err(|e| e.to_string())?;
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
            };
            let (_node, gt, js) = match open() {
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
                    let mut row = format!(
                        "{:.4},{:.5},{:.5},{:.4},{:.5},{},{:.5},{:.5},{:.5}",
                        g.stamp.t_ns as f64 * 1e-9,
                        g.object_pose[0],
                        g.object_pose[1],
                        g.object_pose[2],
                        g.object_z,
                        g.in_contact,
                        g.pusher[0],
                        g.pusher[1],
                        g.pusher[2]
                    );
                    for c in &chains {
                        let p = c.tip(&q).position;
                        row += &format!(",{:.5},{:.5},{:.5}", p.x, p.y, p.z);
                    }
                    writeln!(out, "{row}").map_err(|e| e.to_string())?;
                }
                if !any {
                    std::thread::sleep(Duration::from_micros(500));
                }
            }
            out.flush().map_err(|e| e.to_string())
        });
        match ready_rx.recv_timeout(Duration::from_secs(30)) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(format!("truth log thread: {e}")),
            Err(_) => return Err("truth log thread did not start".into()),
        }
        Ok(TruthLog { stop, thread: Some(thread) })
    }

    pub(crate) fn finish(mut self) -> Result<(), String> {
        self.stop.store(true, Ordering::Relaxed);
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err("truth log thread panicked".into()),
            None => Ok(()),
        }
    }
}
