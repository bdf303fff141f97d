//! JSON form of the contract's messages: one field list per message type
//! ([`JsonMessage::fields`]) gives the JSON value, the JSON Schema (for
//! Foxglove and other MCAP readers) and the way back from JSON (replay).
//!
//! The contract's types stay plain `#[repr(C)]` structs without serde
//! derives; the conversion lives here, above them.

use crate::field_visitor::{FieldVisitor, JsonReader, JsonWriter, SchemaWriter, TextWriter};
use poke_contract::messages::*;
use serde_json::Value;

/// Why a JSON value is not a message of the expected type.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JsonDecodeError {
    /// A field is missing or has the wrong JSON type.
    #[error("field {field:?}: expected {expected}, found {found}")]
    Field {
        /// The field's path (`stamp.t_ns`).
        field: String,
        /// The JSON type wanted.
        expected: &'static str,
        /// What the JSON holds there.
        found: String,
    },
    /// An array is longer than the message's fixed array.
    #[error("field {field:?}: {len} entries, at most {max} allowed")]
    TooLong {
        /// The field's path.
        field: String,
        /// Entries in the JSON.
        len: usize,
        /// The fixed array's length.
        max: usize,
    },
}

/// A contract message with a JSON form.
pub trait JsonMessage: Copy + Default {
    /// The schema's name (`poke.JointState`).
    const SCHEMA_NAME: &'static str;
    /// What the message is, for the schema's description.
    const DESCRIPTION: &'static str;

    /// Visits every field once, in wire order; a reader writes the fields,
    /// a writer reads them.
    fn fields<V: FieldVisitor>(&mut self, v: &mut V);

    /// The message's robot-time stamp.
    fn stamp(&self) -> Stamp;

    /// The robot time to log the message at, ns: its stamp. (A heartbeat's
    /// stamp is wall-clock time; it is logged at the robot time it reports.)
    fn log_time(&self) -> u64 {
        self.stamp().t_ns
    }

    /// The JSON object.
    fn to_json(&self) -> Value {
        let mut copy = *self;
        let mut w = JsonWriter::default();
        copy.fields(&mut w);
        w.finish()
    }

    /// One human-readable line: `name=value` pairs.
    fn to_text(&self) -> String {
        let mut copy = *self;
        let mut w = TextWriter::default();
        copy.fields(&mut w);
        w.finish()
    }

    /// The message from its JSON object (as [`to_json`](Self::to_json) wrote it).
    fn from_json(value: &Value) -> Result<Self, JsonDecodeError> {
        let mut m = Self::default();
        let mut r = JsonReader::new(value);
        m.fields(&mut r);
        r.finish().map(|_| m)
    }

    /// The JSON Schema (draft 2020-12) of the JSON object.
    fn json_schema() -> Value {
        let mut m = Self::default();
        let mut s = SchemaWriter::default();
        m.fields(&mut s);
        s.finish(Self::SCHEMA_NAME, Self::DESCRIPTION)
    }
}

/// Name of a code of a contract enumeration (`Tracking`), if known.
macro_rules! code_name {
    ($enum:ident) => {
        |c: u32| $enum::from_code(c).map(|e| format!("{e:?}"))
    };
}

impl JsonMessage for JointState {
    const SCHEMA_NAME: &'static str = "poke.JointState";
    const DESCRIPTION: &'static str = "Joint positions and velocities from the hardware, 1 kHz (poke/hw/joint_state)";
    fn fields<V: FieldVisitor>(&mut self, v: &mut V) {
        v.stamp(&mut self.stamp);
        v.u64("tick", &mut self.tick, "servo tick index");
        v.u32("n_joints", &mut self.n_joints, "joints in use");
        v.u32("flags", &mut self.flags, "bits: 1 at limit, 2 command timeout, 4 command rejected");
        let n = self.n_joints as usize;
        v.f64s("position", &mut self.position, n, "joint positions, rad");
        v.f64s("velocity", &mut self.velocity, n, "joint velocities, rad/s");
        v.u64("rejected_commands", &mut self.rejected_commands, "commands rejected since start");
    }
    fn stamp(&self) -> Stamp {
        self.stamp
    }
}

impl JsonMessage for JointCommand {
    const SCHEMA_NAME: &'static str = "poke.JointCommand";
    const DESCRIPTION: &'static str = "Joint command from rt_control, 1 kHz (poke/ctl/joint_command)";
    fn fields<V: FieldVisitor>(&mut self, v: &mut V) {
        v.stamp(&mut self.stamp);
        v.u64("tick", &mut self.tick, "the joint state tick this command answers");
        v.u32("n_joints", &mut self.n_joints, "joints in use");
        v.code("mode", &mut self.mode, code_name!(CommandMode), "CommandMode: 0 velocity, 1 position");
        let n = self.n_joints as usize;
        v.f64s("value", &mut self.value, n, "joint velocities (rad/s) or positions (rad), per mode");
    }
    fn stamp(&self) -> Stamp {
        self.stamp
    }
}

impl JsonMessage for ControllerStatus {
    const SCHEMA_NAME: &'static str = "poke.ControllerStatus";
    const DESCRIPTION: &'static str = "Controller status, 100 Hz and on change (poke/ctl/status)";
    fn fields<V: FieldVisitor>(&mut self, v: &mut V) {
        v.stamp(&mut self.stamp);
        v.u64("tick", &mut self.tick, "tick of the joint state used");
        v.code("mode", &mut self.mode, code_name!(ControllerMode), "ControllerMode: 0 starting, 1 holding, 2 tracking, 3 stopped, 4 fault");
        v.code("goal_state", &mut self.goal_state, code_name!(GoalState), "GoalState: 0 none, 1 active, 2 done, 3 aborted");
        v.u64("goal_id", &mut self.goal_id, "current or last goal");
        v.u32("faults", &mut self.faults, "fault bits of the last status period");
        v.u32("tool", &mut self.tool, "active tool index");
        v.f64s("pusher_nominal", &mut self.pusher_nominal, 3, "tip from the nominal kinematics, world, m");
        v.f64s("pusher_target", &mut self.pusher_target, 3, "commanded tip position, world, m");
        v.f64("position_error", &mut self.position_error, "|target - nominal|, m");
        v.f64("axis_error", &mut self.axis_error, "cylinder axis error, rad");
        v.u64("cycles", &mut self.cycles, "control cycles since start");
        v.u64("overruns", &mut self.overruns, "realtime cycles started late");
        v.u64("max_wakeup_latency_ns", &mut self.max_wakeup_latency_ns, "worst wake-up latency of the period, ns");
        v.u64("dropped_log_records", &mut self.dropped_log_records, "log records the real-time thread dropped");
        v.f64s("vision_offset", &mut self.vision_offset, 3, "visual servoing offset vision - nominal, m");
        v.u32("vision_active", &mut self.vision_active, "1 while a fresh vision offset is in use");
        v.u32("reserved", &mut self.reserved, "padding");
    }
    fn stamp(&self) -> Stamp {
        self.stamp
    }
}

impl JsonMessage for PokeStatus {
    const SCHEMA_NAME: &'static str = "poke.PokeStatus";
    const DESCRIPTION: &'static str = "Phase of the running poke, on each change (poke/ctl/poke_status)";
    fn fields<V: FieldVisitor>(&mut self, v: &mut V) {
        v.stamp(&mut self.stamp);
        v.u64("poke_id", &mut self.poke_id, "the poke");
        v.code("phase", &mut self.phase, code_name!(PokePhase), "PokePhase: 0 accepted .. 5 done, 6 aborted");
        v.code("reason", &mut self.reason, code_name!(PokeRejection), "PokeRejection code when aborted");
        v.u64("push_start_ns", &mut self.push_start_ns, "robot time the push began, ns");
        v.u64("push_end_ns", &mut self.push_end_ns, "robot time the push ended, ns");
        v.f64s("pusher", &mut self.pusher, 3, "nominal tip position, world, m");
    }
    fn stamp(&self) -> Stamp {
        self.stamp
    }
}

impl JsonMessage for ObjectPoseEstimate {
    const SCHEMA_NAME: &'static str = "poke.ObjectPoseEstimate";
    const DESCRIPTION: &'static str = "Object pose from perception, camera rate (poke/perception/object_pose)";
    fn fields<V: FieldVisitor>(&mut self, v: &mut V) {
        v.stamp(&mut self.stamp);
        v.u32("valid", &mut self.valid, "1 if the pose is valid");
        v.u32("markers_found", &mut self.markers_found, "object markers found (0-2)");
        v.f64s("pose", &mut self.pose, 3, "x m, y m, heading rad, world");
        v.f64s("pose_std", &mut self.pose_std, 3, "standard deviations of x, y (m), heading (rad)");
        v.f64s("velocity", &mut self.velocity, 3, "filtered vx, vy (m/s), omega (rad/s)");
        v.f64("confidence", &mut self.confidence, "0..1");
    }
    fn stamp(&self) -> Stamp {
        self.stamp
    }
}

impl JsonMessage for PusherEstimate {
    const SCHEMA_NAME: &'static str = "poke.PusherEstimate";
    const DESCRIPTION: &'static str = "Pusher tip from perception blended with kinematics, camera rate (poke/perception/pusher)";
    fn fields<V: FieldVisitor>(&mut self, v: &mut V) {
        v.stamp(&mut self.stamp);
        v.u32("valid", &mut self.valid, "1 if position is valid");
        v.u32("marker_found", &mut self.marker_found, "1 if the marker was seen");
        v.u32("tool", &mut self.tool, "tool index");
        v.u32("reserved", &mut self.reserved, "padding");
        v.f64s("position", &mut self.position, 3, "tip position, world, m");
        v.f64s("position_std", &mut self.position_std, 3, "standard deviation, m");
        v.f64("vision_weight", &mut self.vision_weight, "0 kinematics only .. 1 vision only");
        v.f64s("height_parallax", &mut self.height_parallax, 2, "x, y shift per metre of marker height error");
    }
    fn stamp(&self) -> Stamp {
        self.stamp
    }
}

impl JsonMessage for FrameDone {
    const SCHEMA_NAME: &'static str = "poke.FrameDone";
    const DESCRIPTION: &'static str = "Perception is done with a frame (poke/perception/frame_done)";
    fn fields<V: FieldVisitor>(&mut self, v: &mut V) {
        v.stamp(&mut self.stamp);
        v.u64("frame_seq", &mut self.frame_seq, "the frame's sequence number");
        v.u32("accepted", &mut self.accepted, "1 processed, 0 refused");
        v.u32("reserved", &mut self.reserved, "padding");
    }
    fn stamp(&self) -> Stamp {
        self.stamp
    }
}

impl JsonMessage for Heartbeat {
    const SCHEMA_NAME: &'static str = "poke.Heartbeat";
    const DESCRIPTION: &'static str = "Liveness and counters of a process, 10 Hz wall clock (poke/health/heartbeat)";
    fn fields<V: FieldVisitor>(&mut self, v: &mut V) {
        v.stamp(&mut self.stamp);
        v.code("process", &mut self.process, code_name!(ProcessKind), "ProcessKind: 0 hardware, 1 rt_control, 2 perception, 3 learner");
        v.u32("pid", &mut self.pid, "process id");
        v.code("state", &mut self.state, code_name!(ProcessState), "ProcessState: 0 starting, 1 ready, 2 stopping, 3 fault");
        v.u32("n_counters", &mut self.n_counters, "used counters");
        v.u64("robot_time_ns", &mut self.robot_time_ns, "robot time reached, ns");
        let n = (self.n_counters as usize).min(self.counters.len());
        v.u64s("counters", &mut self.counters, n, "process-specific counters (CONTRACT.md)");
        v.text("detail", &mut self.detail, "status or fault text");
    }
    fn stamp(&self) -> Stamp {
        self.stamp
    }
    fn log_time(&self) -> u64 {
        self.robot_time_ns
    }
}

impl JsonMessage for GroundTruth {
    const SCHEMA_NAME: &'static str = "poke.GroundTruth";
    const DESCRIPTION: &'static str = "Simulator ground truth, evaluation only, 1 kHz (poke/sim/ground_truth)";
    fn fields<V: FieldVisitor>(&mut self, v: &mut V) {
        v.stamp(&mut self.stamp);
        v.u64("tick", &mut self.tick, "tick");
        v.f64s("object_pose", &mut self.object_pose, 3, "true x m, y m, heading rad");
        v.f64s("object_velocity", &mut self.object_velocity, 3, "true vx, vy m/s, omega rad/s");
        v.f64("object_z", &mut self.object_z, "centre of mass height, m");
        v.f64s("pusher", &mut self.pusher, 3, "true tip position, m");
        v.u32("in_contact", &mut self.in_contact, "1 while touching");
        v.u32("resets", &mut self.resets, "object resets since start");
    }
    fn stamp(&self) -> Stamp {
        self.stamp
    }
}

impl JsonMessage for StepPermit {
    const SCHEMA_NAME: &'static str = "poke.StepPermit";
    const DESCRIPTION: &'static str = "Lockstep step permit (poke/sim/step_permit)";
    fn fields<V: FieldVisitor>(&mut self, v: &mut V) {
        v.stamp(&mut self.stamp);
        v.u64("until_tick", &mut self.until_tick, "the simulator advances while its tick is below this");
    }
    fn stamp(&self) -> Stamp {
        self.stamp
    }
}

impl JsonMessage for PokeCut {
    const SCHEMA_NAME: &'static str = "poke.PokeCut";
    const DESCRIPTION: &'static str = "End a poke's push now (poke/ctl/poke_cut)";
    fn fields<V: FieldVisitor>(&mut self, v: &mut V) {
        v.u64("poke_id", &mut self.poke_id, "the poke whose push ends");
    }
    fn stamp(&self) -> Stamp {
        Stamp::default()
    }
}

impl JsonMessage for FrameHeader {
    const SCHEMA_NAME: &'static str = "poke.FrameHeader";
    const DESCRIPTION: &'static str = "Header of a camera frame (poke/camera/image)";
    fn fields<V: FieldVisitor>(&mut self, v: &mut V) {
        v.stamp(&mut self.stamp);
        v.u32("width", &mut self.width, "pixels");
        v.u32("height", &mut self.height, "pixels");
        v.u32("stride", &mut self.stride, "bytes per row");
        v.code("format", &mut self.format, code_name!(PixelFormat), "PixelFormat: 0 RGB8");
    }
    fn stamp(&self) -> Stamp {
        self.stamp
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn joint_state() -> JointState {
        let mut s = JointState { stamp: Stamp { t_ns: 1_234_000_000, seq: 7 }, tick: 1234, n_joints: 5, flags: 2, ..Default::default() };
        for i in 0..5 {
            s.position[i] = 0.1 * i as f64 + 1e-17 + std::f64::consts::PI / 7.0;
            s.velocity[i] = -0.3 / (i + 1) as f64;
        }
        s
    }

    #[test]
    fn a_joint_state_survives_json_bit_for_bit_with_the_used_joints_only() {
        let s = joint_state();
        let v = s.to_json();
        assert_eq!(v["position"].as_array().unwrap().len(), 5);
        assert_eq!(v["stamp"]["t_ns"], 1_234_000_000u64);
        let text = serde_json::to_string(&v).unwrap();
        let back = JointState::from_json(&serde_json::from_str(&text).unwrap()).unwrap();
        assert_eq!(back, s);
        for i in 0..5 {
            assert_eq!(back.position[i].to_bits(), s.position[i].to_bits());
        }
    }

    #[test]
    fn codes_carry_their_names_and_a_heartbeat_its_detail() {
        let st = ControllerStatus { mode: ControllerMode::Tracking.code(), goal_state: 9, ..Default::default() };
        let v = st.to_json();
        assert_eq!(v["mode"], 2);
        assert_eq!(v["mode_name"], "Tracking");
        assert_eq!(v["goal_state_name"], "unknown");
        assert!(st.to_text().contains("mode=Tracking"), "{}", st.to_text());
        let mut hb = Heartbeat { n_counters: 2, robot_time_ns: 5, ..Default::default() };
        hb.counters[1] = 42;
        hb.set_detail("ready (calibrated)");
        let v = hb.to_json();
        assert_eq!(v["detail"], "ready (calibrated)");
        assert_eq!(v["counters"], serde_json::json!([0, 42]));
        assert_eq!(Heartbeat::from_json(&v).unwrap(), hb);
        assert_eq!(hb.log_time(), 5);
    }

    #[test]
    fn the_schema_names_every_field_the_json_has() {
        fn check<M: JsonMessage>(m: M) {
            let schema = M::json_schema();
            let props = schema["properties"].as_object().unwrap();
            let v = m.to_json();
            let fields = v.as_object().unwrap();
            assert_eq!(props.keys().collect::<Vec<_>>(), fields.keys().collect::<Vec<_>>(), "{}", M::SCHEMA_NAME);
            assert_eq!(schema["title"], M::SCHEMA_NAME);
        }
        check(joint_state());
        check(JointCommand::default());
        check(ControllerStatus::default());
        check(PokeStatus::default());
        check(ObjectPoseEstimate::default());
        check(PusherEstimate::default());
        check(FrameDone::default());
        check(Heartbeat::default());
        check(GroundTruth::default());
        check(StepPermit::default());
        check(PokeCut::default());
        check(FrameHeader::default());
    }

    #[test]
    fn wrong_json_is_a_named_error() {
        let mut v = joint_state().to_json();
        v["tick"] = serde_json::json!("x");
        let e = JointState::from_json(&v).unwrap_err();
        assert!(matches!(&e, JsonDecodeError::Field { field, .. } if field == "tick"), "{e}");
        let mut v = joint_state().to_json();
        v["position"] = serde_json::json!(vec![0.0; 8]);
        assert!(matches!(JointState::from_json(&v), Err(JsonDecodeError::TooLong { len: 8, max: 7, .. })));
        let mut v = joint_state().to_json();
        v.as_object_mut().unwrap().remove("stamp");
        assert!(matches!(JointState::from_json(&v), Err(JsonDecodeError::Field { field, .. }) if field == "stamp.t_ns"));
    }
}
