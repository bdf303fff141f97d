//! Pokes the robot did not command, recovered from what perception sees.
//!
//! Someone else (a human demonstrator; in the simulation a scripted external
//! pusher) pushes the object with a stick that carries a colour marker.
//! Perception reports the object's pose and the stick's position on the table
//! plane at camera rate. [`ObservedPokeDetector`] turns the two streams into
//! poke records, with no knowledge of who pushed or how:
//!
//! 1. **contact** begins when the stick, moving faster than `min_speed`,
//!    comes within `pusher_radius + contact_tolerance` of the object's
//!    perceived outline, and ends when it leaves that band (or stops);
//! 2. the **point of contact** `phi` is the angle of the boundary point
//!    nearest the stick where contact began, in the object frame at the
//!    settled pose before the poke; the **angle of contact** `alpha` is the
//!    angle from the inward normal there to the stick's mean direction of
//!    travel during contact;
//! 3. the **response** is the settled pose after the poke minus the one
//!    before, in the object frame, divided by the stick's travel during
//!    contact ([`response_from_poses`]), exactly as for commanded pokes.
//!
//! The records carry [`Source::Observed`].

use crate::footprint::boundary_point;
use poke_numeric::inside_convex;
use crate::measure::{response_from_poses, MeasureConfig, MeasureError, PoseSample, SettleDetector};
use crate::record::{quality, PokeRecord, Source};
use core::f64::consts::{PI, TAU};

/// Thresholds of the detector.
#[derive(Debug, Clone, PartialEq)]
pub struct ObserverConfig {
    /// Radius of the demonstrator's stick at the table, m.
    pub pusher_radius: f64,
    /// Extra distance within which the stick counts as touching, m
    /// (perception's position noise).
    pub contact_tolerance: f64,
    /// Least stick speed during a push, m/s.
    pub min_speed: f64,
    /// Least stick travel in contact for a poke to be recorded, m.
    pub min_travel: f64,
    /// The settle detection before and after the poke.
    pub settle: MeasureConfig,
}

impl Default for ObserverConfig {
    fn default() -> Self {
        ObserverConfig {
            pusher_radius: 0.005,
            contact_tolerance: 0.004,
            min_speed: 0.01,
            min_travel: 0.005,
            settle: MeasureConfig::default(),
        }
    }
}

/// The demonstrator's stick as perception reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StickSample {
    /// Exposure time, ns.
    pub t_ns: u64,
    /// True if the stick's marker was seen.
    pub valid: bool,
    /// Position on the table plane, `world`, m.
    pub xy: [f64; 2],
}

#[derive(Debug, Clone)]
enum State {
    /// Waiting for contact; the last settled pose is kept.
    Idle,
    /// In contact since `start_ns`.
    Contact { start_ns: u64, last_ns: u64, before: [f64; 3], first: [f64; 2], last: [f64; 2], travel: f64, lost: bool, outside: u32 },
    /// Contact ended; waiting for the object to settle.
    After { start_ns: u64, end_ns: u64, before: [f64; 3], first: [f64; 2], last: [f64; 2], travel: f64, lost: bool },
}

/// Detects pokes in the perceived object and stick streams (see the module docs).
#[derive(Debug, Clone)]
pub struct ObservedPokeDetector {
    object: String,
    vertices: Vec<[f64; 2]>,
    cfg: ObserverConfig,
    settle: SettleDetector,
    settled: Option<[f64; 3]>,
    latest: Option<PoseSample>,
    prev_stick: Option<StickSample>,
    state: State,
}

fn to_local(pose: [f64; 3], p: [f64; 2]) -> [f64; 2] {
    let (s, c) = pose[2].sin_cos();
    let d = [p[0] - pose[0], p[1] - pose[1]];
    [c * d[0] + s * d[1], -s * d[0] + c * d[1]]
}

/// Nearest point of the polygon's boundary to `p` (all in one frame).
fn nearest_on_boundary(poly: &[[f64; 2]], p: [f64; 2]) -> ([f64; 2], f64) {
    let mut best = ([0.0, 0.0], f64::INFINITY);
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let e = [b[0] - a[0], b[1] - a[1]];
        let l2 = e[0] * e[0] + e[1] * e[1];
        let t = if l2 > 0.0 { (((p[0] - a[0]) * e[0] + (p[1] - a[1]) * e[1]) / l2).clamp(0.0, 1.0) } else { 0.0 };
        let q = [a[0] + t * e[0], a[1] + t * e[1]];
        let d = (p[0] - q[0]).hypot(p[1] - q[1]);
        if d < best.1 {
            best = (q, d);
        }
    }
    best
}

impl ObservedPokeDetector {
    /// A detector for `object` with this footprint (object frame, convex,
    /// counter-clockwise). Fails if the settle thresholds are invalid.
    pub fn new(object: &str, vertices: &[[f64; 2]], cfg: ObserverConfig) -> Result<Self, MeasureError> {
        let settle = SettleDetector::new(&cfg.settle)?;
        Ok(ObservedPokeDetector {
            object: object.to_string(),
            vertices: vertices.to_vec(),
            cfg,
            settle,
            settled: None,
            latest: None,
            prev_stick: None,
            state: State::Idle,
        })
    }

    /// Distance from the stick centre to the object's outline (negative inside).
    fn clearance(&self, pose: [f64; 3], p: [f64; 2]) -> f64 {
        let local = to_local(pose, p);
        let (_, d) = nearest_on_boundary(&self.vertices, local);
        if inside_convex(local, &self.vertices) { -d } else { d }
    }

    /// Feeds one object pose; returns a poke when one is complete.
    pub fn push_pose(&mut self, s: PoseSample) -> Option<PokeRecord> {
        let settled = self.settle.push(s);
        if s.valid {
            self.latest = Some(s);
        } else if let State::Contact { lost, .. } = &mut self.state {
            *lost = true;
        }
        match self.state.clone() {
            State::Idle => {
                if settled.is_some() {
                    self.settled = settled;
                }
                None
            }
            State::Contact { .. } => None,
            State::After { start_ns, end_ns, before, first, last, travel, lost } => {
                let after = settled?;
                if s.t_ns < end_ns + self.cfg.settle.after_delay_ns {
                    return None;
                }
                self.state = State::Idle;
                self.settled = Some(after);
                Some(self.record(start_ns, end_ns, before, after, first, last, travel, lost))
            }
        }
    }

    /// Feeds one stick position; may end a contact (the poke is returned by
    /// a later [`push_pose`](Self::push_pose) once the object has settled).
    pub fn push_stick(&mut self, s: StickSample) {
        let prev = self.prev_stick.replace(s);
        let Some(pose) = self.latest.map(|p| p.pose) else { return };
        let speed = match prev {
            Some(p) if p.valid && s.valid && s.t_ns > p.t_ns => {
                (s.xy[0] - p.xy[0]).hypot(s.xy[1] - p.xy[1]) / ((s.t_ns - p.t_ns) as f64 * 1e-9)
            }
            _ => 0.0,
        };
        let band = self.cfg.pusher_radius + self.cfg.contact_tolerance;
        let touching = s.valid && self.clearance(pose, s.xy) <= band;
        match &mut self.state {
            State::Idle => {
                if touching && speed >= self.cfg.min_speed {
                    if let Some(before) = self.settled {
                        // The band is wider than the stick: the contact itself
                        // begins about `clearance - radius` further on, and
                        // about `lead / speed` later.
                        let lead = (self.clearance(pose, s.xy) - self.cfg.pusher_radius).max(0.0);
                        let start_ns = s.t_ns + (lead / speed * 1e9) as u64;
                        self.state =
                            State::Contact { start_ns, last_ns: start_ns, before, first: s.xy, last: s.xy, travel: -lead, lost: false, outside: 0 };
                    }
                }
            }
            State::Contact { start_ns, last_ns, before, first, last, travel, lost, outside } => {
                if touching && speed >= self.cfg.min_speed {
                    *travel += (s.xy[0] - last[0]).hypot(s.xy[1] - last[1]);
                    *last = s.xy;
                    *last_ns = s.t_ns;
                    *outside = 0;
                } else {
                    *outside += 1;
                }
                if *outside >= 2 {
                    let st = State::After {
                        start_ns: *start_ns,
                        // The contact ended at the last touching sample (the
                        // two after it only confirm it).
                        end_ns: *last_ns,
                        before: *before,
                        first: *first,
                        last: *last,
                        travel: travel.max(0.0),
                        lost: *lost,
                    };
                    self.settle.clear();
                    self.state = st;
                }
            }
            State::After { .. } => {}
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn record(
        &self,
        start_ns: u64,
        end_ns: u64,
        before: [f64; 3],
        after: [f64; 3],
        first: [f64; 2],
        last: [f64; 2],
        travel: f64,
        lost: bool,
    ) -> PokeRecord {
        // Point of contact: the boundary point nearest to where contact began.
        let local = to_local(before, first);
        let (q, _) = nearest_on_boundary(&self.vertices, local);
        let phi = q[1].atan2(q[0]).rem_euclid(TAU).min(TAU - 1e-12);
        // Angle of contact: from the inward normal to the mean direction of travel.
        let d = to_local([0.0, 0.0, before[2]], [last[0] - first[0], last[1] - first[1]]);
        let (alpha, ok_dir) = match boundary_point(&self.vertices, phi) {
            Some(bp) if d[0].hypot(d[1]) > 0.0 => {
                let n = bp.inward_normal;
                let a = (n[0] * d[1] - n[1] * d[0]).atan2(n[0] * d[0] + n[1] * d[1]);
                (if a <= -PI { PI } else { a }, true)
            }
            _ => (0.0, false),
        };
        let secs = (end_ns.saturating_sub(start_ns)) as f64 * 1e-9;
        let speed = if secs > 0.0 { travel / secs } else { 0.0 };
        let enough = travel >= self.cfg.min_travel && ok_dir && speed > 0.0;
        let response = if enough { response_from_poses(before, after, travel) } else { [f64::NAN; 3] };
        let mut flags = if enough { quality::VALID } else { 0 };
        if lost {
            flags |= quality::MARKER_LOST;
        }
        PokeRecord {
            object: self.object.clone(),
            phi,
            alpha,
            speed: if speed > 0.0 { speed } else { f64::NAN },
            push_length: travel,
            vx: response[0],
            vy: response[1],
            omega: response[2],
            flags,
            t_start_ns: start_ns,
            t_end_ns: end_ns.max(start_ns),
            source: Source::Observed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SQ: [[f64; 2]; 4] = [[-0.045, -0.045], [0.045, -0.045], [0.045, 0.045], [-0.045, 0.045]];

    fn pose(t_ms: u64, p: [f64; 3]) -> PoseSample {
        PoseSample { t_ns: t_ms * 1_000_000, valid: true, pose: p, velocity: [0.0; 3] }
    }

    /// A push along +x into the face at x = -0.045 of a square at the origin,
    /// offset sideways by `y0`, moving it by `shift` over `travel` of stick
    /// travel in contact; 30 Hz streams.
    fn run(y0: f64, heading: f64, shift: [f64; 3]) -> Vec<PokeRecord> {
        let mut d = ObservedPokeDetector::new("square", &SQ, ObserverConfig::default()).unwrap();
        let mut out = Vec::new();
        let r = 0.005;
        let speed = 0.05;
        let (s, c) = heading.sin_cos();
        let world = |l: [f64; 2]| [c * l[0] - s * l[1], s * l[0] + c * l[1]];
        let mut t = 0u64;
        let mut obj = [0.0, 0.0, heading];
        // Settle before.
        for _ in 0..10 {
            d.push_pose(pose(t, obj));
            d.push_stick(StickSample { t_ns: t * 1_000_000, valid: true, xy: world([-0.15, y0]) });
            t += 33;
        }
        // Approach and push: the stick goes from x = -0.10 to -0.045 - r + 0.03 (3 cm in contact).
        let x_touch = -0.045 - r;
        let total = 0.055 + 0.03;
        let steps = (total / speed / 0.033) as usize;
        for k in 0..=steps {
            let x = -0.10 + total * k as f64 / steps as f64;
            let inside = (x - x_touch).max(0.0) / 0.03;
            obj = [shift[0] * inside, shift[1] * inside, heading + shift[2] * inside];
            let w = world([obj[0], obj[1]]);
            d.push_pose(pose(t, [w[0], w[1], obj[2]]));
            d.push_stick(StickSample { t_ns: t * 1_000_000, valid: true, xy: world([x, y0]) });
            t += 33;
        }
        // Retract and settle after.
        let w = world([obj[0], obj[1]]);
        for k in 0..20 {
            if let Some(p) = d.push_pose(pose(t, [w[0], w[1], obj[2]])) {
                out.push(p);
            }
            d.push_stick(StickSample { t_ns: t * 1_000_000, valid: true, xy: world([-0.05 - 0.01 * k as f64, y0]) });
            t += 33;
        }
        out
    }

    #[test]
    fn a_central_push_gives_phi_pi_alpha_zero_and_the_response() {
        let r = run(0.0, 0.3, [0.018, 0.0, 0.0]);
        assert_eq!(r.len(), 1, "{r:?}");
        let p = &r[0];
        assert_eq!(p.source, Source::Observed);
        assert!(p.flags & quality::VALID != 0);
        assert!((p.phi - PI).abs() < 1e-6, "phi {}", p.phi);
        assert!(p.alpha.abs() < 1e-6, "alpha {}", p.alpha);
        // Travel in contact ~3 cm (plus the tolerance band): vx ~ 0.018 / 0.03.
        assert!((p.push_length - 0.03).abs() < 0.006, "travel {}", p.push_length);
        assert!((p.vx - 0.6).abs() < 0.12 && p.vy.abs() < 1e-6, "{p:?}");
        // Regression: the contact time once included the two samples that
        // confirm its end, and the speed read ~20 % low.
        assert!((p.speed - 0.05).abs() < 0.004, "speed {}", p.speed);
    }

    #[test]
    fn an_offset_push_gives_the_contact_angle_and_rotation() {
        let r = run(0.02, -0.7, [0.01, 0.003, 0.2]);
        assert_eq!(r.len(), 1);
        let p = &r[0];
        let expect_phi = PI - (0.02f64 / 0.045).atan();
        assert!((p.phi - expect_phi).abs() < 1e-6, "phi {} vs {expect_phi}", p.phi);
        assert!(p.alpha.abs() < 1e-6);
        assert!(p.omega > 0.0 && p.vy > 0.0, "{p:?}");
    }

    #[test]
    fn a_stick_passing_beside_the_object_is_no_poke() {
        let r = run(0.08, 0.0, [0.0, 0.0, 0.0]);
        assert!(r.is_empty(), "{r:?}");
    }
}
