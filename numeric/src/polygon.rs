//! Distances between points, segments and convex polygons in the plane.

use crate::vec2::{add_scaled, cross, dist2, sub};

/// Distance from point `p` to segment `a`-`b`.
pub fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    point_segment_distance2(p, a, b).sqrt()
}

/// Squared [`point_segment_distance`].
pub fn point_segment_distance2(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let e = [b[0] - a[0], b[1] - a[1]];
    let l2 = e[0] * e[0] + e[1] * e[1];
    let t = if l2 > 0.0 { (((p[0] - a[0]) * e[0] + (p[1] - a[1]) * e[1]) / l2).clamp(0.0, 1.0) } else { 0.0 };
    dist2(p, add_scaled(a, e, t))
}

/// True if the open segments `a`-`b` and `c`-`d` cross (touching does not count).
pub fn segments_cross(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    let d1 = cross(sub(b, a), sub(c, a));
    let d2 = cross(sub(b, a), sub(d, a));
    let d3 = cross(sub(d, c), sub(a, c));
    let d4 = cross(sub(d, c), sub(b, c));
    d1 * d2 < 0.0 && d3 * d4 < 0.0
}

/// True if `p` is inside (or on) the convex polygon `poly` (either order).
pub fn inside_convex(p: [f64; 2], poly: &[[f64; 2]]) -> bool {
    let n = poly.len();
    let mut sign = 0.0;
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        let c = cross([b[0] - a[0], b[1] - a[1]], [p[0] - a[0], p[1] - a[1]]);
        if c != 0.0 {
            if sign == 0.0 {
                sign = c.signum();
            } else if c.signum() != sign {
                return false;
            }
        }
    }
    true
}

/// Distance between segment `a`-`b` and the convex polygon `poly` (0 if they meet).
pub fn segment_polygon_distance(a: [f64; 2], b: [f64; 2], poly: &[[f64; 2]]) -> f64 {
    if inside_convex(a, poly) || inside_convex(b, poly) {
        return 0.0;
    }
    let n = poly.len();
    let mut best = f64::INFINITY;
    for i in 0..n {
        let (c, d) = (poly[i], poly[(i + 1) % n]);
        if segments_cross(a, b, c, d) {
            return 0.0;
        }
        best = best
            .min(point_segment_distance2(a, c, d))
            .min(point_segment_distance2(b, c, d))
            .min(point_segment_distance2(c, a, b));
    }
    best.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_distance_matches_known_cases() {
        let sq = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];
        assert_eq!(segment_polygon_distance([-3.0, 0.0], [3.0, 0.0], &sq), 0.0);
        assert!((segment_polygon_distance([-3.0, 2.0], [3.0, 2.0], &sq) - 1.0).abs() < 1e-12);
        assert!((segment_polygon_distance([2.0, 2.0], [3.0, 3.0], &sq) - 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(segment_polygon_distance([0.0, 0.0], [0.5, 0.5], &sq), 0.0);
        assert!((point_segment_distance([0.0, 1.0], [-1.0, 0.0], [1.0, 0.0]) - 1.0).abs() < 1e-15);
        assert!((point_segment_distance([3.0, 4.0], [0.0, 0.0], [0.0, 0.0]) - 5.0).abs() < 1e-15);
        assert!(inside_convex([0.5, 0.5], &sq) && !inside_convex([1.5, 0.0], &sq));
        assert!(segments_cross([0.0, -1.0], [0.0, 1.0], [-1.0, 0.0], [1.0, 0.0]));
        assert!(!segments_cross([0.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [1.0, 0.0]), "touching is not crossing");
    }
}
