//! The process's camera: builds each frame's scene from the physics state and
//! the true arm, and renders it into the shared-memory sample. The scene is
//! fixed-capacity; nothing is allocated per frame.

use poke_description::ObjectDescription;
use rt_control::{JointVector, KinematicChain};
use sim_robot::camera::scene::{Capsule, DiscMarker, ObjectView, SceneView, TableView, OCCLUDER_GREY};
use sim_robot::camera::{CameraModel, Renderer};
use sim_robot::world::TableWorld;
use std::path::Path;

/// Colour of the pusher marker (green); perception's thresholds look for it.
pub const PUSHER_MARKER_RGB: [u8; 3] = [40, 200, 60];
/// Radius of the pusher marker disc, m.
pub const PUSHER_MARKER_RADIUS: f64 = 0.008;
/// Radius of the arm links as occluders, m.
const ARM_RADIUS: f64 = 0.018;
/// Radius of the stick as an occluder, m.
const STICK_RADIUS: f64 = 0.004;

pub struct Camera {
    renderer: Renderer,
    period_ticks: u64,
    scene: SceneView,
}

impl Camera {
    /// Loads the camera model (the simulator's secret) and seeds its noise.
    pub fn load(path: &Path, seed: u64) -> Result<Self, String> {
        let mut model = CameraModel::load(path).map_err(|e| e.to_string())?;
        model.seed = seed;
        let period_ticks = ((1000.0 / model.rate_hz).round() as u64).max(1);
        Ok(Camera { renderer: Renderer::new(model), period_ticks, scene: SceneView::default() })
    }

    /// Ticks between frames.
    pub fn period_ticks(&self) -> u64 {
        self.period_ticks
    }

    /// Bytes of one frame.
    pub fn frame_bytes(&self) -> usize {
        self.renderer.frame_len()
    }

    /// Renders the scene; returns (width, height, stride).
    pub fn render(
        &mut self,
        world: &TableWorld,
        object: &ObjectDescription,
        chains: &[KinematicChain],
        q: &JointVector,
        out: &mut [u8],
    ) -> Result<(u32, u32, u32), String> {
        let table = world.params();
        let pose = world.object_pose();
        let top = world.object_z() + object.height() * 0.5;
        let scene = &mut self.scene;
        scene.table = TableView {
            x: [-table.size[0] * 0.5, table.size[0] * 0.5],
            y: [-table.size[1] * 0.5, table.size[1] * 0.5],
            rgb: TableView::default().rgb,
        };
        let mut view = match scene.object.take() {
            Some(v) => v,
            None => ObjectView {
                vertices: heapless::Vec::new(),
                top_z: 0.0,
                top_rgb: [235, 225, 200],
                side_rgb: [190, 180, 160],
            },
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
        // The pusher marker of the tool nearest the table (the one in use).
        scene.pusher_marker = None;
        let mut lowest = f64::INFINITY;
        for chain in chains {
            let tip = chain.tip(q).position;
            if tip.z < lowest {
                lowest = tip.z;
                let m = chain.marker_position(q);
                scene.pusher_marker =
                    Some(DiscMarker { centre: [m.x, m.y, m.z], radius: PUSHER_MARKER_RADIUS, rgb: PUSHER_MARKER_RGB });
            }
        }
        // The arm and the sticks, which can hide markers from the camera.
        scene.occluders.clear();
        if let Some(chain) = chains.first() {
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
        for chain in chains {
            let points = chain.joint_positions(q);
            let pts = points.as_slice();
            if pts.len() >= 2 {
                let (a, b) = (pts[pts.len() - 2], pts[pts.len() - 1]);
                // The stick's last point is the pusher marker; end the capsule
                // (round cap included) just below the marker's plane so that
                // it does not cover the marker it carries.
                let _ = scene.occluders.push(Capsule {
                    a: [a.x, a.y, a.z],
                    b: [b.x, b.y, b.z - STICK_RADIUS - 0.001],
                    radius: STICK_RADIUS,
                    rgb: OCCLUDER_GREY,
                });
            }
        }
        let info = self.renderer.render(&self.scene, out).map_err(|e| e.to_string())?;
        Ok((info.width, info.height, info.stride))
    }
}
