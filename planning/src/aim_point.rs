//! Where the planner aims while the object follows a path segment ([`aim_point`]).

/// Where to aim while following the segment `from` → `to` with the object
/// at `p`: the point `lookahead` beyond `p`'s projection on the segment,
/// but not beyond `to` (`to` itself when `lookahead` is 0 or the segment is
/// degenerate). Aiming ahead on the path, not at its end, steers an object
/// that drifted sideways back onto the path.
pub fn aim_point(from: [f64; 2], to: [f64; 2], p: [f64; 2], lookahead: f64) -> [f64; 2] {
    let d = [to[0] - from[0], to[1] - from[1]];
    let len = d[0].hypot(d[1]);
    if !(lookahead > 0.0) || len < 1e-9 {
        return to;
    }
    let u = [d[0] / len, d[1] / len];
    let s = ((p[0] - from[0]) * u[0] + (p[1] - from[1]) * u[1]).clamp(0.0, len);
    let s = (s + lookahead).min(len);
    [from[0] + u[0] * s, from[1] + u[1] * s]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aim_point_leads_along_the_segment_and_stops_at_its_end() {
        let (a, b) = ([0.0, 0.0], [0.3, 0.0]);
        let q = aim_point(a, b, [0.1, 0.04], 0.05);
        assert!((q[0] - 0.15).abs() < 1e-12 && q[1].abs() < 1e-12, "{q:?}");
        assert_eq!(aim_point(a, b, [0.28, -0.02], 0.05), b);
        assert_eq!(aim_point(a, b, [0.1, 0.04], 0.0), b);
        // Behind the start: aim from the start.
        let q = aim_point(a, b, [-0.1, 0.0], 0.05);
        assert!((q[0] - 0.05).abs() < 1e-12, "{q:?}");
    }
}
