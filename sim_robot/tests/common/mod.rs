//! Realistic camera scenes for the renderer's benchmark and equivalence test:
//! the arm of a robot description driven by its task controller over its
//! tool's reachable box, the scene built exactly as the simulator's camera
//! thread builds it ([`sim_robot::arm_scene::build_scene`]).

use nalgebra::Vector3;
use poke_description::{ObjectDescription, RobotDescription};
use poke_kinematics::{JointVector, KinematicChain, TaskController, TaskTarget};
use sim_robot::arm_scene::{build_scene, ArmSceneInput};
use sim_robot::camera::{CameraModel, SceneView};
use sim_robot::world::SimConfig;
use std::path::PathBuf;

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The simulator's camera model (config/camera.toml).
pub fn camera_model() -> CameraModel {
    CameraModel::load(root().join("config/camera.toml")).expect("config/camera.toml loads")
}

/// Scenes of one camera frame every 33 ms while the first tool's tip tours
/// `n_targets` points of its reachable box (pushing height and higher), at
/// 0.15 m/s, from the ready pose. `robot` is a file name in robots/.
pub fn arm_scenes(robot: &str, model: &CameraModel, n_targets: usize) -> Vec<SceneView> {
    let root = root();
    let desc = RobotDescription::load(&root.join("robots").join(robot)).expect("robot loads");
    let object = ObjectDescription::load(root.join("objects/square.toml")).expect("object loads");
    let sim = SimConfig::load(root.join("config/sim.toml")).expect("sim config loads");
    let nominal = KinematicChain::nominal(&desc, 0).expect("chain");
    let chains: Vec<KinematicChain> = (0..desc.tools.len())
        .map(|i| if desc.sim_error.enabled { KinematicChain::perturbed(&desc, i) } else { KinematicChain::nominal(&desc, i) })
        .collect::<Result<_, _>>()
        .expect("chains");
    let mut ctl = TaskController::new(&desc, nominal).expect("controller");
    let mut q = JointVector::zeros();
    for (i, v) in desc.control.ready.iter().enumerate() {
        q[i] = *v;
    }
    let t = &desc.tools[0];
    let (lo, hi) = (t.reach_min, t.reach_max);
    let object_pose = [(lo[0] + hi[0]) * 0.5, (lo[1] + hi[1]) * 0.5, 0.3];
    let object_z = object.height() * 0.5;
    // Targets: a fixed pseudo-random walk over the box.
    let z_push = desc.control.pushing_height.max(lo[2]);
    let fr = [0.1, 0.9, 0.5, 0.2, 0.8, 0.35, 0.65, 0.05, 0.95, 0.5];
    let mut targets = Vec::new();
    for k in 0..n_targets {
        let (a, b, c) = (fr[k % fr.len()], fr[(k * 3 + 1) % fr.len()], fr[(k * 7 + 2) % fr.len()]);
        let z = if k % 3 == 2 { z_push + c * (hi[2] - z_push) } else { z_push };
        targets.push(Vector3::new(lo[0] + a * (hi[0] - lo[0]), lo[1] + b * (hi[1] - lo[1]), z));
    }
    let dt = 1e-3;
    let speed = 0.15;
    let mut scenes = Vec::new();
    let mut tick = 0u64;
    let mut p = nominal.tip(&q).position;
    for goal in targets {
        let len = (goal - p).norm();
        let steps = ((len / speed) / dt).ceil() as usize + 300;
        let v = if len > 1e-9 { (goal - p) * (speed / len) } else { Vector3::zeros() };
        let start = p;
        for s in 0..steps {
            let along = (s as f64 * dt * speed).min(len);
            let moving = along < len;
            let target = TaskTarget {
                position: if len > 1e-9 { start + (goal - start) * (along / len) } else { goal },
                velocity: if moving { v } else { Vector3::zeros() },
                axis: Vector3::z(),
            };
            let out = ctl.update(&q, &target, dt);
            q += out.qdot * dt;
            if tick.is_multiple_of(33) {
                let mut scene = SceneView::default();
                let input = ArmSceneInput {
                    table_size: sim.table.size,
                    object: &object,
                    object_pose,
                    object_z,
                    chains: &chains,
                    tools: &desc.tools,
                    table_marks: Default::default(),
                    q: &q,
                    demonstrator: None,
                };
                build_scene(&mut scene, model, &input);
                scenes.push(scene);
            }
            tick += 1;
        }
        p = goal;
    }
    scenes
}
