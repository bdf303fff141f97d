//! The planar footprint of an object, and where a poke `phi` meets its boundary.

use poke_numeric::vec2::cross;

/// A polygonal footprint in the object frame (metres). The object frame's
/// origin is the object's centre; the polygon must be star-shaped around it
/// (every edge visible from the origin: true for any convex polygon that
/// contains the origin), so each `phi` names exactly one boundary point.
/// Either vertex order is accepted.
#[derive(Debug, Clone, PartialEq)]
pub struct Footprint {
    /// Polygon vertices `[x, y]`, object frame, m.
    pub vertices: Vec<[f64; 2]>,
}

/// Why a footprint is not usable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FootprintError {
    /// Fewer than 3 or more than [`Footprint::MAX_VERTICES`] vertices.
    #[error("footprint.vertices: {n} vertices: must have 3..={}", Footprint::MAX_VERTICES)]
    VertexCount {
        /// Number given.
        n: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("footprint.vertices[{index}] = {vertex:?}: coordinates must be finite")]
    NonFinite {
        /// Vertex index.
        index: usize,
        /// The vertex.
        vertex: [f64; 2],
    },
    /// An edge is not seen from the origin at a positive angle (the polygon is
    /// not star-shaped around the object centre, or two vertices coincide).
    #[error(
        "footprint.vertices[{edge}] = {from:?} -> {to:?}: edge is not visible from the object centre \
         (origin); the polygon must be star-shaped around the origin, without repeated vertices"
    )]
    NotStarShaped {
        /// Index of the edge's first vertex.
        edge: usize,
        /// Its first vertex.
        from: [f64; 2],
        /// Its second vertex.
        to: [f64; 2],
    },
    /// The polygon winds around the origin more than once.
    #[error("footprint.vertices: the polygon winds {turns:.2} times around the origin: must wind once")]
    Winding {
        /// Number of turns.
        turns: f64,
    },
}


/// A point of the boundary with its local frame (object frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundaryPoint {
    /// The boundary point, m.
    pub point: [f64; 2],
    /// Unit normal pointing into the object.
    pub inward_normal: [f64; 2],
    /// Unit tangent in the direction of increasing `phi` (counter-clockwise);
    /// `inward_normal` is `tangent` turned by +90 degrees.
    pub tangent: [f64; 2],
    /// Index of the edge (its first vertex, in the given order).
    pub edge: usize,
}

fn signed_area(v: &[[f64; 2]]) -> f64 {
    let n = v.len();
    (0..n).map(|i| cross(v[i], v[(i + 1) % n])).sum::<f64>() / 2.0
}

/// The point where the ray from the origin at angle `phi` leaves the polygon
/// (the outermost crossing), with the inward normal and the tangent of the
/// edge hit. At a vertex the edge listed first wins. `None` if `phi` is not
/// finite, the polygon has fewer than 3 vertices, or the ray misses it.
pub fn boundary_point(vertices: &[[f64; 2]], phi: f64) -> Option<BoundaryPoint> {
    let n = vertices.len();
    if n < 3 || !phi.is_finite() {
        return None;
    }
    let orient = if signed_area(vertices) >= 0.0 { 1.0 } else { -1.0 };
    let u = [phi.cos(), phi.sin()];
    let mut best: Option<(f64, BoundaryPoint)> = None;
    for i in 0..n {
        let a = vertices[i];
        let b = vertices[(i + 1) % n];
        let e = [b[0] - a[0], b[1] - a[1]];
        let len = (e[0] * e[0] + e[1] * e[1]).sqrt();
        let denom = cross(u, e);
        if len <= 0.0 || denom.abs() < 1e-15 * len {
            continue;
        }
        let s = cross(a, e) / denom;
        let t = cross(a, u) / denom;
        let tol = 1e-12;
        if s <= 0.0 || t < -tol || t > 1.0 + tol {
            continue;
        }
        if best.as_ref().is_some_and(|(sb, _)| s <= *sb + 1e-12 * sb.abs()) {
            continue;
        }
        let tangent = [orient * e[0] / len, orient * e[1] / len];
        let bp = BoundaryPoint {
            point: [s * u[0], s * u[1]],
            inward_normal: [-tangent[1], tangent[0]],
            tangent,
            edge: i,
        };
        best = Some((s, bp));
    }
    best.map(|(_, bp)| bp)
}

impl Footprint {
    /// Most vertices a footprint may have.
    pub const MAX_VERTICES: usize = 1024;

    /// A validated footprint (see [`Footprint::validate`]).
    pub fn new(vertices: Vec<[f64; 2]>) -> Result<Self, FootprintError> {
        let f = Footprint { vertices };
        f.validate()?;
        Ok(f)
    }

    /// An axis-aligned rectangle `size_x` by `size_y` centred on the origin
    /// (not validated: non-positive sizes fail [`Footprint::validate`]).
    pub fn rectangle(size_x: f64, size_y: f64) -> Self {
        let (a, b) = (size_x / 2.0, size_y / 2.0);
        Footprint { vertices: vec![[-a, -b], [a, -b], [a, b], [-a, b]] }
    }

    /// Checks vertex count, finiteness and that the polygon is star-shaped
    /// around the origin and winds around it once.
    pub fn validate(&self) -> Result<(), FootprintError> {
        let v = &self.vertices;
        let n = v.len();
        if !(3..=Self::MAX_VERTICES).contains(&n) {
            return Err(FootprintError::VertexCount { n });
        }
        if let Some(index) = v.iter().position(|p| !(p[0].is_finite() && p[1].is_finite())) {
            return Err(FootprintError::NonFinite { index, vertex: v[index] });
        }
        let orient = if signed_area(v) >= 0.0 { 1.0 } else { -1.0 };
        let scale = v.iter().map(|p| p[0].abs().max(p[1].abs())).fold(0.0, f64::max);
        let mut total = 0.0;
        for i in 0..n {
            let (a, b) = (v[i], v[(i + 1) % n]);
            let c = orient * cross(a, b);
            if c.is_nan() || c <= 1e-12 * scale * scale {
                return Err(FootprintError::NotStarShaped { edge: i, from: a, to: b });
            }
            total += (c).atan2(a[0] * b[0] + a[1] * b[1]);
        }
        let turns = total / core::f64::consts::TAU;
        if (turns - 1.0).abs() > 1e-6 {
            return Err(FootprintError::Winding { turns });
        }
        Ok(())
    }

    /// Area, m² (positive for either vertex order).
    pub fn area(&self) -> f64 {
        signed_area(&self.vertices).abs()
    }

    /// Centroid of the area (the centre of friction under uniform pressure).
    pub fn centroid(&self) -> [f64; 2] {
        let v = &self.vertices;
        let n = v.len();
        let a = signed_area(v);
        if n < 3 || a == 0.0 {
            return [0.0, 0.0];
        }
        let (mut cx, mut cy) = (0.0, 0.0);
        for i in 0..n {
            let (p, q) = (v[i], v[(i + 1) % n]);
            let c = cross(p, q);
            cx += (p[0] + q[0]) * c;
            cy += (p[1] + q[1]) * c;
        }
        [cx / (6.0 * a), cy / (6.0 * a)]
    }

    /// `(1/A) ∫ |r - q| dA` over the footprint: the mean distance of the
    /// footprint's points from `q` (m). Computed exactly, edge by edge, from a
    /// signed fan of triangles around `q`; each triangle's integral of the
    /// distance has the closed form `(h s sqrt(h²+s²) + h³ asinh(s/h)) / 6`
    /// evaluated between the edge's ends (`h` = distance of the edge's line
    /// from `q`, `s` = position along it from the foot of the perpendicular).
    pub fn mean_distance_from(&self, q: [f64; 2]) -> f64 {
        let v = &self.vertices;
        let n = v.len();
        let area = self.area();
        if n < 3 || area <= 0.0 {
            return 0.0;
        }
        let orient = if signed_area(v) >= 0.0 { 1.0 } else { -1.0 };
        let f = |h: f64, s: f64| (h * s * (h * h + s * s).sqrt() + h * h * h * (s / h).asinh()) / 6.0;
        let mut total = 0.0;
        for i in 0..n {
            let a = [v[i][0] - q[0], v[i][1] - q[1]];
            let b = [v[(i + 1) % n][0] - q[0], v[(i + 1) % n][1] - q[1]];
            let e = [b[0] - a[0], b[1] - a[1]];
            let len = (e[0] * e[0] + e[1] * e[1]).sqrt();
            if len == 0.0 {
                continue;
            }
            let eh = [e[0] / len, e[1] / len];
            let c = cross(a, b);
            let h = cross(a, eh).abs(); // distance of the edge's line from q
            if h < 1e-15 * len {
                continue;
            }
            let sa = a[0] * eh[0] + a[1] * eh[1];
            let sb = b[0] * eh[0] + b[1] * eh[1];
            total += c.signum() * (f(h, sb) - f(h, sa));
        }
        orient * total / area
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::PI;

    #[test]
    fn square_mean_distance_matches_the_closed_form() {
        let s = 0.09;
        let fp = Footprint::rectangle(s, s);
        let expected = s * (2f64.sqrt() + (1.0 + 2f64.sqrt()).ln()) / 6.0;
        assert!((fp.mean_distance_from([0.0, 0.0]) - expected).abs() < 1e-15);
        assert!((fp.area() - s * s).abs() < 1e-15);
    }

    #[test]
    fn mean_distance_matches_grid_integration_for_an_irregular_polygon() {
        // A convex pentagon, off-centre, clockwise order, measured about a point
        // that is not its centroid.
        let fp = Footprint {
            vertices: vec![[0.05, 0.01], [0.0, -0.04], [-0.03, -0.02], [-0.035, 0.03], [0.02, 0.045]],
        };
        fp.validate().unwrap();
        let q = [0.01, -0.005];
        let n = 1500;
        let (x0, x1, y0, y1) = (-0.04, 0.055, -0.045, 0.05);
        let (dx, dy) = ((x1 - x0) / n as f64, (y1 - y0) / n as f64);
        let (mut sum, mut area) = (0.0, 0.0);
        let inside = |p: [f64; 2]| {
            // Ray-casting point-in-polygon.
            let v = &fp.vertices;
            let mut c = false;
            for i in 0..v.len() {
                let (a, b) = (v[i], v[(i + 1) % v.len()]);
                if (a[1] > p[1]) != (b[1] > p[1]) && p[0] < a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]) {
                    c = !c;
                }
            }
            c
        };
        for i in 0..n {
            for j in 0..n {
                let p = [x0 + (i as f64 + 0.5) * dx, y0 + (j as f64 + 0.5) * dy];
                if inside(p) {
                    sum += ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
                    area += 1.0;
                }
            }
        }
        let grid = sum / area;
        let exact = fp.mean_distance_from(q);
        assert!((grid - exact).abs() < 2e-3 * exact, "grid {grid} vs exact {exact}");
        assert!((area * dx * dy - fp.area()).abs() < 5e-3 * fp.area());
    }

    #[test]
    fn boundary_point_of_a_square() {
        let fp = Footprint::rectangle(2.0, 2.0);
        let bp = boundary_point(&fp.vertices, PI).unwrap();
        assert!((bp.point[0] + 1.0).abs() < 1e-12 && bp.point[1].abs() < 1e-12);
        assert!((bp.inward_normal[0] - 1.0).abs() < 1e-12 && bp.inward_normal[1].abs() < 1e-12);
        assert!((bp.tangent[1] + 1.0).abs() < 1e-12, "tangent along increasing phi: {bp:?}");
        let bp = boundary_point(&fp.vertices, 0.3).unwrap();
        assert!((bp.point[0] - 1.0).abs() < 1e-12 && (bp.point[1] - 0.3f64.tan()).abs() < 1e-12);
        // Clockwise order gives the same frame.
        let mut cw = fp.vertices.clone();
        cw.reverse();
        let bq = boundary_point(&cw, 0.3).unwrap();
        for k in 0..2 {
            assert!((bp.inward_normal[k] - bq.inward_normal[k]).abs() < 1e-12);
            assert!((bp.tangent[k] - bq.tangent[k]).abs() < 1e-12);
        }
        assert!(boundary_point(&fp.vertices, f64::NAN).is_none());
    }

    #[test]
    fn invalid_footprints_are_rejected_with_the_vertex() {
        let e = Footprint::new(vec![[0.0, 0.0], [1.0, 0.0]]).unwrap_err();
        assert!(matches!(e, FootprintError::VertexCount { n: 2 }));
        let e = Footprint::new(vec![[1.0, 1.0], [2.0, 1.0], [2.0, 2.0]]).unwrap_err();
        assert!(matches!(e, FootprintError::NotStarShaped { .. }), "origin outside: {e}");
        let e = Footprint::new(vec![[-1.0, -1.0], [f64::NAN, -1.0], [0.0, 1.0]]).unwrap_err();
        assert!(e.to_string().contains("footprint.vertices[1]"), "{e}");
    }
}
