//! Plane vectors as `[f64; 2]`: the one set of 2-D helpers of the project
//! (object descriptions, footprints, poke geometry). Each is the plain
//! formula; callers' results depend on these exact operation orders.

/// `a - b`.
#[inline]
pub fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

/// `a + k b`.
#[inline]
pub fn add_scaled(a: [f64; 2], b: [f64; 2], k: f64) -> [f64; 2] {
    [a[0] + k * b[0], a[1] + k * b[1]]
}

/// Dot product.
#[inline]
pub fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// The z component of the cross product (`a` x `b`): positive when `b` is
/// counter-clockwise of `a`.
#[inline]
pub fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// Length, with `f64::hypot` (no overflow for any finite input).
#[inline]
pub fn norm(a: [f64; 2]) -> f64 {
    a[0].hypot(a[1])
}

/// Euclidean distance. A plain square root: `f64::hypot` guards against
/// overflow that table coordinates cannot reach, and costs several times more
/// (it was a third of the Hoap-3 planning time).
#[inline]
pub fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    dist2(a, b).sqrt()
}

/// Squared Euclidean distance.
#[inline]
pub fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    dx * dx + dy * dy
}

/// `v` rotated counter-clockwise by `angle` (rad).
#[inline]
pub fn rotate(v: [f64; 2], angle: f64) -> [f64; 2] {
    let (s, c) = angle.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

/// The point `p` of a body frame in the world, for the body at
/// `pose = [x, y, heading]`.
#[inline]
pub fn to_world(pose: [f64; 3], p: [f64; 2]) -> [f64; 2] {
    let (s, c) = pose[2].sin_cos();
    [pose[0] + c * p[0] - s * p[1], pose[1] + s * p[0] + c * p[1]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_formulas_on_known_vectors() {
        assert_eq!(sub([3.0, 1.0], [1.0, 4.0]), [2.0, -3.0]);
        assert_eq!(add_scaled([1.0, 1.0], [2.0, -1.0], 0.5), [2.0, 0.5]);
        assert_eq!(dot([1.0, 2.0], [3.0, -4.0]), -5.0);
        assert_eq!(cross([1.0, 0.0], [0.0, 1.0]), 1.0);
        assert_eq!(cross([0.0, 1.0], [1.0, 0.0]), -1.0);
        assert_eq!(norm([3.0, 4.0]), 5.0);
        assert_eq!(dist([1.0, 1.0], [4.0, 5.0]), 5.0);
        assert_eq!(dist2([1.0, 1.0], [4.0, 5.0]), 25.0);
        let r = rotate([1.0, 0.0], core::f64::consts::FRAC_PI_2);
        assert!(r[0].abs() < 1e-15 && (r[1] - 1.0).abs() < 1e-15, "{r:?}");
        let w = to_world([1.0, 2.0, core::f64::consts::PI], [0.5, 0.0]);
        assert!((w[0] - 0.5).abs() < 1e-15 && (w[1] - 2.0).abs() < 1e-15, "{w:?}");
    }
}
