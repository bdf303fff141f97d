//! The camera's view of the simulated robot: builds each frame's
//! [`SceneView`] from the object's pose and the true arm (link capsules,
//! L-shaped sticks, pusher marker) and the demonstrator's stick, clipped at
//! the camera's near plane.
//! Fixed-capacity: nothing is allocated per frame.

use crate::camera::scene::{Capsule, DiscMarker, ObjectView, SceneView, TableView, MAX_OCCLUDERS, OCCLUDER_GREY};
use crate::camera::CameraModel;
use nalgebra::Vector3;
use poke_description::{ObjectDescription, Tool};
use poke_kinematics::{JointVector, KinematicChain};

/// Radius of the arm links as occluders, m.
pub const ARM_RADIUS: f64 = 0.018;
/// Radius of the stick as an occluder, m.
pub const STICK_RADIUS: f64 = 0.004;
/// Distance in front of the camera centre at which occluders are clipped, m.
pub const NEAR_PLANE: f64 = 0.05;

/// The demonstrator's stick as the camera sees it: a vertical grey stick
/// standing on the table with a disc marker on its top.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DemonstratorView {
    /// Where the stick stands, `world` x, y, m.
    pub xy: [f64; 2],
    /// Height of its lower end above the table, m.
    pub tip_z: f64,
    /// Stick radius, m.
    pub stick_radius: f64,
    /// Height of the marker (the stick's top) above the table, m.
    pub marker_height: f64,
    /// Marker disc radius, m.
    pub marker_radius: f64,
    /// Marker colour, RGB.
    pub marker_rgb: [u8; 3],
}

/// What one frame's scene is built from.
#[derive(Debug, Clone, Copy)]
pub struct ArmSceneInput<'a> {
    /// Table size (x, y), m; the table is centred on the `world` origin.
    pub table_size: [f64; 2],
    /// The object on the table.
    pub object: &'a ObjectDescription,
    /// Object pose in `world`: x, y (m), heading (rad).
    pub object_pose: [f64; 3],
    /// Height of the object's centre above the table, m.
    pub object_z: f64,
    /// The true arm, one chain per tool (the first one's links are drawn).
    pub chains: &'a [KinematicChain],
    /// The tools, in the order of `chains` (each one's marker size and colour).
    pub tools: &'a [Tool],
    /// The table's reference marks.
    pub table_marks: crate::camera::TableMarks,
    /// True joint positions.
    pub q: &'a JointVector,
    /// The demonstrator's stick, while it is on the table.
    pub demonstrator: Option<DemonstratorView>,
}

/// Rebuilds `scene` (reusing its storage) for `input` as the camera `model` sees it.
pub fn build_scene(scene: &mut SceneView, model: &CameraModel, input: &ArmSceneInput) {
    let q = input.q;
    let object = input.object;
    let pose = input.object_pose;
    let top = input.object_z + object.height() * 0.5;
    let table_size = input.table_size;
    scene.table = TableView {
        x: [-table_size[0] * 0.5, table_size[0] * 0.5],
        y: [-table_size[1] * 0.5, table_size[1] * 0.5],
        rgb: TableView::default().rgb,
        marks: input.table_marks,
    };
    let mut view = match scene.object.take() {
        Some(v) => v,
        None => ObjectView { vertices: heapless::Vec::new(), top_z: 0.0, top_rgb: [235, 225, 200], side_rgb: [190, 180, 160] },
    };
    view.vertices.clear();
    for v in object.vertices() {
        let _ = view.vertices.push(ObjectDescription::to_world(pose, *v));
    }
    view.top_z = top;
    scene.object = Some(view);
    scene.object_markers.clear();
    for m in object.markers() {
        let p = ObjectDescription::to_world(pose, m.position);
        let _ = scene.object_markers.push(DiscMarker { centre: [p[0], p[1], top + 1e-4], radius: m.radius, rgb: m.colour });
    }
    // Every tool's pusher marker, in its own colour: the camera sees all
    // sticks on the hand, in use or not.
    scene.pusher_markers.clear();
    for (chain, tool) in input.chains.iter().zip(input.tools) {
        let m = chain.marker_position(q);
        let _ = scene.pusher_markers.push(DiscMarker { centre: [m.x, m.y, m.z], radius: tool.marker_radius, rgb: tool.marker_rgb });
    }
    // The arm and the sticks, which can hide markers from the camera.
    scene.occluders.clear();
    // The demonstrator's stick first (it must never be dropped for lack of
    // room), ending its radius below its marker so the marker shows.
    scene.demonstrator_marker = None;
    if let Some(d) = input.demonstrator {
        let [x, y] = d.xy;
        scene.demonstrator_marker =
            Some(DiscMarker { centre: [x, y, d.marker_height], radius: d.marker_radius, rgb: d.marker_rgb });
        let (za, zb) = (d.tip_z + d.stick_radius, d.marker_height - d.stick_radius);
        if zb > za {
            let _ = scene.occluders.push(Capsule { a: [x, y, za], b: [x, y, zb], radius: d.stick_radius, rgb: OCCLUDER_GREY });
        }
    }
    if let Some(chain) = input.chains.first() {
        let points = chain.joint_positions(q);
        let pts = points.as_slice();
        // Links of the arm: all but the first segment (body centre to
        // shoulder: the torso, at the image's lower edge, away from the
        // table) and the last (the stick, drawn per tool below).
        for w in pts.windows(2).take(pts.len().saturating_sub(2)).skip(1) {
            if (w[1] - w[0]).norm() > 1e-3 {
                let _ = scene.occluders.push(Capsule {
                    a: [w[0].x, w[0].y, w[0].z],
                    b: [w[1].x, w[1].y, w[1].z],
                    radius: ARM_RADIUS,
                    rgb: OCCLUDER_GREY,
                });
            }
        }
    }
    for chain in input.chains {
        // The stick leaves the hand along the flange axis, then turns
        // to hold the pusher cylinder 12 mm below the marker on its top:
        // drawn as two capsules, so the stick never covers that marker.
        let flange = chain.flange(q);
        let hand = flange.translation.vector;
        let along = flange.rotation * Vector3::z();
        let tip = chain.tip(q);
        let attach = chain.marker_position(q) - tip.axis * 0.012;
        let elbow = hand + along * (attach - hand).dot(&along);
        for (a, b) in [(hand, elbow), (elbow, attach)] {
            if (b - a).norm() > 1e-3 {
                let _ = scene.occluders.push(Capsule {
                    a: [a.x, a.y, a.z],
                    b: [b.x, b.y, b.z],
                    radius: STICK_RADIUS,
                    rgb: OCCLUDER_GREY,
                });
            }
        }
    }
    // Clip occluders to the part in front of the camera: what lies
    // behind it is not seen, and an unbounded capsule makes the renderer
    // trace the whole image (the PA-10's arm passes beside the head camera).
    let mut clipped: heapless::Vec<Capsule, MAX_OCCLUDERS> = heapless::Vec::new();
    for c in scene.occluders.iter() {
        let (za, zb) = (model.world_to_camera(c.a).z, model.world_to_camera(c.b).z);
        if za < NEAR_PLANE && zb < NEAR_PLANE {
            continue;
        }
        let mut c = *c;
        if za < NEAR_PLANE || zb < NEAR_PLANE {
            let t = (NEAR_PLANE - za) / (zb - za);
            let p = [c.a[0] + (c.b[0] - c.a[0]) * t, c.a[1] + (c.b[1] - c.a[1]) * t, c.a[2] + (c.b[2] - c.a[2]) * t];
            if za < NEAR_PLANE {
                c.a = p;
            } else {
                c.b = p;
            }
        }
        let _ = clipped.push(c);
    }
    scene.occluders = clipped;
}
