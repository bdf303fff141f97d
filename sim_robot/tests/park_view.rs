//! The robot description's `[park]` poses against the simulator's camera:
//! with the arm parked there, the camera must see both markers of an object
//! anywhere in the pokeable region, whole and with a margin (the tracker
//! flags a marker touched by an occluder), and no tip of the hand may stand
//! on the object. Computed from the scene the simulator renders (its camera
//! pose is the sim's secret; this test may read it, the robot may not).

#[allow(dead_code)]
mod common;
use common::*;
use nalgebra::Vector3;
use poke_description::{ObjectDescription, RobotDescription};
use poke_kinematics::{JointVector, KinematicChain, TaskController};
use sim_robot::arm_scene::{build_scene, ArmSceneInput};
use sim_robot::camera::{DiscMarker, SceneView};
use sim_robot::world::SimConfig;

/// The arm after the controller brought `tool`'s tip from the ready pose to
/// `goal` (nominal arm, kinematic model).
fn drive(desc: &RobotDescription, tool: usize, goal: Vector3<f64>) -> JointVector {
    let chain = KinematicChain::nominal(desc, tool).unwrap();
    let mut ctl = TaskController::new(desc, chain.clone()).unwrap();
    let mut q = JointVector::zeros();
    for (i, v) in desc.control.ready.iter().enumerate() {
        q[i] = *v;
    }
    assert!(poke_kinematics::drive_tip(&mut ctl, &chain, &mut q, goal, 20_000) < 1e-3, "the tip did not reach {goal:?}");
    q
}

/// For the arm at `q`: per object position of `objects`, true if at every
/// heading both markers (4 mm wider) are in full view and no tip is within
/// the object's circumradius + 1 cm of its centre.
fn in_view(desc: &RobotDescription, object: &ObjectDescription, q: &JointVector, objects: &[[f64; 2]]) -> Vec<bool> {
    let root = root();
    let sim = SimConfig::load(root.join("config/sim.toml")).unwrap();
    let model = camera_model();
    let chains: Vec<KinematicChain> = (0..desc.tools.len()).map(|i| KinematicChain::nominal(desc, i).unwrap()).collect();
    let tips: Vec<Vector3<f64>> = chains.iter().map(|c| c.tip(q).position).collect();
    objects
        .iter()
        .map(|o| {
            let clear = tips.iter().all(|p| (p.x - o[0]).hypot(p.y - o[1]) >= object.circumradius() + 0.01);
            clear
                && [0.0, 0.8, 1.6, 2.4].iter().all(|&heading| {
                    let mut scene = SceneView::default();
                    let input = ArmSceneInput {
                        table_size: sim.table.size,
                        object,
                        object_pose: [o[0], o[1], heading],
                        object_z: object.height() * 0.5,
                        chains: &chains,
                        tools: &desc.tools,
                        table_marks: Default::default(),
                        q,
                        demonstrator: None,
                    };
                    build_scene(&mut scene, &model, &input);
                    scene.object_markers.iter().all(|d| {
                        let wider = DiscMarker { radius: d.radius + 0.004, ..*d };
                        model.visible_fraction(&scene, &wider) >= 1.0
                    })
                })
        })
        .collect()
}

#[test]
fn hoap3_park_poses_leave_the_whole_pokeable_region_in_view() {
    let root = root();
    let desc = RobotDescription::load(&root.join("robots/hoap3.toml")).unwrap();
    let object = ObjectDescription::load(root.join("objects/small_square.toml")).unwrap();
    let park = desc.park.clone().expect("robots/hoap3.toml has a [park] section");
    // The pokeable region (as `poke explore` has it): the union of the tools'
    // boxes shrunk by the circumradius + 1.5 cm, on a 5 x 4 grid.
    let m = object.circumradius() + 0.015;
    let lo = [-0.21 + m, -0.21 + m];
    let hi = [-0.01 - m, -0.05 - m];
    let mut objects = Vec::new();
    for ix in 0..5 {
        for iy in 0..4 {
            objects.push([lo[0] + (hi[0] - lo[0]) * ix as f64 / 4.0, lo[1] + (hi[1] - lo[1]) * iy as f64 / 3.0]);
        }
    }
    let z = desc.tools[park.tool].reach_max[2];
    let mut report = Vec::new();
    for p in &park.points {
        let q = drive(&desc, park.tool, Vector3::new(p[0], p[1], z));
        let ok = in_view(&desc, &object, &q, &objects);
        report.push((*p, ok.iter().filter(|&&b| b).count()));
        for (o, good) in objects.iter().zip(&ok) {
            assert!(*good, "parked at {p:?}: an object at {o:?} is hidden or touched by a tip");
        }
    }
    // For comparison (printed, not asserted): the robot-side corners of the
    // far stick's box, where a robot without [park] parks that tool.
    let far = &desc.tools[1];
    for c in [[far.reach_min[0], far.reach_max[1]], [far.reach_min[0], far.reach_min[1]]] {
        let q = drive(&desc, 1, Vector3::new(c[0], c[1], z));
        let n = in_view(&desc, &object, &q, &objects).iter().filter(|&&b| b).count();
        report.push((c, n));
    }
    for (p, n) in report {
        println!("{{\"test\":\"park_view\",\"park\":[{:.3},{:.3}],\"objects_in_view\":{n},\"objects\":{}}}", p[0], p[1], objects.len());
    }
}
