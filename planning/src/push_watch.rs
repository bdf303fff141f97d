//! When to end a push early ([`PushWatch`], [`CutReason`]).

use poke_numeric::point_segment_distance;

/// Why a push is ended early ([`PushWatch`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CutReason {
    /// The object has moved as far as it was from the waypoint.
    Moved,
    /// The object is moving away from the waypoint.
    Away,
    /// The object is leaving the corridor around its path.
    Corridor,
}

impl CutReason {
    /// The reason's name in the task's outputs: `moved`, `away`, `corridor`.
    pub fn as_str(self) -> &'static str {
        match self {
            CutReason::Moved => "moved",
            CutReason::Away => "away",
            CutReason::Corridor => "corridor",
        }
    }
}

/// How much farther from the waypoint than where the push started the
/// object may go, and how far beyond the corridor's edge, m.
pub const WATCH_SLACK: f64 = 0.003;
/// Beyond the corridor's edge and its slack, how much farther from the path
/// than where the push started the object may go, m (the perceived pose's
/// noise during a push).
pub const WATCH_NOISE: f64 = 0.0015;

/// Watches the perceived object during a push and says when to end the push
/// (the contract's `PokeCut`): a push planned from the model's prediction
/// can move the object much farther, or another way, than predicted. Ends
/// the push when the object
/// - has moved `max_move` from where the push started (the distance to the
///   waypoint: one poke never carries it past that),
/// - is [`WATCH_SLACK`] farther from the waypoint `to` than where it started
///   (these two only with `max_move` given: a task that also turns the
///   object pokes it near the waypoint), or
/// - is farther than `corridor` + [`WATCH_SLACK`] from the segment `from` →
///   `to` it follows, and than where it started plus [`WATCH_NOISE`]: an
///   object outside the corridor may only be pushed back, not farther out
///   poke by poke.
///
/// Perception only; nothing here knows how objects respond to pushes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PushWatch {
    from: [f64; 2],
    to: [f64; 2],
    start: [f64; 2],
    max_move: Option<f64>,
    corridor: Option<f64>,
    start_off: f64,
}

impl PushWatch {
    /// A watch for a push with the object at `start` following `from` → `to`.
    pub fn new(from: [f64; 2], to: [f64; 2], start: [f64; 2], max_move: Option<f64>, corridor: Option<f64>) -> Self {
        let start_off = point_segment_distance(start, from, to);
        PushWatch { from, to, start, max_move, corridor, start_off }
    }

    /// Whether to end the push with the object perceived at `p` (why), or
    /// not (`None`).
    pub fn should_cut(&self, p: [f64; 2]) -> Option<CutReason> {
        if let Some(max_move) = self.max_move {
            if (p[0] - self.start[0]).hypot(p[1] - self.start[1]) >= max_move {
                return Some(CutReason::Moved);
            }
            let to_go = |q: [f64; 2]| (self.to[0] - q[0]).hypot(self.to[1] - q[1]);
            if to_go(p) >= to_go(self.start) + WATCH_SLACK {
                return Some(CutReason::Away);
            }
        }
        let off = point_segment_distance(p, self.from, self.to);
        match self.corridor {
            Some(c) if off >= (c + WATCH_SLACK).max(self.start_off + WATCH_NOISE) => Some(CutReason::Corridor),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_push_is_cut_when_the_object_went_far_enough_or_strays() {
        let (a, b) = ([0.0, 0.0], [0.3, 0.0]);
        let w = PushWatch::new(a, b, [0.1, 0.005], Some(0.05), Some(0.02));
        assert_eq!(w.should_cut([0.12, 0.01]), None);
        assert_eq!(w.should_cut([0.149, 0.01]), None);
        assert_eq!(w.should_cut([0.151, 0.005]), Some(CutReason::Moved));
        assert_eq!(w.should_cut([0.11, -0.0225]), None);
        assert_eq!(w.should_cut([0.11, -0.0231]), Some(CutReason::Corridor));
        // Away from the waypoint (backwards along the path).
        assert_eq!(w.should_cut([0.098, 0.005]), None);
        assert_eq!(w.should_cut([0.096, 0.005]), Some(CutReason::Away));
        // Before the segment's start, the distance is to its end point.
        let behind = PushWatch::new(a, b, [0.0, 0.0], None, Some(0.02));
        assert_eq!(behind.should_cut([-0.012, 0.0185]), None);
        assert_eq!(behind.should_cut([-0.012, 0.02]), Some(CutReason::Corridor), "{} m from the start", 0.012f64.hypot(0.02));
        // Already outside: cut once it strays the noise farther.
        let out = PushWatch::new(a, b, [0.1, 0.03], Some(0.05), Some(0.02));
        assert_eq!(out.should_cut([0.11, 0.031]), None);
        assert_eq!(out.should_cut([0.11, 0.0316]), Some(CutReason::Corridor));
        assert_eq!(PushWatch::new(a, b, [0.1, 0.0], Some(0.05), None).should_cut([0.12, 0.04]), None, "no corridor");
        // Without max_move (a task that turns the object too): the corridor only.
        let turning = PushWatch::new(a, b, [0.1, 0.0], None, Some(0.02));
        assert_eq!(turning.should_cut([0.05, 0.0]), None);
        assert_eq!(turning.should_cut([0.1, 0.024]), Some(CutReason::Corridor));
    }
}
