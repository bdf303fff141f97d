//! A live poking session against the running set: the waits for a settled
//! pose, following a poke's phases and measuring its response, resetting the
//! object. Shared by the exploration [`crate::Campaign`] and the
//! [`crate::TaskRun`].
//!
//! Everything here sees the object through perception only; the one
//! sim-only service it uses is the object reset, standing in for a person
//! who puts the object back. In realtime (on hardware) no sim-only service
//! is used: the session asks a person to put the object back
//! ([`Session::wait_placed`]) and goes on once perception sees it settled.

use crate::ctx::Ctx;
use crate::pacer::{Pacer, DEFAULT_FRAME_TICKS};
use crate::pose_stream::PoseStream;
use crate::region::Region;
use crate::running_set::{RunningSet, SetError};
use learner::measure::{MeasureConfig, MeasureError, PokeMeasurement, PoseSample};
use poke_planning::{PokeGeometry, PokeSetup};
use learner::SplitMix64;
use poke_contract::*;
use poke_description::ObjectDescription;
use std::f64::consts::PI;
use std::time::{Duration, Instant};

/// Robot time to wait for a settled pose before resetting the object, ns.
pub const SETTLE_TIMEOUT_NS: u64 = 5_000_000_000;
/// Robot time after the push end to wait for a settled pose, ns.
pub const AFTER_TIMEOUT_NS: u64 = 3_000_000_000;
/// Robot time without a settled pose after which the pusher is parked out of view, ns.
pub const PARK_AFTER_NS: u64 = 500_000_000;
/// Wall-clock limit of any single wait (processes stuck), s.
pub const WALL_TIMEOUT_S: u64 = 120;

/// Robot time a placed object must be seen settled and steady, inside the
/// pokeable region, before a session goes on, ns.
pub const PLACED_STEADY_NS: u64 = 1_000_000_000;
/// How far the settled pose may move during [`PLACED_STEADY_NS`], m.
pub const PLACED_STEADY_TOL: f64 = 0.003;
/// How far the settled heading may turn during [`PLACED_STEADY_NS`], rad.
pub const PLACED_STEADY_TOL_RAD: f64 = 0.05;
/// Wall-clock limit of a wait for a person to place the object, s.
pub const PLACED_TIMEOUT_S: u64 = 900;
/// The start of the line that asks a person to put the object at a pose;
/// the line goes on `[x, y, heading] = [X, Y, H] (table frame, m, m, rad; ...`.
pub const PLACE_REQUEST: &str = "poke: by hand: put the object at";
/// The start of the line that says the placed object was seen.
pub const PLACED_LINE: &str = "poke: by hand: object seen settled at";

/// The object is put back by a person (realtime, hardware): where to ask
/// for it in the table's frame.
pub struct ByHand {
    /// A pose of the robot's frame (what perception reports) in the table's
    /// frame (where a person measures); the identity without a registration.
    pub to_table: Box<dyn Fn([f64; 3]) -> [f64; 3]>,
}

/// How a sent poke ended.
#[derive(Debug, Clone, Copy)]
pub enum Outcome {
    /// Done, with its final status.
    Done(PokeStatus),
    /// Aborted by the controller, with its final status.
    Aborted(PokeStatus),
}

/// The running set, its pacing, and the pose stream seen so far.
pub struct Session<S: RunningSet> {
    /// The running set.
    pub set: S,
    /// Pacing of a lockstep simulator.
    pub pacer: Pacer,
    /// The perceived poses.
    pub poses: PoseStream,
    /// Realtime: a person puts the object back (no simulator reset).
    pub by_hand: Option<ByHand>,
}

impl<S: RunningSet> Session<S> {
    /// A session over `set`, paced if `paced`.
    pub fn new(set: S, paced: bool, measure: &MeasureConfig) -> Result<Self, MeasureError> {
        Ok(Session { set, pacer: Pacer::new(paced, Duration::from_secs(WALL_TIMEOUT_S)), poses: PoseStream::new(measure)?, by_hand: None })
    }

    /// A session over a realtime set (hardware, or a simulator in realtime):
    /// no step permits ([`Pacer::realtime`]) and no simulator reset: the
    /// object is put back by a person, asked for in the table's frame.
    pub fn realtime(set: S, measure: &MeasureConfig, hand: ByHand) -> Result<Self, MeasureError> {
        Ok(Session {
            set,
            pacer: Pacer::realtime(Duration::from_secs(WALL_TIMEOUT_S)),
            poses: PoseStream::new(measure)?,
            by_hand: Some(hand),
        })
    }

    /// Drains the pose topic; true if a new sample arrived.
    pub fn poll_poses(&mut self) -> bool {
        let set = &mut self.set;
        self.poses.poll(|| set.receive_pose())
    }

    /// Robot time of the newest joint state (1 kHz; it advances even when no
    /// camera frame arrives), ns.
    pub fn robot_now_ns(&mut self) -> u64 {
        self.set.latest_state().map(|s| s.stamp.t_ns).unwrap_or(0).max(self.poses.latest_t_ns)
    }

    /// The tick of the newest joint state ([`Pacer::tick`]).
    pub fn tick(&mut self) -> u64 {
        self.pacer.tick(&mut self.set)
    }

    /// Lets time pass in a wait loop ([`Pacer::pace`]), a camera frame
    /// period (measured from the pose stream) at a time.
    pub fn pace(&mut self) -> Result<(), SetError> {
        let period = self.poses.frame_period_ns.map_or(DEFAULT_FRAME_TICKS, |ns| ns / TICK_NS);
        Ok(self.pacer.pace(&mut self.set, period)?)
    }

    /// Runs `work` with simulated time standing still ([`Pacer::parked`]).
    pub fn parked<R>(&mut self, work: impl FnOnce() -> R) -> R {
        self.pacer.parked(&mut self.set, work)
    }

    /// Waits for a settled valid pose newer than `after_ns`; `None` if none came
    /// within [`SETTLE_TIMEOUT_NS`] of robot time. If none comes within
    /// [`PARK_AFTER_NS`], the pusher is parked out of the camera's view first.
    pub fn wait_settled(&mut self, after_ns: u64, c: &mut Ctx) -> Result<Option<[f64; 3]>, SetError> {
        let wall = Instant::now();
        let mut t_start = self.robot_now_ns().max(after_ns);
        let mut parks = 0;
        loop {
            self.set.check()?;
            self.poll_poses();
            if self.poses.latest_t_ns > after_ns {
                if let Some(pose) = self.poses.settled {
                    return Ok(Some(pose));
                }
            }
            let now = self.robot_now_ns();
            if parks < 2 && now > t_start + PARK_AFTER_NS {
                c.park_attempt(self, None, parks)?;
                parks += 1;
                t_start = self.robot_now_ns();
            }
            if now > t_start + SETTLE_TIMEOUT_NS {
                return Ok(None);
            }
            if wall.elapsed() > Duration::from_secs(WALL_TIMEOUT_S) {
                return Err(SetError::WallTimeout { what: "no object pose from perception".into(), seconds: WALL_TIMEOUT_S });
            }
            self.pace()?;
        }
    }

    /// The pusher's current position (nominal kinematics), from the controller's status.
    pub fn pusher_position(&mut self) -> Result<[f64; 3], SetError> {
        let wall = Instant::now();
        loop {
            if let Some(s) = self.set.controller_status() {
                return Ok(s.pusher_nominal);
            }
            self.set.check()?;
            if wall.elapsed() > Duration::from_secs(WALL_TIMEOUT_S) {
                return Err(SetError::WallTimeout { what: "no controller status".into(), seconds: WALL_TIMEOUT_S });
            }
            self.pace()?;
        }
    }

    /// Puts the object back at the home pose (sim only: a person doing it).
    /// Returns the robot time of the reset.
    pub fn reset_object(
        &mut self,
        region: &Region,
        object: &ObjectDescription,
        setups: &[PokeSetup],
        rng: &mut SplitMix64,
        id: u64,
    ) -> Result<u64, SetError> {
        let mut home = region.home();
        // A pusher that cannot pass over the object must not stand where it is put.
        if !setups[0].lift_over {
            let tip = self.pusher_position()?;
            let need = object.circumradius() + setups[0].pusher_radius + 0.01;
            let d = [home[0] - tip[0], home[1] - tip[1]];
            let n = d[0].hypot(d[1]);
            if n < need && tip[2] < object.height() + 0.01 {
                let u = if n > 1e-6 { [d[0] / n, d[1] / n] } else { [1.0, 0.0] };
                home = [
                    (tip[0] + u[0] * need).clamp(region.min[0], region.max[0]),
                    (tip[1] + u[1] * need).clamp(region.min[1], region.max[1]),
                ];
            }
        }
        let pose = [home[0], home[1], rng.uniform(-PI, PI)];
        if self.by_hand.is_some() {
            return self.wait_placed(pose, region);
        }
        let reply = self.set.reset_object(SimReset { request_id: id, object_pose: pose })?;
        if reply.accepted != 1 {
            return Err(SetError::ResetRefused { pose });
        }
        self.poses.settle.clear();
        self.poses.settled = None;
        self.poses.last_known = Some(pose);
        Ok(reply.tick * 1_000_000)
    }

    /// Realtime: asks a person to put the object at `pose` (robot frame;
    /// printed in the table's frame, [`PLACE_REQUEST`]) and waits until
    /// perception sees it settled and steady for [`PLACED_STEADY_NS`] of
    /// robot time inside `region`, wherever exactly it was put. Returns
    /// the robot time from which it stood steady, ns.
    pub fn wait_placed(&mut self, pose: [f64; 3], region: &Region) -> Result<u64, SetError> {
        let table = self.by_hand.as_ref().map_or(pose, |h| (h.to_table)(pose));
        println!(
            "{PLACE_REQUEST} [x, y, heading] = [{:.4}, {:.4}, {:.4}] (table frame, m, m, rad; robot frame [{:.4}, {:.4}]); waiting until it is seen settled for {:.1} s inside the pokeable region x {:.3}..{:.3} m, y {:.3}..{:.3} m (robot frame)",
            table[0],
            table[1],
            table[2],
            pose[0],
            pose[1],
            PLACED_STEADY_NS as f64 * 1e-9,
            region.min[0],
            region.max[0],
            region.min[1],
            region.max[1]
        );
        let wall = Instant::now();
        let after = self.poses.latest_t_ns;
        self.poses.settle.clear();
        self.poses.settled = None;
        let mut steady: Option<(u64, [f64; 3])> = None;
        loop {
            self.set.check()?;
            // One estimate at a time: steadiness is judged on every frame.
            let set = &mut self.set;
            let mut once = true;
            while self.poses.poll(|| if std::mem::take(&mut once) { set.receive_pose() } else { None }) {
                once = true;
                let now = self.poses.latest_t_ns;
                steady = match (self.poses.settled, steady) {
                    (Some(p), _) if now <= after || !region.contains([p[0], p[1]]) => None,
                    (Some(p), Some((t0, p0)))
                        if (p[0] - p0[0]).hypot(p[1] - p0[1]) <= PLACED_STEADY_TOL
                            && learner::angles::wrap_pi(p[2] - p0[2]).abs() <= PLACED_STEADY_TOL_RAD =>
                    {
                        if now >= t0 + PLACED_STEADY_NS {
                            println!("{PLACED_LINE} [{:.4}, {:.4}, {:.4}] (robot frame, m, m, rad)", p[0], p[1], p[2]);
                            self.poses.last_known = Some(p);
                            return Ok(t0);
                        }
                        Some((t0, p0))
                    }
                    (Some(p), _) => Some((now, p)),
                    (None, _) => None,
                };
            }
            if wall.elapsed() > Duration::from_secs(PLACED_TIMEOUT_S) {
                return Err(SetError::WallTimeout { what: "the object was not placed and seen settled".into(), seconds: PLACED_TIMEOUT_S });
            }
            self.pace()?;
        }
    }

    /// Follows the poke's phases until it is done or aborted, reading poses on the way.
    pub fn follow(&mut self, poke_id: u64) -> Result<Outcome, SetError> {
        self.follow_watching(poke_id, |_| false).map(|(outcome, _)| outcome)
    }

    /// [`Session::follow`], showing `watch` every valid pose perceived during
    /// the push: when it says so, the push is ended there (a `PokeCut`). Also
    /// returns whether a cut was delivered.
    ///
    /// Paced, the watch sees each frame's pose at the tick perception's result
    /// is delivered (one frame period after its exposure), and the controller
    /// takes a cut on the next tick: the reaction is the same in every run.
    pub fn follow_watching(
        &mut self,
        poke_id: u64,
        mut watch: impl FnMut(&PoseSample) -> bool,
    ) -> Result<(Outcome, bool), SetError> {
        let wall = Instant::now();
        let mut pushing_since: Option<u64> = None;
        let mut cut = false;
        loop {
            self.set.check()?;
            let seen = self.poses.samples.len();
            self.poll_poses();
            if let Some(t0) = pushing_since {
                if !cut && self.poses.samples[seen..].iter().any(|s| s.valid && s.t_ns >= t0 && watch(s)) {
                    cut = self.set.cut_poke(poke_id);
                }
            }
            while let Some(s) = self.set.receive_poke_status() {
                if s.poke_id != poke_id {
                    continue;
                }
                match PokePhase::from_code(s.phase) {
                    Some(PokePhase::Push) => pushing_since = Some(s.push_start_ns),
                    Some(PokePhase::Retract) => pushing_since = None,
                    Some(PokePhase::Done) => return Ok((Outcome::Done(s), cut)),
                    Some(PokePhase::Aborted) => return Ok((Outcome::Aborted(s), cut)),
                    _ => {}
                }
            }
            if wall.elapsed() > Duration::from_secs(WALL_TIMEOUT_S) {
                return Err(SetError::WallTimeout { what: format!("poke {poke_id} not done"), seconds: WALL_TIMEOUT_S });
            }
            self.pace()?;
        }
    }

    /// Waits for the settled pose after the push and measures the response.
    pub fn measure(
        &mut self,
        c: &mut Ctx,
        status: &PokeStatus,
        status_pose: [f64; 3],
        travel: f64,
        cfg: &MeasureConfig,
    ) -> Result<Result<PokeMeasurement, MeasureError>, SetError> {
        let wall = Instant::now();
        let mut deadline = status.push_end_ns.max(self.robot_now_ns()) + AFTER_TIMEOUT_NS;
        let mut park_at = self.robot_now_ns() + PARK_AFTER_NS;
        let mut parks = 0;
        let mut fresh = true;
        loop {
            if parks < 2 && self.robot_now_ns() > park_at {
                let latest = self.poses.samples.iter().rev().find(|s| s.valid).map(|s| s.pose).unwrap_or(status_pose);
                c.park_attempt(self, Some(latest), parks)?;
                parks += 1;
                park_at = self.robot_now_ns() + PARK_AFTER_NS;
                deadline = self.robot_now_ns() + AFTER_TIMEOUT_NS;
            }
            if fresh {
                let m = PokeMeasurement::from_samples(&self.poses.samples, status.push_start_ns, status.push_end_ns, travel, cfg);
                match m {
                    Err(MeasureError::NotSettledAfter { .. }) if self.robot_now_ns() < deadline => {}
                    other => return Ok(other),
                }
            }
            self.set.check()?;
            fresh = self.poll_poses();
            if !fresh && self.robot_now_ns() >= deadline {
                fresh = true;
            }
            if wall.elapsed() > Duration::from_secs(WALL_TIMEOUT_S) {
                return Err(SetError::WallTimeout {
                    what: format!("robot time did not advance {} s past the push end", AFTER_TIMEOUT_NS / 1_000_000_000),
                    seconds: WALL_TIMEOUT_S,
                });
            }
            self.pace()?;
        }
    }

    /// Sends the poke `g` with `tool` at `speed` as request `poke_id`.
    pub fn send_poke(&mut self, g: &PokeGeometry, tool: usize, speed: f64, poke_id: u64) -> Result<PokeReply, SetError> {
        let mut req = PokeRequest {
            poke_id,
            tool: tool as u32,
            start: g.start,
            direction: g.direction,
            push_length: g.push_length,
            speed,
            push_height: g.push_height,
            approach_height: g.approach_height,
            n_via: g.via.len() as u32,
            ..PokeRequest::default()
        };
        for (k, v) in g.via.iter().enumerate() {
            req.via[k] = *v;
        }
        self.poses.trim_before(self.poses.latest_t_ns.saturating_sub(2_000_000_000));
        self.set.send_poke(req)
    }
}

/// The names of the quality flags set in `flags` ("VALID|NO_CONTACT"; "-" if none).
pub fn flag_names(flags: u32) -> String {
    use learner::quality;
    let names = [
        (quality::VALID, "VALID"),
        (quality::MARKER_LOST, "MARKER_LOST"),
        (quality::NO_CONTACT, "NO_CONTACT"),
        (quality::OUT_OF_REACH, "OUT_OF_REACH"),
        (quality::ABORTED, "ABORTED"),
    ];
    let v: Vec<&str> = names.iter().filter(|(b, _)| flags & b != 0).map(|(_, n)| *n).collect();
    if v.is_empty() { "-".into() } else { v.join("|") }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::VecDeque;

    /// A scripted running set: the joint-state tick advances with each
    /// permit; poke statuses come from a queue.
    #[derive(Default)]
    struct Script {
        tick: u64,
        parks: Vec<u64>,
        statuses: VecDeque<PokeStatus>,
        cuts: Vec<u64>,
        poses: VecDeque<ObjectPoseEstimate>,
    }

    impl crate::StepControl for Script {
        fn latest_state(&mut self) -> Option<JointState> {
            Some(JointState { tick: self.tick, ..JointState::default() })
        }
        fn park_at(&mut self, tick: u64, _: Duration) -> Result<JointState, poke_runtime::client::ClientError> {
            self.parks.push(tick);
            self.tick = tick;
            Ok(JointState { tick, ..JointState::default() })
        }
        fn hold_at(&mut self, _: u64) {}
        fn release(&mut self) {}
    }

    impl RunningSet for Script {
        fn check(&mut self) -> Result<(), SetError> {
            Ok(())
        }
        fn receive_pose(&mut self) -> Option<ObjectPoseEstimate> {
            self.poses.pop_front()
        }
        fn receive_poke_status(&mut self) -> Option<PokeStatus> {
            // One status per frame period.
            if self.parks.len() >= 1 { self.statuses.pop_front() } else { None }
        }
        fn send_poke(&mut self, req: PokeRequest) -> Result<PokeReply, SetError> {
            Ok(PokeReply { poke_id: req.poke_id, accepted: 1, ..PokeReply::default() })
        }
        fn cut_poke(&mut self, poke_id: u64) -> bool {
            self.cuts.push(poke_id);
            true
        }
        fn reset_object(&mut self, req: SimReset) -> Result<SimResetReply, SetError> {
            Ok(SimResetReply { request_id: req.request_id, accepted: 1, ..SimResetReply::default() })
        }
        fn controller_status(&mut self) -> Option<ControllerStatus> {
            None
        }
        fn new_goal_id(&mut self) -> u64 {
            1
        }
        fn send_goal(&mut self, _: &PusherGoal) -> Result<(), poke_runtime::client::ClientError> {
            Ok(())
        }
        fn poll_goal(&mut self, _: u64) -> Option<Result<(), poke_runtime::client::ClientError>> {
            Some(Ok(()))
        }
    }

    fn status(poke_id: u64, phase: PokePhase) -> PokeStatus {
        PokeStatus { poke_id, phase: phase.code(), ..PokeStatus::default() }
    }

    #[test]
    fn a_followed_poke_ends_with_its_own_done_status_paced_a_frame_at_a_time() {
        let mut set = Script::default();
        set.statuses.extend([status(7, PokePhase::Done), status(3, PokePhase::Push), status(3, PokePhase::Done)]);
        let mut s = Session::new(set, true, &MeasureConfig::default()).unwrap();
        match s.follow(3).unwrap() {
            Outcome::Done(st) => assert_eq!(st.poke_id, 3),
            Outcome::Aborted(_) => panic!("the poke was done, not aborted"),
        }
        // Paced: the simulator was parked at multiples of the default frame period.
        assert!(!s.set.parks.is_empty());
        assert!(s.set.parks.iter().enumerate().all(|(k, &t)| t == (k as u64 + 1) * DEFAULT_FRAME_TICKS), "{:?}", s.set.parks);
        assert!(s.set.cuts.is_empty(), "no watch, no cut");
    }

    fn pose_at(k: u64, xy: [f64; 2]) -> ObjectPoseEstimate {
        ObjectPoseEstimate {
            stamp: Stamp { t_ns: 1_000_000_000 + k * 33_000_000, seq: k },
            valid: 1,
            pose: [xy[0], xy[1], 0.2],
            ..ObjectPoseEstimate::default()
        }
    }

    #[test]
    fn an_object_placed_by_hand_counts_once_seen_settled_and_steady_inside_the_region() {
        let region = Region { min: [-0.1, -0.1], max: [0.1, 0.1] };
        let mut set = Script::default();
        // Set down outside the region, then moved inside, briefly nudged,
        // then left alone: 30 Hz frames.
        let mut k = 0;
        let mut push = |set: &mut Script, n: u64, xy: [f64; 2]| {
            for _ in 0..n {
                set.poses.push_back(pose_at(k, xy));
                k += 1;
            }
        };
        push(&mut set, 60, [0.2, 0.0]);
        push(&mut set, 20, [0.05, 0.02]);
        push(&mut set, 20, [0.06, 0.02]);
        push(&mut set, 60, [0.06, 0.021]);
        let hand = ByHand { to_table: Box::new(|p| [p[0] + 1.0, p[1], p[2]]) };
        let mut s = Session::realtime(set, &MeasureConfig::default(), hand).unwrap();
        let t0 = s.wait_placed([0.0, 0.0, 0.0], &region).unwrap();
        // Steady from the first settled window at [0.06, 0.02] (its fifth
        // frame; the 1 mm drift after is within the tolerance), returned
        // 1 s of frames later.
        let first_steady = 1_000_000_000 + (80 + 4) * 33_000_000;
        assert_eq!(t0, first_steady);
        assert!(s.poses.latest_t_ns >= t0 + PLACED_STEADY_NS && s.poses.latest_t_ns < t0 + PLACED_STEADY_NS + 34_000_000);
        assert_eq!(s.poses.last_known.map(|p| (p[0] * 1e3).round()), Some(60.0));
        assert!(s.set.parks.is_empty(), "realtime: no step permits");
    }

    #[test]
    fn an_aborted_poke_is_reported_as_aborted() {
        let mut set = Script::default();
        set.statuses.extend([status(5, PokePhase::Aborted)]);
        let mut s = Session::new(set, true, &MeasureConfig::default()).unwrap();
        assert!(matches!(s.follow(5).unwrap(), Outcome::Aborted(st) if st.poke_id == 5));
    }
}
