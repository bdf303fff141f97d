//! Hand-built scenes for the end-to-end tests: a square object with two
//! markers, the pusher with its marker and stick, and the simulator camera.

use super::sim_camera::{Capsule, CameraModel, DiscMarker, ObjectView, Renderer, SceneView, OCCLUDER_GREY};
use crate::{ObjectMarkers, PerceptionConfig};
use poke_contract::FrameHeader;

pub const CAMERA_TOML: &str = include_str!("../../../config/camera.toml");
pub const PERCEPTION_TOML: &str = include_str!("../../../config/perception.toml");

pub const RED: [u8; 3] = [200, 40, 40];
pub const BLUE: [u8; 3] = [40, 70, 200];
pub const GREEN: [u8; 3] = [40, 200, 60];
pub const OBJECT_TOP: [u8; 3] = [215, 200, 160];
pub const OBJECT_SIDE: [u8; 3] = [150, 140, 112];

/// The test square: 9 cm side, 3 cm tall, markers 5 cm apart on its x axis.
pub struct Square {
    pub side: f64,
    pub height: f64,
    pub markers: ObjectMarkers,
}

pub fn square() -> Square {
    Square {
        side: 0.09,
        height: 0.03,
        markers: ObjectMarkers { a: [-0.025, 0.0], b: [0.025, 0.0], radius: 0.009, height: 0.03 },
    }
}

/// Pusher geometry: the marker sits `PUSHER_LENGTH` above the tip.
pub const PUSHER_LENGTH: f64 = 0.045;
pub const PUSHER_RADIUS: f64 = 0.006;
pub const PUSHER_MARKER_RADIUS: f64 = 0.009;

pub fn camera() -> CameraModel {
    CameraModel::from_toml_str(CAMERA_TOML).unwrap()
}

pub fn renderer() -> Renderer {
    Renderer::new(camera())
}

pub fn perception_config() -> PerceptionConfig {
    PerceptionConfig::from_toml_str(PERCEPTION_TOML).unwrap()
}

pub fn header() -> FrameHeader {
    FrameHeader { width: 640, height: 480, stride: 1920, format: 0, ..FrameHeader::default() }
}

fn rot(th: f64, p: [f64; 2]) -> [f64; 2] {
    let (s, c) = th.sin_cos();
    [c * p[0] - s * p[1], s * p[0] + c * p[1]]
}

/// World position (x, y) of an object-frame point at a pose.
pub fn to_world(pose: [f64; 3], p: [f64; 2]) -> [f64; 2] {
    let r = rot(pose[2], p);
    [pose[0] + r[0], pose[1] + r[1]]
}

/// Adds the square object at `pose` (x, y, heading) to the scene.
pub fn add_square(scene: &mut SceneView, sq: &Square, pose: [f64; 3]) {
    let h = sq.side / 2.0;
    let mut vertices = heapless::Vec::new();
    for c in [[-h, -h], [h, -h], [h, h], [-h, h]] {
        let _ = vertices.push(to_world(pose, c));
    }
    scene.object = Some(ObjectView { vertices, top_z: sq.height, top_rgb: OBJECT_TOP, side_rgb: OBJECT_SIDE });
    scene.object_markers.clear();
    for (p, rgb) in [(sq.markers.a, RED), (sq.markers.b, BLUE)] {
        let w = to_world(pose, p);
        let _ = scene.object_markers.push(DiscMarker { centre: [w[0], w[1], sq.height], radius: sq.markers.radius, rgb });
    }
}

/// Adds the pusher (tip at `tip`) with its marker and the stick towards the robot.
pub fn add_pusher(scene: &mut SceneView, tip: [f64; 3]) -> [f64; 3] {
    let marker = [tip[0], tip[1], tip[2] + PUSHER_LENGTH];
    let _ = scene.pusher_markers.push(DiscMarker { centre: marker, radius: PUSHER_MARKER_RADIUS, rgb: GREEN });
    let _ = scene.occluders.push(Capsule {
        a: [tip[0], tip[1], tip[2] + PUSHER_RADIUS],
        b: [tip[0], tip[1], marker[2] - PUSHER_RADIUS],
        radius: PUSHER_RADIUS,
        rgb: OCCLUDER_GREY,
    });
    // The stick leaves the pusher's side 1.5 cm below the marker, towards the
    // robot's hand (behind-right, up).
    let a = [tip[0] - 0.004, tip[1], marker[2] - 0.015];
    let d: [f64; 3] = [-0.75, -0.25, 0.6];
    let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let len = 0.14;
    let b = [a[0] + len * d[0] / n, a[1] + len * d[1] / n, a[2] + len * d[2] / n];
    let _ = scene.occluders.push(Capsule { a, b, radius: 0.004, rgb: OCCLUDER_GREY });
    // The hand: a short thick capsule at the stick's end.
    let _ = scene.occluders.push(Capsule { a: b, b: [b[0] - 0.04, b[1] - 0.01, b[2] + 0.02], radius: 0.015, rgb: OCCLUDER_GREY });
    marker
}

/// The deterministic generator of the test poses and noise.
pub use poke_testkit::SplitMix64;
