//! The poke primitive as a state machine that runs inside the 1 kHz loop.
//!
//! A poke ([`PokeRequest`]) is executed in phases: approach above the start
//! point, descend beside the object to the push height, push at constant
//! speed along the commanded direction, retract straight up, done. Each phase
//! is a [`PolylineTrajectory`]; [`PokeExecutor::step`] returns the task target
//! for the current tick. Fixed-size storage only: no allocation per tick.

use core::fmt;
use nalgebra::Vector3;
use poke_contract::{PokePhase, PokeReply, PokeRejection, PokeRequest};
use poke_description::RobotDescription;
use poke_kinematics::PolylineTrajectory;

/// Longest push, m.
pub const MAX_PUSH_LENGTH: f64 = 0.15;

/// Why a poke request was refused.
///
/// Its message names the field, the value and the allowed range (the
/// `Display` below; `thiserror` derives the rest).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub struct PokeError {
    /// The contract's reason code.
    pub reason: PokeRejection,
    /// The offending value.
    pub value: f64,
    /// The allowed limit.
    pub limit: f64,
}

impl PokeError {
    /// The reply that reports this error for `poke_id`.
    pub fn to_reply(&self, poke_id: u64) -> PokeReply {
        PokeReply { poke_id, accepted: 0, reason: self.reason.code(), value: self.value, limit: self.limit }
    }
}

impl fmt::Display for PokeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (field, allowed) = match self.reason {
            PokeRejection::NotFinite => ("a field", "finite numbers".to_string()),
            PokeRejection::Direction => ("|direction|", "0.99..1.01".to_string()),
            PokeRejection::PushLength => ("push_length", format!("(0, {}] m", self.limit)),
            PokeRejection::Speed => ("speed", format!("(0, {}] m/s", self.limit)),
            PokeRejection::Unreachable => ("start/end", "inside the tool's reachable box".to_string()),
            PokeRejection::Tool => ("tool", format!("0..{}", self.limit)),
            PokeRejection::Heights => ("approach_height", "above push_height, inside the reachable box".to_string()),
            PokeRejection::ViaCount => ("n_via", "0..=4".to_string()),
            other => return write!(f, "poke refused: {other:?}"),
        };
        write!(f, "{field} = {}: allowed {allowed}", self.value)
    }
}

fn err(reason: PokeRejection, value: f64, limit: f64) -> PokeError {
    PokeError { reason, value, limit }
}

/// Checks a poke request against the robot description.
pub fn validate_poke(desc: &RobotDescription, req: &PokeRequest) -> Result<(), PokeError> {
    let values = [
        req.start[0],
        req.start[1],
        req.direction[0],
        req.direction[1],
        req.push_length,
        req.speed,
        req.push_height,
        req.approach_height,
    ];
    if let Some(v) = values.iter().find(|v| !v.is_finite()) {
        return Err(err(PokeRejection::NotFinite, *v, 0.0));
    }
    if req.n_via > 4 {
        return Err(err(PokeRejection::ViaCount, req.n_via as f64, 4.0));
    }
    if let Some(v) = req.via[..req.n_via as usize].iter().flatten().find(|v| !v.is_finite()) {
        return Err(err(PokeRejection::NotFinite, *v, 0.0));
    }
    let tool = desc.tools.get(req.tool as usize).ok_or(err(
        PokeRejection::Tool,
        req.tool as f64,
        desc.tools.len() as f64,
    ))?;
    let norm = (req.direction[0].powi(2) + req.direction[1].powi(2)).sqrt();
    if !(0.99..=1.01).contains(&norm) {
        return Err(err(PokeRejection::Direction, norm, 1.0));
    }
    if !(req.push_length > 0.0 && req.push_length <= MAX_PUSH_LENGTH) {
        return Err(err(PokeRejection::PushLength, req.push_length, MAX_PUSH_LENGTH));
    }
    let max_speed = desc.control.max_tip_speed;
    if !(req.speed > 0.0 && req.speed <= max_speed) {
        return Err(err(PokeRejection::Speed, req.speed, max_speed));
    }
    if req.approach_height <= req.push_height
        || req.push_height < tool.reach_min[2]
        || req.approach_height > tool.reach_max[2]
    {
        return Err(err(PokeRejection::Heights, req.approach_height, tool.reach_max[2]));
    }
    let end = [req.start[0] + req.direction[0] * req.push_length, req.start[1] + req.direction[1] * req.push_length];
    for p in req.via[..req.n_via as usize].iter().copied().chain([req.start, end]) {
        for k in 0..2 {
            if p[k] < tool.reach_min[k] || p[k] > tool.reach_max[k] {
                return Err(err(PokeRejection::Unreachable, p[k], if p[k] < tool.reach_min[k] { tool.reach_min[k] } else { tool.reach_max[k] }));
            }
        }
    }
    Ok(())
}

/// The target of one tick of a poke.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PokeStep {
    /// Tip position target, `world`, m.
    pub position: Vector3<f64>,
    /// Tip velocity feed-forward, m/s.
    pub velocity: Vector3<f64>,
    /// The phase this tick belongs to.
    pub phase: PokePhase,
    /// True on the first tick of a phase (publish a status).
    pub changed: bool,
}

/// Executes one poke, tick by tick.
#[derive(Debug, Clone)]
pub struct PokeExecutor {
    request: PokeRequest,
    phase: PokePhase,
    trajectory: PolylineTrajectory,
    phase_start_tick: u64,
    travel_speed: f64,
    push_start_tick: u64,
    push_end_tick: u64,
    changed: bool,
}

impl PokeExecutor {
    /// Starts a (validated) poke from the current tip position at `tick`.
    /// `travel_speed` is the speed of the approach, descent and retraction.
    pub fn start(request: &PokeRequest, tip: Vector3<f64>, travel_speed: f64, tick: u64) -> Result<Self, PokeError> {
        let z = request.approach_height;
        // Up first, then through the client's via points (around the
        // object), then over the start.
        let mut points: heapless::Vec<Vector3<f64>, 6> = heapless::Vec::new();
        let _ = points.push(Vector3::new(tip.x, tip.y, tip.z.max(z)));
        for v in &request.via[..(request.n_via as usize).min(4)] {
            let _ = points.push(Vector3::new(v[0], v[1], z));
        }
        let _ = points.push(Vector3::new(request.start[0], request.start[1], z));
        let trajectory = PolylineTrajectory::new(tip, &points, travel_speed)
            .map_err(|_| err(PokeRejection::NotFinite, travel_speed, 0.0))?;
        Ok(PokeExecutor {
            request: *request,
            phase: PokePhase::Approach,
            trajectory,
            phase_start_tick: tick,
            travel_speed,
            push_start_tick: 0,
            push_end_tick: 0,
            changed: true,
        })
    }

    /// The request being executed.
    pub fn request(&self) -> &PokeRequest {
        &self.request
    }

    /// Current phase.
    pub fn phase(&self) -> PokePhase {
        self.phase
    }

    /// Tick at which the push phase began and ended (0 before).
    pub fn push_ticks(&self) -> (u64, u64) {
        (self.push_start_tick, self.push_end_tick)
    }

    fn point(&self, xy: [f64; 2], z: f64) -> Vector3<f64> {
        Vector3::new(xy[0], xy[1], z)
    }

    fn enter(&mut self, phase: PokePhase, from: Vector3<f64>, to: Vector3<f64>, speed: f64, tick: u64) {
        self.phase = phase;
        self.phase_start_tick = tick;
        self.changed = true;
        // Both points are finite and the speed positive (validated), so this cannot fail.
        if let Ok(t) = PolylineTrajectory::new(from, &[to], speed) {
            self.trajectory = t;
        }
    }

    /// Ends the push at `tick` where its target is (a [`poke_contract::PokeCut`]):
    /// the poke retracts from there. Returns whether it was in its push
    /// phase (otherwise nothing changes).
    pub fn cut(&mut self, tick: u64) -> bool {
        if self.phase != PokePhase::Push {
            return false;
        }
        let t = (tick.saturating_sub(self.phase_start_tick)) as f64 * 1e-3;
        let (here, _, _) = self.trajectory.sample(t);
        let up = Vector3::new(here.x, here.y, self.request.approach_height);
        self.push_end_tick = tick;
        self.enter(PokePhase::Retract, here, up, self.travel_speed * 0.5, tick);
        true
    }

    /// The target for `tick`; advances the phase when the current one is complete.
    pub fn step(&mut self, tick: u64) -> PokeStep {
        let r = self.request;
        let end_xy = [r.start[0] + r.direction[0] * r.push_length, r.start[1] + r.direction[1] * r.push_length];
        let t = (tick.saturating_sub(self.phase_start_tick)) as f64 * 1e-3;
        let (_, _, done) = self.trajectory.sample(t);
        if done {
            match self.phase {
                PokePhase::Approach => {
                    let from = self.point(r.start, r.approach_height);
                    let to = self.point(r.start, r.push_height);
                    self.enter(PokePhase::Descend, from, to, self.travel_speed * 0.5, tick);
                }
                PokePhase::Descend => {
                    let from = self.point(r.start, r.push_height);
                    let to = self.point(end_xy, r.push_height);
                    self.push_start_tick = tick;
                    self.enter(PokePhase::Push, from, to, r.speed, tick);
                }
                PokePhase::Push => {
                    let from = self.point(end_xy, r.push_height);
                    let to = self.point(end_xy, r.approach_height);
                    self.push_end_tick = tick;
                    self.enter(PokePhase::Retract, from, to, self.travel_speed * 0.5, tick);
                }
                PokePhase::Retract => {
                    self.phase = PokePhase::Done;
                    self.changed = true;
                }
                _ => {}
            }
        }
        let t = (tick.saturating_sub(self.phase_start_tick)) as f64 * 1e-3;
        let (position, velocity, _) = self.trajectory.sample(t);
        let changed = self.changed;
        self.changed = false;
        let velocity = if self.phase == PokePhase::Done { Vector3::zeros() } else { velocity };
        PokeStep { position, velocity, phase: self.phase, changed }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::hoap3;
    use poke_kinematics::push_travel;

    fn request(desc: &RobotDescription) -> PokeRequest {
        let t = &desc.tools[0];
        let c = [(t.reach_min[0] + t.reach_max[0]) * 0.5, (t.reach_min[1] + t.reach_max[1]) * 0.5];
        PokeRequest {
            poke_id: 1,
            tool: 0,
            reserved: 0,
            start: [c[0] - 0.02, c[1]],
            direction: [1.0, 0.0],
            push_length: 0.04,
            speed: 0.05,
            push_height: desc.control.pushing_height,
            approach_height: t.reach_max[2],
            n_via: 1,
            reserved2: 0,
            via: [[c[0] - 0.04, c[1] + 0.03], [0.0; 2], [0.0; 2], [0.0; 2]],
        }
    }

    #[test]
    fn a_poke_goes_through_every_phase_and_pushes_at_constant_speed_on_the_line() {
        let desc = hoap3();
        let req = request(&desc);
        validate_poke(&desc, &req).unwrap();
        let tip = Vector3::new(req.start[0] - 0.02, req.start[1] + 0.03, 0.02);
        let mut ex = PokeExecutor::start(&req, tip, 0.1, 100).unwrap();
        let mut phases = Vec::new();
        let mut push_speeds = Vec::new();
        for tick in 100..20_000 {
            let s = ex.step(tick);
            if s.changed {
                phases.push(s.phase);
            }
            if s.phase == PokePhase::Push {
                // On the push line, at push height.
                assert!((s.position.y - req.start[1]).abs() < 1e-9);
                assert!((s.position.z - req.push_height).abs() < 1e-9);
                push_speeds.push(s.velocity.norm());
            }
            if s.phase == PokePhase::Done {
                break;
            }
        }
        assert_eq!(
            phases,
            vec![PokePhase::Approach, PokePhase::Descend, PokePhase::Push, PokePhase::Retract, PokePhase::Done]
        );
        let (a, b) = ex.push_ticks();
        let push_s = (b - a) as f64 * 1e-3;
        // 4 cm at 5 cm/s: 0.8 s plus the short acceleration phases.
        assert!((0.8..1.0).contains(&push_s), "push took {push_s} s");
        let mid = &push_speeds[push_speeds.len() / 4..push_speeds.len() * 3 / 4];
        assert!(mid.iter().all(|v| (v - 0.05).abs() < 1e-9), "push speed not constant in mid-push");
    }

    #[test]
    fn a_cut_ends_the_push_where_the_pusher_is_and_retracts_from_there() {
        let desc = hoap3();
        let req = request(&desc);
        let tip = Vector3::new(req.start[0], req.start[1], req.approach_height);
        let mut ex = PokeExecutor::start(&req, tip, 0.1, 0).unwrap();
        let mut tick = 0;
        while ex.step(tick).phase != PokePhase::Push {
            assert!(!ex.cut(tick), "no cut outside the push");
            tick += 1;
        }
        // 0.3 s into the 0.8 s push (4 cm at 5 cm/s).
        let cut_at = tick + 300;
        let mut at_cut = Vector3::zeros();
        let mut phases = vec![PokePhase::Push];
        for t in tick + 1..tick + 20_000 {
            if t == cut_at {
                at_cut = ex.step(t).position;
                assert!(ex.cut(t));
            }
            let s = ex.step(t);
            if s.changed {
                phases.push(s.phase);
            }
            if s.phase == PokePhase::Retract {
                assert!((s.position.xy() - at_cut.xy()).norm() < 1e-3, "straight up from the cut");
            }
            if s.phase == PokePhase::Done {
                break;
            }
        }
        assert_eq!(phases, vec![PokePhase::Push, PokePhase::Retract, PokePhase::Done]);
        let (a, b) = ex.push_ticks();
        assert_eq!(b, cut_at);
        let pushed = (at_cut.xy() - nalgebra::Vector2::new(req.start[0], req.start[1])).norm();
        assert!((0.01..0.02).contains(&pushed), "{pushed} m of 0.04 pushed in {} ms", b - a);
        // The client's reading of it from the push phase's duration.
        let read = push_travel(req.push_length, req.speed, (b - a) as f64 * 1e-3);
        assert!((read - pushed).abs() < 1e-9, "{read} vs {pushed}");
        assert!((push_travel(0.04, 0.05, 10.0) - 0.04).abs() < 1e-12, "a finished push went its whole length");
        assert!(!ex.cut(b + 1), "a finished push is not cut again");
    }

    #[test]
    fn bad_pokes_are_refused_naming_the_field() {
        let desc = hoap3();
        let good = request(&desc);
        let cases = [
            (PokeRequest { speed: f64::NAN, ..good }, PokeRejection::NotFinite),
            (PokeRequest { direction: [2.0, 0.0], ..good }, PokeRejection::Direction),
            (PokeRequest { push_length: 0.5, ..good }, PokeRejection::PushLength),
            (PokeRequest { speed: 10.0, ..good }, PokeRejection::Speed),
            (PokeRequest { start: [3.0, 0.0], ..good }, PokeRejection::Unreachable),
            (PokeRequest { tool: 7, ..good }, PokeRejection::Tool),
            (PokeRequest { approach_height: good.push_height - 0.01, ..good }, PokeRejection::Heights),
            (PokeRequest { n_via: 5, ..good }, PokeRejection::ViaCount),
            (PokeRequest { via: [[9.0, 9.0]; 4], ..good }, PokeRejection::Unreachable),
        ];
        for (req, reason) in cases {
            let e = validate_poke(&desc, &req).unwrap_err();
            assert_eq!(e.reason, reason);
            assert!(!e.to_string().is_empty());
        }
    }
}
