//! Every message type of the contract.
//!
//! All types are `#[repr(C)]`, `Copy` and self-contained (no pointers), so they
//! travel through iceoryx2 shared memory without serialization. Enumerations are
//! carried as `u32` codes, never as Rust enums: a peer (a hardware bridge, a
//! newer build) may write any value, and decoding a code is a checked
//! operation (`…::from_code`) instead of undefined behaviour.

use crate::{MAX_JOINTS, MAX_WAYPOINTS};
use iceoryx2::prelude::ZeroCopySend;

/// Robot time and sequence number, at the start of every message.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("poke.v1.Stamp")]
pub struct Stamp {
    /// Robot time in ns: `CLOCK_MONOTONIC` in realtime mode, simulated time
    /// (tick × 1 ms) in lockstep mode.
    pub t_ns: u64,
    /// Per-publisher sequence number, starting at 0, +1 per message.
    pub seq: u64,
}

macro_rules! code_enum {
    ($(#[$m:meta])* $name:ident { $($(#[$vm:meta])* $v:ident = $c:expr),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name { $($(#[$vm])* $v = $c),+ }
        impl $name {
            /// The wire code of this value.
            pub const fn code(self) -> u32 { self as u32 }
            /// Decodes a wire code; `None` for a code this build does not know.
            pub const fn from_code(code: u32) -> Option<Self> {
                match code { $($c => Some($name::$v),)+ _ => None }
            }
        }
    };
}

code_enum! {
    /// How a [`JointCommand`] is to be interpreted.
    CommandMode {
        /// `value` holds joint velocities in rad/s.
        Velocity = 0,
        /// `value` holds joint positions in rad.
        Position = 1,
    }
}

/// Joint positions and velocities, published by the hardware process every tick.
///
/// Topic [`JOINT_STATE`](crate::services::JOINT_STATE), every tick.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("poke.v1.JointState")]
pub struct JointState {
    /// Time of the encoder reading and sequence number.
    pub stamp: Stamp,
    /// Servo tick index of this reading (0, 1, 2, …). In lockstep mode the
    /// controller's answer must carry the same value in [`JointCommand::tick`].
    pub tick: u64,
    /// Number of joints in use (≤ [`MAX_JOINTS`]).
    pub n_joints: u32,
    /// Bit set of [`joint_flags`] for this reading.
    pub flags: u32,
    /// Joint positions in rad, as the encoders report them (quantized).
    pub position: [f64; MAX_JOINTS],
    /// Joint velocities in rad/s, estimated by the hardware from the encoders.
    pub velocity: [f64; MAX_JOINTS],
    /// Commands rejected by the hardware since it started (see [`Heartbeat`]
    /// counters for the reasons).
    pub rejected_commands: u64,
}

/// Bits of [`JointState::flags`].
pub mod joint_flags {
    /// At least one joint is at (within 0.1° of) its limit.
    pub const AT_LIMIT: u32 = 1 << 0;
    /// No valid command was applied for more than
    /// [`COMMAND_WATCHDOG_TICKS`](crate::timing::COMMAND_WATCHDOG_TICKS); the
    /// servos hold (velocity 0).
    pub const COMMAND_TIMEOUT: u32 = 1 << 1;
    /// The last command was rejected or clamped.
    pub const COMMAND_REJECTED: u32 = 1 << 2;
}

/// A joint command from the controller to the hardware, once per tick.
///
/// Topic [`JOINT_COMMAND`](crate::services::JOINT_COMMAND), every tick.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("poke.v1.JointCommand")]
pub struct JointCommand {
    /// Time the command was computed and sequence number.
    pub stamp: Stamp,
    /// The [`JointState::tick`] this command answers.
    pub tick: u64,
    /// Number of joints in use; must equal the hardware's joint count.
    pub n_joints: u32,
    /// [`CommandMode`] code.
    pub mode: u32,
    /// Joint velocities (rad/s) or positions (rad), per `mode`.
    pub value: [f64; MAX_JOINTS],
}

code_enum! {
    /// What a [`PusherGoal`] asks for.
    GoalKind {
        /// Move the pusher tip along `points[0..n_points]` at `speed`, starting
        /// from where it is now.
        Polyline = 0,
        /// Hold the current pusher position.
        Hold = 1,
        /// Stop: zero joint velocities, no task control.
        Stop = 2,
    }
}

/// A pusher goal for the controller.
///
/// Request of service [`PUSHER_GOAL`](crate::services::PUSHER_GOAL); answered by a [`GoalReply`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("poke.v1.PusherGoal")]
pub struct PusherGoal {
    /// Chosen by the client; echoed in [`GoalReply`] and [`ControllerStatus`].
    pub goal_id: u64,
    /// [`GoalKind`] code.
    pub kind: u32,
    /// Index of the tool (pusher) of the robot description to control.
    pub tool: u32,
    /// Number of used entries in `points` (1..=[`MAX_WAYPOINTS`] for a polyline).
    pub n_points: u32,
    /// Padding; write 0.
    pub reserved: u32,
    /// Tip speed along the polyline in m/s (0 < speed ≤ the robot's limit).
    pub speed: f64,
    /// Polyline vertices: pusher tip positions in `world`, metres.
    pub points: [[f64; 3]; MAX_WAYPOINTS],
    /// Desired cylinder axis direction in `world`, a unit vector pointing from
    /// the pusher's tip up along the cylinder; `[0, 0, 1]` is an upright pusher.
    pub axis: [f64; 3],
}

impl Default for PusherGoal {
    fn default() -> Self {
        PusherGoal {
            goal_id: 0,
            kind: GoalKind::Hold.code(),
            tool: 0,
            n_points: 0,
            reserved: 0,
            speed: 0.0,
            points: [[0.0; 3]; MAX_WAYPOINTS],
            axis: [0.0, 0.0, 1.0],
        }
    }
}

code_enum! {
    /// Why a [`PusherGoal`] was rejected.
    GoalRejection {
        /// Accepted: not a rejection.
        None = 0,
        /// `kind` is not a known [`GoalKind`].
        UnknownKind = 1,
        /// `n_points` is 0 or above [`MAX_WAYPOINTS`]; `value` holds it.
        PointCount = 2,
        /// A coordinate is NaN or infinite; `index` is the point.
        NotFinite = 3,
        /// `speed` is ≤ 0 or above the limit; `value` holds it, `limit` the limit.
        Speed = 4,
        /// A point is outside the robot's reachable box; `index` is the point.
        Unreachable = 5,
        /// `tool` is not a tool of the robot; `value` holds it.
        Tool = 6,
        /// `axis` is not a unit vector (|axis| outside 0.9..1.1); `value` holds |axis|.
        Axis = 7,
        /// The controller's goal queue is full; try again.
        Busy = 8,
        /// The controller is in a fault state.
        Fault = 9,
    }
}

/// The controller's answer to a [`PusherGoal`].
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("poke.v1.GoalReply")]
pub struct GoalReply {
    /// The goal's id.
    pub goal_id: u64,
    /// 1 if accepted, 0 if rejected.
    pub accepted: u32,
    /// [`GoalRejection`] code.
    pub reason: u32,
    /// The offending point index, where the reason names one.
    pub index: u32,
    /// Padding.
    pub reserved: u32,
    /// The offending value, where the reason names one.
    pub value: f64,
    /// The allowed limit, where the reason names one.
    pub limit: f64,
}

code_enum! {
    /// The controller's mode.
    ControllerMode {
        /// Waiting for the first joint state.
        Starting = 0,
        /// Holding the pusher position.
        Holding = 1,
        /// Tracking a polyline goal.
        Tracking = 2,
        /// Commanding zero velocity (Stop goal or no task).
        Stopped = 3,
        /// A fault stopped the controller; see `faults`.
        Fault = 4,
    }
}

code_enum! {
    /// State of the controller's current goal.
    GoalState {
        /// No goal yet.
        None = 0,
        /// The goal is being executed.
        Active = 1,
        /// The goal was completed.
        Done = 2,
        /// The goal was aborted (see `faults`).
        Aborted = 3,
    }
}

/// Bits of [`ControllerStatus::faults`].
pub mod controller_faults {
    /// More than the robot's `servo.stale_state_ticks` (default
    /// [`STALE_STATE_TICKS`](crate::timing::STALE_STATE_TICKS))
    /// cycles without a joint state carrying a new tick.
    pub const STALE_STATE: u32 = 1 << 0;
    /// Joint state has a joint count different from the robot description.
    pub const JOINT_COUNT: u32 = 1 << 1;
    /// Joint state holds a non-finite value.
    pub const BAD_STATE: u32 = 1 << 2;
    /// Velocities were scaled down to respect the joint velocity limits.
    pub const VELOCITY_SATURATED: u32 = 1 << 3;
    /// A joint velocity was cut to keep a joint inside its limits.
    pub const JOINT_LIMIT: u32 = 1 << 4;
    /// Position tracking error above 5 mm.
    pub const TRACKING: u32 = 1 << 5;
    /// Realtime: the overrun hold, after the robot's
    /// `control.overrun_hold_cycles` consecutive late cycles; the joints are
    /// commanded to stand still until 1000 cycles in a row are on time.
    pub const OVERRUN: u32 = 1 << 6;
}

/// The controller's status, for monitoring and for clients waiting on goals.
///
/// Topic [`CONTROLLER_STATUS`](crate::services::CONTROLLER_STATUS), on every
/// tick that is a multiple of [`STATUS_PERIOD_TICKS`](crate::timing::STATUS_PERIOD_TICKS)
/// and on every goal state change.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("poke.v1.ControllerStatus")]
pub struct ControllerStatus {
    /// Robot time of the cycle this status describes.
    pub stamp: Stamp,
    /// Tick of the joint state used in that cycle.
    pub tick: u64,
    /// [`ControllerMode`] code.
    pub mode: u32,
    /// [`GoalState`] code of `goal_id`.
    pub goal_state: u32,
    /// The current (or last) goal.
    pub goal_id: u64,
    /// Bit set of [`controller_faults`] raised during the last status period.
    pub faults: u32,
    /// Active tool index.
    pub tool: u32,
    /// Pusher tip position from the nominal kinematics, `world`, m.
    pub pusher_nominal: [f64; 3],
    /// Commanded pusher tip position this cycle, `world`, m.
    pub pusher_target: [f64; 3],
    /// |target − nominal| this cycle, m.
    pub position_error: f64,
    /// Angle between the cylinder axis and its target this cycle, rad.
    pub axis_error: f64,
    /// Control cycles run since start.
    pub cycles: u64,
    /// Realtime mode: cycles that started more than one period late.
    pub overruns: u64,
    /// Realtime mode: worst wake-up latency seen in the last status period, ns.
    pub max_wakeup_latency_ns: u64,
    /// Log records the real-time thread could not queue (queue full).
    pub dropped_log_records: u64,
    /// Visual servoing: the filtered offset vision − nominal kinematics of
    /// the pusher tip (x, y; z = 0), m, that the position task corrects.
    pub vision_offset: [f64; 3],
    /// 1 while a fresh vision offset is in use, 0 otherwise.
    pub vision_active: u32,
    /// Padding.
    pub reserved: u32,
}

/// Simulation-only ground truth. Only evaluation code may read it: the
/// learner and the controller never do.
///
/// Topic [`GROUND_TRUTH`](crate::services::GROUND_TRUTH), every tick, simulator only.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("poke.v1.GroundTruth")]
pub struct GroundTruth {
    /// Simulated time and sequence number.
    pub stamp: Stamp,
    /// Tick of the state this truth belongs to.
    pub tick: u64,
    /// True object pose in `world`: x (m), y (m), heading (rad).
    pub object_pose: [f64; 3],
    /// True object velocity in `world`: vx, vy (m/s), ω (rad/s).
    pub object_velocity: [f64; 3],
    /// Height of the object's centre of mass above the table, m.
    pub object_z: f64,
    /// True pusher tip position in `world`, m (from the sim's true kinematics).
    pub pusher: [f64; 3],
    /// 1 while the pusher touches the object.
    pub in_contact: u32,
    /// Number of object resets since start.
    pub resets: u32,
}

code_enum! {
    /// Which process a [`Heartbeat`] comes from.
    ProcessKind {
        /// The hardware process (simulator or bridge).
        Hardware = 0,
        /// The controller.
        RtControl = 1,
        /// The perception process.
        Perception = 2,
        /// The learner.
        Learner = 3,
    }
}

code_enum! {
    /// Life-cycle state of a process.
    ProcessState {
        /// Creating ports and loading configuration.
        Starting = 0,
        /// All ports created; the process is doing its job.
        Ready = 1,
        /// Shutting down.
        Stopping = 2,
        /// A fault; `detail` says which.
        Fault = 3,
    }
}

/// Liveness and counters of one process, every
/// [`HEARTBEAT_PERIOD_NS`](crate::timing::HEARTBEAT_PERIOD_NS).
///
/// Topic [`HEARTBEAT`](crate::services::HEARTBEAT); every process publishes,
/// the launcher subscribes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("poke.v1.Heartbeat")]
pub struct Heartbeat {
    /// Monotonic time (always wall clock, even in lockstep) and sequence.
    pub stamp: Stamp,
    /// [`ProcessKind`] code.
    pub process: u32,
    /// Operating-system process id.
    pub pid: u32,
    /// [`ProcessState`] code.
    pub state: u32,
    /// Number of used entries of `counters`.
    pub n_counters: u32,
    /// Robot time the process has reached, ns: the `stamp.t_ns` of the
    /// newest robot-time message it has taken in (hardware: its latest
    /// `JointState`; rt_control: the `JointState` of its last cycle;
    /// perception: the newest `JointState` received; learner: the newest
    /// perception result). In realtime that is `CLOCK_MONOTONIC`, the clock
    /// of `stamp`, so `stamp.t_ns - robot_time_ns` is how far the process
    /// lags; in lockstep it is simulated time (tick × [`TICK_NS`](crate::TICK_NS)).
    /// 0 before the first such message.
    pub robot_time_ns: u64,
    /// Process-specific counters; their names are listed in CONTRACT.md.
    pub counters: [u64; 8],
    /// UTF-8 text, zero padded: a fault message or a short status.
    pub detail: [u8; 96],
}

impl Default for Heartbeat {
    fn default() -> Self {
        Heartbeat {
            stamp: Stamp::default(),
            process: 0,
            pid: 0,
            state: 0,
            n_counters: 0,
            robot_time_ns: 0,
            counters: [0; 8],
            detail: [0; 96],
        }
    }
}

impl Heartbeat {
    /// Writes `text` into `detail`, cut at a character boundary to fit.
    pub fn set_detail(&mut self, text: &str) {
        self.detail = [0; 96];
        let mut end = text.len().min(self.detail.len());
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        self.detail[..end].copy_from_slice(&text.as_bytes()[..end]);
    }

    /// The `detail` text (up to the first zero byte; invalid UTF-8 is replaced).
    pub fn detail(&self) -> String {
        let end = self.detail.iter().position(|&b| b == 0).unwrap_or(self.detail.len());
        String::from_utf8_lossy(&self.detail[..end]).into_owned()
    }
}

/// Simulation-only: put the object back at a pose (a person putting it back).
///
/// Request of service [`SIM_RESET`](crate::services::SIM_RESET), answered by [`SimResetReply`].
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("poke.v1.SimReset")]
pub struct SimReset {
    /// Client-chosen id, echoed in the reply.
    pub request_id: u64,
    /// New object pose in `world`: x (m), y (m), heading (rad).
    pub object_pose: [f64; 3],
}

/// Answer to a [`SimReset`].
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("poke.v1.SimResetReply")]
pub struct SimResetReply {
    /// The request's id.
    pub request_id: u64,
    /// 1 if the object was placed, 0 if the pose was refused (off the table, NaN).
    pub accepted: u32,
    /// Padding.
    pub reserved: u32,
    /// Tick at which the object was placed.
    pub tick: u64,
}

code_enum! {
    /// Pixel layout of a camera frame.
    PixelFormat {
        /// 3 bytes per pixel, R G B.
        Rgb8 = 0,
    }
}

/// Header of a camera frame; the pixels are the sample's `[u8]` payload.
///
/// Topic [`CAMERA_IMAGE`](crate::services::CAMERA_IMAGE), user header of each sample.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("poke.v1.FrameHeader")]
pub struct FrameHeader {
    /// Exposure time (middle of the exposure) and frame sequence number.
    pub stamp: Stamp,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Bytes from the start of one row to the next (≥ width × bytes per pixel).
    pub stride: u32,
    /// [`PixelFormat`] code.
    pub format: u32,
}

/// Most measures one [`TimingStatistics`] carries.
pub const MAX_TIMING_MEASURES: usize = 4;

/// Timing measures of one process's loop, cumulative since it started:
/// per measure the count, p50, p99, p99.9 and maximum of a fixed-bucket
/// histogram (1 µs buckets up to 1.024 ms, then 1.6 %). The measures are
/// taken in realtime mode; which one is which depends on `process`
/// (CONTRACT.md, "`TimingStatistics`").
///
/// Topic [`TIMING_STATISTICS`](crate::services::TIMING_STATISTICS), 1 Hz
/// (wall clock) per process.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("poke.v1.TimingStatistics")]
pub struct TimingStatistics {
    /// Monotonic time of publication (wall clock) and sequence number.
    pub stamp: Stamp,
    /// [`ProcessKind`] code of the publisher.
    pub process: u32,
    /// Number of used entries of the measure arrays.
    pub n_measures: u32,
    /// Scheduling of the loop's thread: 0 normal, 1 SCHED_FIFO.
    pub sched_policy: u32,
    /// SCHED_FIFO priority, 0 at normal scheduling.
    pub sched_priority: u32,
    /// Loop cycles measured.
    pub cycles: u64,
    /// Cycles that started after their deadline (or skipped deadlines).
    pub late_cycles: u64,
    /// Deadlines skipped.
    pub overruns: u64,
    /// Samples the loop could not queue to its aggregator (queue full).
    pub dropped_samples: u64,
    /// Values recorded per measure.
    pub count: [u64; MAX_TIMING_MEASURES],
    /// Median per measure, ns.
    pub p50_ns: [u64; MAX_TIMING_MEASURES],
    /// 99th percentile per measure, ns.
    pub p99_ns: [u64; MAX_TIMING_MEASURES],
    /// 99.9th percentile per measure, ns.
    pub p999_ns: [u64; MAX_TIMING_MEASURES],
    /// Maximum per measure, ns.
    pub max_ns: [u64; MAX_TIMING_MEASURES],
}

/// Measure indices of [`TimingStatistics`] by publisher.
pub mod timing_measures {
    /// rt_control: wake-up latency against the cycle's deadline (free
    /// clock) or its trigger (phase-locked: the state's stamp).
    pub const CONTROLLER_WAKE: usize = 0;
    /// rt_control: compute time, wake-up to the command sent.
    pub const CONTROLLER_COMPUTE: usize = 1;
    /// rt_control: age of the joint state used, its stamp to the command's.
    pub const CONTROLLER_STATE_AGE: usize = 2;
    /// hardware: wake-up latency of the servo loop against its deadline.
    pub const HARDWARE_WAKE: usize = 0;
    /// hardware: age of each command when the servo loop takes it (its
    /// stamp to the tick that applies it).
    pub const HARDWARE_COMMAND_DELAY: usize = 1;
    /// perception: a frame's exposure to its published pusher estimate.
    pub const PERCEPTION_LATENCY: usize = 0;
}

/// Perception is done with a camera frame: every output of that frame (object
/// pose, pusher estimate, demonstrator estimate) has been published, or the
/// frame was refused. Published once per frame received, after its outputs.
///
/// A lockstep simulator waits for it before it lets robot time pass the
/// frame's delivery tick (CONTRACT.md, "Timing modes"); recorders can use it
/// to measure perception's latency. A hardware bridge does not need it.
///
/// Topic [`FRAME_DONE`](crate::services::FRAME_DONE), camera rate.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("poke.v1.FrameDone")]
pub struct FrameDone {
    /// The frame's exposure time (robot time) and perception's sequence number.
    pub stamp: Stamp,
    /// The frame's own sequence number (`FrameHeader::stamp.seq`).
    pub frame_seq: u64,
    /// 1 if the frame was processed, 0 if it was refused (malformed).
    pub accepted: u32,
    /// Padding; write 0.
    pub reserved: u32,
}

/// The object's pose as perception measures it.
///
/// Topic [`OBJECT_POSE`](crate::services::OBJECT_POSE), camera rate.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("poke.v1.ObjectPoseEstimate")]
pub struct ObjectPoseEstimate {
    /// Exposure time of the frame it was measured in, and sequence number.
    pub stamp: Stamp,
    /// 1 if the pose is valid (both markers found), 0 otherwise.
    pub valid: u32,
    /// Number of object markers found in the frame (0, 1 or 2).
    pub markers_found: u32,
    /// Pose in `world`: x (m), y (m), heading (rad).
    pub pose: [f64; 3],
    /// Standard deviation of x, y (m) and heading (rad).
    pub pose_std: [f64; 3],
    /// Filtered velocity in `world`: vx, vy (m/s), ω (rad/s).
    pub velocity: [f64; 3],
    /// Confidence in 0..1 (marker completeness and shape).
    pub confidence: f64,
}

/// The pusher's position as perception measures it, blended with kinematics.
///
/// Topic [`PUSHER_ESTIMATE`](crate::services::PUSHER_ESTIMATE), camera rate.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("poke.v1.PusherEstimate")]
pub struct PusherEstimate {
    /// Exposure time of the frame and sequence number.
    pub stamp: Stamp,
    /// 1 if `position` is valid.
    pub valid: u32,
    /// 1 if the pusher marker was seen in the frame.
    pub marker_found: u32,
    /// The tool (index in the robot description's `[[tool]]` list) this
    /// estimate describes: the controller's active tool at the frame's
    /// exposure (`ControllerStatus::tool`), whose marker colour was tracked.
    pub tool: u32,
    /// Padding.
    pub reserved: u32,
    /// Pusher tip position in `world`, m.
    pub position: [f64; 3],
    /// Standard deviation of `position`, m.
    pub position_std: [f64; 3],
    /// Weight of vision in the blend, 0 (kinematics only) .. 1 (vision only).
    pub vision_weight: f64,
    /// How `position` (x, y) moves per metre that the marker truly stands
    /// higher than the kinematics place it: one camera cannot see the
    /// height, so vision cuts the camera ray at the kinematic marker height.
    /// `(marker - camera centre)` in x, y over the camera's height above the
    /// marker (dimensionless), times `vision_weight`; zero without vision or
    /// without a camera centre (a one-plane calibration).
    pub height_parallax: [f64; 2],
}

/// Simulation-only, lockstep: the simulator advances only while its tick is
/// below `until_tick`. A client that must act at a defined tick (a test, an
/// exploration campaign) publishes a permit, waits until the simulator is
/// parked at that tick, does its work, and publishes a later permit. Without
/// any permit the simulator runs freely.
///
/// Topic [`SIM_STEP_PERMIT`](crate::services::SIM_STEP_PERMIT), history 1.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("poke.v1.StepPermit")]
pub struct StepPermit {
    /// Wall-clock time and sequence number.
    pub stamp: Stamp,
    /// The simulator may advance while its tick is below this value;
    /// `u64::MAX` runs freely.
    pub until_tick: u64,
}

/// A poke: approach above `start`, descend to `push_height`, push along
/// `direction` for `push_length` at `speed`, retract, report. All geometry is
/// in `world`; the client (the learner) computes it from the object pose it
/// perceives and the poke's point and angle of contact.
///
/// Request of service [`POKE`](crate::services::POKE), answered by [`PokeReply`];
/// progress on topic [`POKE_STATUS`](crate::services::POKE_STATUS).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("poke.v1.PokeRequest")]
pub struct PokeRequest {
    /// Client-chosen id, echoed in the reply and the status.
    pub poke_id: u64,
    /// Tool (pusher) index of the robot description.
    pub tool: u32,
    /// Padding; write 0.
    pub reserved: u32,
    /// Pusher tip position (x, y) where the push starts, m. It should lie
    /// outside the object, a little before the contact point.
    pub start: [f64; 2],
    /// Unit push direction (x, y).
    pub direction: [f64; 2],
    /// Push length from `start`, m (0 < length ≤ 0.15).
    pub push_length: f64,
    /// Pusher speed during the push, m/s (0 < speed ≤ the robot's limit).
    pub speed: f64,
    /// Tip height during the push, m above the table.
    pub push_height: f64,
    /// Tip height for the approach and the retraction, m above the table.
    pub approach_height: f64,
    /// Number of used `via` points (0..=4).
    pub n_via: u32,
    /// Padding; write 0.
    pub reserved2: u32,
    /// Planar via points (x, y) of the approach, at `approach_height`, m: a
    /// robot that cannot lift its pusher over the object (Hoap-3) is routed
    /// around it by the client.
    pub via: [[f64; 2]; 4],
}

code_enum! {
    /// Phase of a poke, as reported in [`PokeStatus`].
    PokePhase {
        /// Not started yet (queued).
        Accepted = 0,
        /// Moving above the start point.
        Approach = 1,
        /// Descending beside the object to the push height.
        Descend = 2,
        /// Pushing at constant speed along the direction: contact happens in this phase.
        Push = 3,
        /// Lifting the pusher after the push.
        Retract = 4,
        /// Finished; `push_start_ns`..`push_end_ns` bound the push.
        Done = 5,
        /// Aborted; `reason` says why.
        Aborted = 6,
    }
}

code_enum! {
    /// Why a poke was rejected or aborted.
    PokeRejection {
        /// Not a rejection.
        None = 0,
        /// A field is NaN or infinite.
        NotFinite = 1,
        /// `direction` is not a unit vector; `value` holds its norm.
        Direction = 2,
        /// `push_length` outside (0, 0.15] m; `value` holds it.
        PushLength = 3,
        /// `speed` outside (0, max tip speed]; `value`, `limit`.
        Speed = 4,
        /// Start or end outside the tool's reachable box, or heights outside it.
        Unreachable = 5,
        /// `tool` is not a tool of the robot.
        Tool = 6,
        /// Another poke or goal is running.
        Busy = 7,
        /// The controller faulted during the poke.
        Fault = 8,
        /// A new goal preempted the poke.
        Preempted = 9,
        /// `approach_height` is not above `push_height`.
        Heights = 10,
        /// `n_via` above 4; `value` holds it.
        ViaCount = 11,
    }
}

/// The controller's answer to a [`PokeRequest`].
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("poke.v1.PokeReply")]
pub struct PokeReply {
    /// The poke's id.
    pub poke_id: u64,
    /// 1 if accepted.
    pub accepted: u32,
    /// [`PokeRejection`] code.
    pub reason: u32,
    /// The offending value.
    pub value: f64,
    /// The allowed limit.
    pub limit: f64,
}

/// Progress of the current poke; published on every phase change.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("poke.v1.PokeStatus")]
pub struct PokeStatus {
    /// Robot time of the phase change.
    pub stamp: Stamp,
    /// The poke.
    pub poke_id: u64,
    /// [`PokePhase`] code.
    pub phase: u32,
    /// [`PokeRejection`] code when aborted.
    pub reason: u32,
    /// Robot time when the push phase began (0 before).
    pub push_start_ns: u64,
    /// Robot time when the push phase ended (0 before).
    pub push_end_ns: u64,
    /// Nominal pusher tip position at this change, `world`, m.
    pub pusher: [f64; 3],
}

/// Ends the push of a running poke early: the client watches the object
/// during the push and stops it once it has moved enough (or strays).
/// If poke `poke_id` is in its [`PokePhase::Push`], the push ends where the
/// pusher is, and the poke retracts and completes as usual (`Retract`, then
/// `Done`; `push_end_ns` is the time of the cut). Ignored in any other phase
/// or for any other poke: the controller takes a cut on its next cycle and
/// drops it if it does not apply then. A poke with `poke_id` u64::MAX cannot
/// be cut. Topic [`POKE_CUT`](crate::services::POKE_CUT).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("poke.v1.PokeCut")]
pub struct PokeCut {
    /// The poke whose push ends.
    pub poke_id: u64,
}
