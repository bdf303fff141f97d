//! Validation of a [`PusherGoal`] against a robot description, before the
//! controller accepts it. Allocation-free.

use core::fmt;
use poke_contract::{GoalKind, GoalRejection, GoalReply, PusherGoal, MAX_WAYPOINTS};
use poke_description::RobotDescription;

/// Why a goal is rejected, in the terms of [`GoalReply`].
///
/// Its message names the field, the value and the allowed range (the
/// `Display` below; `thiserror` derives the rest).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub struct GoalError {
    /// The reason.
    pub reason: GoalRejection,
    /// The offending point index (for `NotFinite`, `Unreachable`), else 0.
    pub index: u32,
    /// The offending value: `kind`, `n_points`, the coordinate, the speed, the
    /// tool index or |axis|, per `reason`.
    pub value: f64,
    /// The limit that was violated (box bound, speed limit, tool count,
    /// axis-norm bound, [`MAX_WAYPOINTS`]), or 0 where none applies.
    pub limit: f64,
    /// For `Unreachable` and `NotFinite`: the coordinate (0 = x, 1 = y, 2 = z).
    pub coordinate: u32,
}

impl GoalError {
    fn new(reason: GoalRejection, index: u32, value: f64, limit: f64) -> Self {
        GoalError {
            reason,
            index,
            value,
            limit,
            coordinate: 0,
        }
    }

    /// The rejecting [`GoalReply`] for goal `goal_id`.
    pub fn to_reply(&self, goal_id: u64) -> GoalReply {
        GoalReply {
            goal_id,
            accepted: 0,
            reason: self.reason.code(),
            index: self.index,
            reserved: 0,
            value: self.value,
            limit: self.limit,
        }
    }
}

impl fmt::Display for GoalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let xyz = ["x", "y", "z"][(self.coordinate as usize).min(2)];
        match self.reason {
            GoalRejection::None => write!(f, "goal accepted"),
            GoalRejection::UnknownKind => {
                write!(f, "kind = {}: must be 0 (polyline), 1 (hold) or 2 (stop)", self.value)
            }
            GoalRejection::PointCount => write!(f, "n_points = {}: must be in 1..={}", self.value, MAX_WAYPOINTS),
            GoalRejection::NotFinite => write!(f, "points[{}].{xyz} = {}: must be finite", self.index, self.value),
            GoalRejection::Speed => write!(f, "speed = {} m/s: must be > 0 and <= {} m/s", self.value, self.limit),
            GoalRejection::Unreachable => {
                write!(
                    f,
                    "points[{}].{xyz} = {} m: outside the reachable box (bound {} m)",
                    self.index, self.value, self.limit
                )
            }
            GoalRejection::Tool => write!(f, "tool = {}: must be < {}", self.value, self.limit),
            GoalRejection::Axis => write!(f, "|axis| = {}: must be in 0.9..=1.1", self.value),
            GoalRejection::Busy => write!(f, "goal queue full"),
            GoalRejection::Fault => write!(f, "controller in fault state"),
        }
    }
}

/// Checks a goal against `desc`:
/// - every kind: `kind` is known;
/// - `Hold` and `Polyline`: `tool` is a tool of the robot, |axis| in 0.9..=1.1 (finite);
/// - `Polyline`: `n_points` in 1..=[`MAX_WAYPOINTS`], every used coordinate
///   finite, 0 < `speed` ≤ `control.max_tip_speed`, and every point inside
///   both `control.workspace_min..max` and the tool's `reach_min..max`
///   (`limit` = the violated bound).
///
/// `Stop` needs nothing else.
pub fn validate_goal(desc: &RobotDescription, goal: &PusherGoal) -> Result<(), GoalError> {
    let kind = match GoalKind::from_code(goal.kind) {
        Some(k) => k,
        None => return Err(GoalError::new(GoalRejection::UnknownKind, 0, goal.kind as f64, 0.0)),
    };
    if kind == GoalKind::Stop {
        return Ok(());
    }
    let n_tools = desc.tools.len();
    let tool = match desc.tools.get(goal.tool as usize) {
        Some(t) => t,
        None => return Err(GoalError::new(GoalRejection::Tool, 0, goal.tool as f64, n_tools as f64)),
    };
    let axis_norm = (goal.axis[0] * goal.axis[0] + goal.axis[1] * goal.axis[1] + goal.axis[2] * goal.axis[2]).sqrt();
    if !(0.9..=1.1).contains(&axis_norm) {
        let limit = if axis_norm < 0.9 { 0.9 } else { 1.1 };
        return Err(GoalError::new(GoalRejection::Axis, 0, axis_norm, limit));
    }
    if kind == GoalKind::Hold {
        return Ok(());
    }
    let n = goal.n_points as usize;
    if n == 0 || n > MAX_WAYPOINTS {
        let limit = if n == 0 { 1.0 } else { MAX_WAYPOINTS as f64 };
        return Err(GoalError::new(
            GoalRejection::PointCount,
            0,
            goal.n_points as f64,
            limit,
        ));
    }
    for (i, p) in goal.points[..n].iter().enumerate() {
        for (c, v) in p.iter().enumerate() {
            if !v.is_finite() {
                return Err(GoalError {
                    coordinate: c as u32,
                    ..GoalError::new(GoalRejection::NotFinite, i as u32, *v, 0.0)
                });
            }
        }
    }
    let max_speed = desc.control.max_tip_speed;
    if !(goal.speed.is_finite() && goal.speed > 0.0 && goal.speed <= max_speed) {
        return Err(GoalError::new(GoalRejection::Speed, 0, goal.speed, max_speed));
    }
    let ws_min = desc.control.workspace_min;
    let ws_max = desc.control.workspace_max;
    for (i, p) in goal.points[..n].iter().enumerate() {
        for c in 0..3 {
            let lo = ws_min[c].max(tool.reach_min[c]);
            let hi = ws_max[c].min(tool.reach_max[c]);
            let bound = if p[c] < lo {
                Some(lo)
            } else if p[c] > hi {
                Some(hi)
            } else {
                None
            };
            if let Some(limit) = bound {
                return Err(GoalError {
                    coordinate: c as u32,
                    ..GoalError::new(GoalRejection::Unreachable, i as u32, p[c], limit)
                });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::hoap3;

    fn goal(desc: &RobotDescription, tool: u32) -> PusherGoal {
        let t = &desc.tools[tool as usize];
        let c = |i: usize| 0.5 * (t.reach_min[i] + t.reach_max[i]);
        let mut g = PusherGoal {
            goal_id: 7,
            kind: GoalKind::Polyline.code(),
            tool,
            n_points: 2,
            speed: 0.05,
            ..PusherGoal::default()
        };
        g.points[0] = [c(0), c(1), desc.control.pushing_height];
        g.points[1] = [c(0) + 0.01, c(1), desc.control.pushing_height];
        g
    }

    #[test]
    fn a_goal_in_the_box_is_accepted() {
        let d = hoap3();
        for tool in 0..2 {
            assert_eq!(validate_goal(&d, &goal(&d, tool)), Ok(()));
        }
    }

    #[test]
    fn each_bad_field_is_rejected_with_its_value_and_limit() {
        let d = hoap3();
        let g = goal(&d, 0);
        let check = |g: PusherGoal, reason: GoalRejection, index: u32, value: f64, limit: f64| {
            let e = validate_goal(&d, &g).unwrap_err();
            assert_eq!((e.reason, e.index), (reason, index), "{e}");
            assert!(e.value == value || (e.value.is_nan() && value.is_nan()), "{e}");
            assert_eq!(e.limit, limit, "{e}");
            let r = e.to_reply(g.goal_id);
            assert_eq!((r.goal_id, r.accepted, r.reason), (7, 0, reason.code()));
            e.to_string()
        };
        check(PusherGoal { kind: 9, ..g }, GoalRejection::UnknownKind, 0, 9.0, 0.0);
        check(PusherGoal { n_points: 0, ..g }, GoalRejection::PointCount, 0, 0.0, 1.0);
        check(
            PusherGoal { n_points: 33, ..g },
            GoalRejection::PointCount,
            0,
            33.0,
            32.0,
        );
        let mut bad = g;
        bad.points[1][2] = f64::NAN;
        let msg = check(bad, GoalRejection::NotFinite, 1, f64::NAN, 0.0);
        assert_eq!(msg, "points[1].z = NaN: must be finite");
        let max = d.control.max_tip_speed;
        let msg = check(
            PusherGoal { speed: 2.0 * max, ..g },
            GoalRejection::Speed,
            0,
            2.0 * max,
            max,
        );
        assert_eq!(
            msg,
            format!("speed = {} m/s: must be > 0 and <= {} m/s", 2.0 * max, max)
        );
        check(PusherGoal { speed: 0.0, ..g }, GoalRejection::Speed, 0, 0.0, max);
        check(
            PusherGoal { speed: f64::NAN, ..g },
            GoalRejection::Speed,
            0,
            f64::NAN,
            max,
        );
        check(PusherGoal { tool: 2, ..g }, GoalRejection::Tool, 0, 2.0, 2.0);
        check(
            PusherGoal {
                axis: [0.0, 0.0, 2.0],
                ..g
            },
            GoalRejection::Axis,
            0,
            2.0,
            1.1,
        );
        check(
            PusherGoal {
                axis: [0.0, 0.0, 0.0],
                ..g
            },
            GoalRejection::Axis,
            0,
            0.0,
            0.9,
        );
        let mut far = g;
        let hi = d.tools[0].reach_max[1].min(d.control.workspace_max[1]);
        far.points[1][1] = hi + 0.01;
        let msg = check(far, GoalRejection::Unreachable, 1, hi + 0.01, hi);
        assert!(msg.starts_with("points[1].y = "), "{msg}");
        // Unused points are not looked at.
        let mut unused = g;
        unused.points[5] = [f64::NAN, 1e9, 0.0];
        assert_eq!(validate_goal(&d, &unused), Ok(()));
    }

    #[test]
    fn hold_and_stop_need_fewer_fields() {
        let d = hoap3();
        let hold = PusherGoal {
            kind: GoalKind::Hold.code(),
            n_points: 0,
            speed: 0.0,
            ..goal(&d, 1)
        };
        assert_eq!(validate_goal(&d, &hold), Ok(()));
        assert_eq!(
            validate_goal(&d, &PusherGoal { tool: 9, ..hold }).unwrap_err().reason,
            GoalRejection::Tool
        );
        let stop = PusherGoal {
            kind: GoalKind::Stop.code(),
            tool: 9,
            axis: [0.0; 3],
            ..hold
        };
        assert_eq!(validate_goal(&d, &stop), Ok(()));
    }
}
