//! The process's camera: builds each frame's scene from the physics state and
//! the true arm, and renders it into the shared-memory sample. The scene is
//! fixed-capacity; nothing is allocated per frame.

use poke_contract::time::monotonic_ns;
use nalgebra::Vector3;
use poke_description::ObjectDescription;
use rt_control::{JointVector, KinematicChain};
use sim_robot::camera::scene::{Capsule, DiscMarker, ObjectView, SceneView, TableView, OCCLUDER_GREY};
use sim_robot::camera::{CameraModel, Renderer};
use crossbeam::queue::ArrayQueue;
use iceoryx2::prelude::*;
use poke_contract::*;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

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

    /// Renders the scene of `snap`; returns (width, height, stride).
    pub fn render(
        &mut self,
        snap: &CameraSnapshot,
        table_size: [f64; 2],
        object: &ObjectDescription,
        chains: &[KinematicChain],
        out: &mut [u8],
    ) -> Result<(u32, u32, u32), String> {
        let q = &snap.q;
        let pose = snap.object_pose;
        let top = snap.object_z + object.height() * 0.5;
        let scene = &mut self.scene;
        scene.table = TableView {
            x: [-table_size[0] * 0.5, table_size[0] * 0.5],
            y: [-table_size[1] * 0.5, table_size[1] * 0.5],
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
        let model = self.renderer.model();
        let near = 0.05;
        let mut clipped: heapless::Vec<Capsule, { sim_robot::camera::scene::MAX_OCCLUDERS }> = heapless::Vec::new();
        for c in self.scene.occluders.iter() {
            let (za, zb) = (model.world_to_camera(c.a).z, model.world_to_camera(c.b).z);
            if za < near && zb < near {
                continue;
            }
            let mut c = *c;
            if za < near || zb < near {
                let t = (near - za) / (zb - za);
                let p = [c.a[0] + (c.b[0] - c.a[0]) * t, c.a[1] + (c.b[1] - c.a[1]) * t, c.a[2] + (c.b[2] - c.a[2]) * t];
                if za < near {
                    c.a = p;
                } else {
                    c.b = p;
                }
            }
            let _ = clipped.push(c);
        }
        self.scene.occluders = clipped;
        let info = self.renderer.render(&self.scene, out).map_err(|e| e.to_string())?;
        Ok((info.width, info.height, info.stride))
    }
}

/// What the camera needs of one tick: the true arm and the object pose.
#[derive(Debug, Clone, Copy)]
pub struct CameraSnapshot {
    /// Tick of the exposure.
    pub tick: u64,
    /// Robot time of the exposure, ns.
    pub t_ns: u64,
    /// True joint positions.
    pub q: JointVector,
    /// True object pose in `world`.
    pub object_pose: [f64; 3],
    /// Height of the object's centre above the table, m.
    pub object_z: f64,
}

/// Counters the camera thread shares with the servo loop.
#[derive(Default)]
pub struct CameraCounters {
    pub frames: AtomicU64,
    pub render_ns: AtomicU64,
    pub failed: AtomicU64,
}

/// Everything the camera thread owns.
pub struct CameraThread {
    pub camera: Camera,
    pub table_size: [f64; 2],
    pub object: ObjectDescription,
    pub chains: Vec<KinematicChain>,
}

impl CameraThread {
    /// Runs until `stop` is set: takes snapshots from `queue`, renders each
    /// into a shared-memory sample and publishes it. The camera is its own
    /// device: rendering never delays the servo loop.
    pub fn run(
        mut self,
        domain: &Domain,
        queue: &ArrayQueue<CameraSnapshot>,
        counters: &CameraCounters,
        stop: &std::sync::atomic::AtomicBool,
    ) -> Result<(), String> {
        let node = create_node(domain, "sim_robot.camera").map_err(|e| e.to_string())?;
        let publisher = camera_image(&node)
            .map_err(|e| e.to_string())?
            .publisher_builder()
            .initial_max_slice_len(self.camera.frame_bytes())
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| format!("cannot publish {CAMERA_IMAGE}: {e:?}"))?;
        let ready = camera_image_ready(&node)
            .map_err(|e| e.to_string())?
            .notifier_builder()
            .create()
            .map_err(|e| format!("cannot notify {CAMERA_IMAGE_READY}: {e:?}"))?;
        let mut seq = 0u64;
        while !stop.load(Ordering::Relaxed) {
            let Some(snap) = queue.pop() else {
                std::thread::park_timeout(std::time::Duration::from_millis(50));
                continue;
            };
            let len = self.camera.frame_bytes();
            let Ok(sample) = publisher.loan_slice_uninit(len) else {
                counters.failed.fetch_add(1, Ordering::Relaxed);
                continue;
            };
            let mut sample = sample.write_from_fn(|_| 0u8);
            let t0 = monotonic_ns();
            let rendered = self.camera.render(&snap, self.table_size, &self.object, &self.chains, sample.payload_mut());
            counters.render_ns.fetch_add(monotonic_ns() - t0, Ordering::Relaxed);
            match rendered {
                Ok((width, height, stride)) => {
                    *sample.user_header_mut() = FrameHeader {
                        stamp: Stamp { t_ns: snap.t_ns, seq },
                        width,
                        height,
                        stride,
                        format: PixelFormat::Rgb8.code(),
                    };
                    seq += 1;
                    let _ = sample.send();
                    let _ = ready.notify();
                    counters.frames.fetch_add(1, Ordering::Relaxed);
                }
                Err(e) => {
                    if counters.failed.fetch_add(1, Ordering::Relaxed) < 10 {
                        eprintln!("sim_robot: camera render failed: {e}");
                    }
                }
            }
        }
        Ok(())
    }
}
