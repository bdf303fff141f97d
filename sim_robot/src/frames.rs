//! The process's camera: builds each frame's scene from the physics state and
//! the true arm, and renders it into the shared-memory sample. The scene is
//! fixed-capacity; nothing is allocated per frame.

use poke_runtime::time::monotonic_ns;
use poke_description::ObjectDescription;
use poke_kinematics::{JointVector, KinematicChain};
use sim_robot::arm_scene::{build_scene, ArmSceneInput, DemonstratorView};
use sim_robot::camera::scene::SceneView;
use sim_robot::camera::{CameraModel, Renderer};
use crossbeam::queue::ArrayQueue;
use iceoryx2::prelude::*;
use poke_contract::*;
use anyhow::Context as _;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

pub struct Camera {
    renderer: Renderer,
    period_ticks: u64,
    scene: SceneView,
}

impl Camera {
    /// Loads the camera model (the simulator's secret) and seeds its noise.
    /// A lockstep camera renders each frame on every core of the machine
    /// (robot time waits for the frames); a realtime camera on one thread,
    /// beside the servo loop. The frames are the same either way.
    pub fn load(path: &Path, seed: u64, lockstep: bool) -> anyhow::Result<Self> {
        let mut model = CameraModel::load(path)?;
        model.seed = seed;
        let period_ticks = ((1000.0 / model.rate_hz).round() as u64).max(1);
        let threads = if lockstep { std::thread::available_parallelism().map_or(1, |n| n.get()) } else { 1 };
        Ok(Camera { renderer: Renderer::with_threads(model, threads), period_ticks, scene: SceneView::default() })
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
        tools: &[poke_description::Tool],
        table_marks: sim_robot::camera::TableMarks,
        demonstrator: Option<DemonstratorView>,
        out: &mut [u8],
    ) -> Result<(u32, u32, u32), sim_robot::camera::RenderError> {
        let input = ArmSceneInput {
            table_size,
            object,
            object_pose: snap.object_pose,
            object_z: snap.object_z,
            chains,
            tools,
            table_marks,
            q: &snap.q,
            demonstrator: match (demonstrator, snap.demonstrator) {
                (Some(d), Some(xy)) => Some(DemonstratorView { xy, ..d }),
                _ => None,
            },
        };
        build_scene(&mut self.scene, self.renderer.model(), &input);
        let info = self.renderer.render(&self.scene, out)?;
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
    /// Where the demonstrator's stick stands, while it is on the table.
    pub demonstrator: Option<[f64; 2]>,
}

/// Counters the camera thread shares with the servo loop.
#[derive(Default)]
pub struct CameraCounters {
    pub frames: AtomicU64,
    pub render_ns: AtomicU64,
    pub failed: AtomicU64,
}

/// Lockstep delivery, shared by the servo loop and the camera thread: a
/// rendered frame is held until robot time reaches its delivery tick (its
/// exposure tick + one frame period), so perception gets it at the same tick
/// in every run (CONTRACT.md, "Timing modes").
pub struct Delivery {
    /// Deliver held frames exposed at or before this tick (`u64::MAX`:
    /// realtime, deliver at once).
    pub release_exposed_by: AtomicU64,
    /// Exposure tick + 1 of the newest frame delivered or dropped (0: none yet).
    pub done_through: AtomicU64,
    /// Sequence number of that frame, if delivered to a subscriber; `u64::MAX`
    /// if it reached none or was not rendered.
    pub delivered_seq: AtomicU64,
}

impl Delivery {
    /// Delivery for lockstep (`true`: hold frames) or realtime.
    pub fn new(lockstep: bool) -> Self {
        Delivery {
            release_exposed_by: AtomicU64::new(if lockstep { 0 } else { u64::MAX }),
            done_through: AtomicU64::new(0),
            delivered_seq: AtomicU64::new(u64::MAX),
        }
    }
}

/// Everything the camera thread owns.
pub struct CameraThread {
    pub camera: Camera,
    pub table_size: [f64; 2],
    pub object: ObjectDescription,
    pub chains: Vec<KinematicChain>,
    /// The tools, in the order of `chains`.
    pub tools: Vec<poke_description::Tool>,
    /// The table's reference marks.
    pub table_marks: sim_robot::camera::TableMarks,
    /// The demonstrator's stick and marker (its position comes with each snapshot).
    pub demonstrator: Option<DemonstratorView>,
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
        delivery: &Delivery,
        servo: &std::thread::Thread,
        stop: &std::sync::atomic::AtomicBool,
    ) -> anyhow::Result<()> {
        let node = create_node(domain, "sim_robot.camera")?;
        let publisher = camera_image(&node)?
            .publisher_builder()
            .initial_max_slice_len(self.camera.frame_bytes())
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .with_context(|| format!("cannot publish {CAMERA_IMAGE}"))?;
        let ready = camera_image_ready(&node)?
            .notifier_builder()
            .create()
            .with_context(|| format!("cannot notify {CAMERA_IMAGE_READY}"))?;
        let mut seq = 0u64;
        while !stop.load(Ordering::Relaxed) {
            let Some(snap) = queue.pop() else {
                std::thread::park_timeout(std::time::Duration::from_millis(50));
                continue;
            };
            let len = self.camera.frame_bytes();
            // Lockstep: a frame waits for its delivery tick.
            let hold = || {
                while delivery.release_exposed_by.load(Ordering::SeqCst) < snap.tick && !stop.load(Ordering::Relaxed) {
                    std::thread::park_timeout(std::time::Duration::from_millis(50));
                }
            };
            // Every snapshot taken ends, at its delivery tick, as delivered
            // or dropped: the servo loop waits for it then, and reads the
            // record before it releases the next one.
            let finish = |seq: u64| {
                delivery.delivered_seq.store(seq, Ordering::SeqCst);
                delivery.done_through.store(snap.tick + 1, Ordering::SeqCst);
                servo.unpark();
            };
            let Ok(sample) = publisher.loan_slice_uninit(len) else {
                counters.failed.fetch_add(1, Ordering::Relaxed);
                hold();
                finish(u64::MAX);
                continue;
            };
            let mut sample = sample.write_from_fn(|_| 0u8);
            let t0 = monotonic_ns();
            let rendered = self.camera.render(
                &snap,
                self.table_size,
                &self.object,
                &self.chains,
                &self.tools,
                self.table_marks,
                self.demonstrator,
                sample.payload_mut(),
            );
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
                    hold();
                    let frame_seq = seq;
                    seq += 1;
                    let reached = sample.send().unwrap_or(0);
                    let _ = ready.notify();
                    counters.frames.fetch_add(1, Ordering::Relaxed);
                    finish(if reached > 0 { frame_seq } else { u64::MAX });
                }
                Err(e) => {
                    if counters.failed.fetch_add(1, Ordering::Relaxed) < 10 {
                        eprintln!("sim_robot: camera render failed: {e}");
                    }
                    hold();
                    finish(u64::MAX);
                }
            }
        }
        Ok(())
    }
}
