//! Helpers shared by the unit tests of this crate and of the crates above it
//! (feature `test-support`): the robot files, the project's deterministic
//! random generator, random and ready configurations, a controller for a tool.

use crate::kinematic_chain::{JointVector, KinematicChain};
use crate::task_controller::TaskController;
use poke_description::RobotDescription;
use std::path::Path;

pub use poke_numeric::SplitMix64;

/// Loads `robots/<name>.toml` of the workspace.
pub fn robot(name: &str) -> RobotDescription {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("robots")
        .join(format!("{name}.toml"));
    RobotDescription::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// The Hoap-3 description.
pub fn hoap3() -> RobotDescription {
    robot("hoap3")
}

/// The PA-10 description.
pub fn pa10() -> RobotDescription {
    robot("pa10")
}

/// The ready configuration as a joint vector.
pub fn ready_q(desc: &RobotDescription) -> JointVector {
    let mut q = JointVector::zeros();
    for (i, r) in desc.control.ready.iter().enumerate() {
        q[i] = *r;
    }
    q
}

/// A random configuration inside the joint limits.
pub fn random_q(desc: &RobotDescription, rng: &mut SplitMix64) -> JointVector {
    let mut q = JointVector::zeros();
    for (i, j) in desc.joints.iter().enumerate() {
        q[i] = rng.uniform(j.min, j.max);
    }
    q
}

/// The nominal chain and a controller for tool `tool`.
pub fn controller(desc: &RobotDescription, tool: usize) -> (KinematicChain, TaskController) {
    let chain = KinematicChain::nominal(desc, tool).unwrap();
    (chain, TaskController::new(desc, chain).unwrap())
}
