//! [`companion_tip_map`]: where the other tools' tips are while one tool
//! works, from the nominal kinematics and the task controller itself.
//!
//! The map is made the way the arm gets there: the controller (the same
//! control law rt_control runs) drives the active tool's tip from the ready
//! pose over a serpentine through the grid points of the tool's reach box,
//! at the pushing height with the pusher axis vertical, on a kinematic model
//! of the nominal arm (joint velocities integrated at 1 kHz). At each point
//! it records the other tool's tip. A 5-DOF arm with a 3-D position and a
//! 2-D axis task has no redundancy left, so the configuration (hence the
//! companion tip) at a point does not depend on the way there.

use crate::{ChainError, JointVector, KinematicChain, TaskController, TaskTarget};
use nalgebra::Vector3;
use poke_description::{RobotDescription, TipMap};

/// Why [`companion_tip_map`] failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CompanionMapError {
    /// A tool index is out of range or both are the same.
    #[error("companion tip map: tools (active {active}, other {other}) must be two different indices in 0..{tools}")]
    Tools {
        /// The active tool.
        active: usize,
        /// The other tool.
        other: usize,
        /// Tools of the robot.
        tools: usize,
    },
    /// A grid size below 2.
    #[error("companion tip map: grid n = {n:?}: must be >= 2 on both axes")]
    Grid {
        /// The requested points per axis.
        n: [usize; 2],
    },
    /// The kinematic chain could not be built.
    #[error("companion tip map: {0}")]
    Chain(ChainError),
    /// The task controller could not be built for the chain.
    #[error("companion tip map: {0}")]
    Controller(crate::ControllerError),
    /// The tabulated map is inconsistent (e.g. an empty reach box).
    #[error("companion tip map: {0}")]
    Map(poke_description::TipMapError),
    /// The controller did not bring the tip to a grid point.
    #[error(
        "companion tip map: the tip did not reach grid point {point:?} (error {:.1} mm > 1 mm): is it in the tool's reach box?",
        .error * 1e3
    )]
    NotReached {
        /// The grid point (x, y, z), m.
        point: [f64; 3],
        /// The remaining tip error, m.
        error: f64,
    },
}

/// Control period of the kinematic model, s.
const DT: f64 = 1e-3;
/// Tip speed between grid points, m/s.
const SPEED: f64 = 0.05;
/// Largest tip error at a grid point, m.
const TOLERANCE: f64 = 1e-3;

/// Drives the tip of `chain` from `q` to `goal` with `ctl` on a kinematic
/// model (joint velocities integrated every 1 ms, tip speed up to 5 cm/s,
/// pusher axis vertical), for at most `max_ticks`; returns the tip error
/// left, m. `q` ends where the arm stopped.
pub fn drive_tip(ctl: &mut TaskController, chain: &KinematicChain, q: &mut JointVector, goal: Vector3<f64>, max_ticks: usize) -> f64 {
    let mut error = (goal - chain.tip(q).position).norm();
    for _ in 0..max_ticks {
        let p = chain.tip(q).position;
        let d = goal - p;
        error = d.norm();
        if error < 1e-5 {
            break;
        }
        let v = d * (SPEED.min(error * 20.0) / error);
        let out = ctl.update(q, &TaskTarget { position: p + v * DT, velocity: v, axis: Vector3::z() }, DT);
        *q += out.qdot * DT;
    }
    error
}

/// The tip of tool `other` over the reach box of tool `active` (see the
/// module docs), on an `n[0]` × `n[1]` grid at the pushing height.
pub fn companion_tip_map(desc: &RobotDescription, active: usize, other: usize, n: [usize; 2]) -> Result<TipMap, CompanionMapError> {
    let tools = desc.tools.len();
    if active >= tools || other >= tools || active == other {
        return Err(CompanionMapError::Tools { active, other, tools });
    }
    if n[0] < 2 || n[1] < 2 {
        return Err(CompanionMapError::Grid { n });
    }
    let chain = KinematicChain::nominal(desc, active).map_err(CompanionMapError::Chain)?;
    let companion = KinematicChain::nominal(desc, other).map_err(CompanionMapError::Chain)?;
    let mut ctl = TaskController::new(desc, chain.clone()).map_err(CompanionMapError::Controller)?;
    let mut q = JointVector::zeros();
    for (i, v) in desc.control.ready.iter().enumerate().take(q.len()) {
        q[i] = *v;
    }
    let t = &desc.tools[active];
    let (min, max) = ([t.reach_min[0], t.reach_min[1]], [t.reach_max[0], t.reach_max[1]]);
    let z = desc.control.pushing_height.clamp(t.reach_min[2], t.reach_max[2]);
    let mut offsets = vec![[0.0; 3]; n[0] * n[1]];
    for iy in 0..n[1] {
        for step in 0..n[0] {
            // Serpentine: every leg is one grid cell long.
            let ix = if iy % 2 == 0 { step } else { n[0] - 1 - step };
            let goal = Vector3::new(
                min[0] + (max[0] - min[0]) * ix as f64 / (n[0] - 1) as f64,
                min[1] + (max[1] - min[1]) * iy as f64 / (n[1] - 1) as f64,
                z,
            );
            let error = drive_tip(&mut ctl, &chain, &mut q, goal, 20_000);
            if error > TOLERANCE {
                return Err(CompanionMapError::NotReached { point: [goal.x, goal.y, goal.z], error });
            }
            let c = companion.tip(&q).position - chain.tip(&q).position;
            offsets[iy * n[0] + ix] = [c.x, c.y, c.z];
        }
    }
    TipMap::new(other, min, max, n, offsets).map_err(CompanionMapError::Map)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::hoap3;

    #[test]
    fn hoap3_far_stick_tip_while_the_near_stick_works() {
        let desc = hoap3();
        let map = companion_tip_map(&desc, 0, 1, [5, 5]).unwrap();
        // Independently: move the near tip to a point between grid points
        // with the controller and compare its far tip with the map's.
        let chain = KinematicChain::nominal(&desc, 0).unwrap();
        let far = KinematicChain::nominal(&desc, 1).unwrap();
        let mut ctl = TaskController::new(&desc, chain.clone()).unwrap();
        let mut q = JointVector::zeros();
        for (i, v) in desc.control.ready.iter().enumerate() {
            q[i] = *v;
        }
        let goal = Vector3::new(-0.147, -0.093, desc.control.pushing_height);
        assert!(drive_tip(&mut ctl, &chain, &mut q, goal, 10_000) < 1e-4);
        let truth = far.tip(&q).position - goal;
        let o = map.offset([goal.x, goal.y]);
        let e = ((o[0] - truth.x).powi(2) + (o[1] - truth.y).powi(2)).sqrt();
        // The sticks are 10 cm apart along the forearm, at the same height.
        assert!((truth.xy().norm() - 0.10).abs() < 0.01, "far tip {:.3} m away", truth.xy().norm());
        assert!(truth.z.abs() < 0.003, "far tip {:.1} mm higher", truth.z * 1e3);
        assert!(e < 2e-3, "map offset {o:?} vs {truth:?}: {:.1} mm", e * 1e3);
    }

    #[test]
    fn bad_tool_indices_and_grids_are_refused() {
        let desc = hoap3();
        assert!(matches!(companion_tip_map(&desc, 0, 0, [3, 3]), Err(CompanionMapError::Tools { .. })));
        assert!(matches!(companion_tip_map(&desc, 0, 2, [3, 3]), Err(CompanionMapError::Tools { .. })));
        assert!(matches!(companion_tip_map(&desc, 0, 1, [1, 3]), Err(CompanionMapError::Grid { .. })));
    }
}
