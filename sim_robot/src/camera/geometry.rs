//! Rays and the intersection tests the renderer (and visibility checks) use.

use nalgebra::Vector3;

/// A ray in `world`: `origin + t * dir`, `dir` a unit vector, t ≥ 0 in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    /// Start point (the camera centre for camera rays), m.
    pub origin: Vector3<f64>,
    /// Unit direction.
    pub dir: Vector3<f64>,
}

impl Ray {
    /// The point at distance `t`.
    pub fn at(&self, t: f64) -> Vector3<f64> {
        self.origin + self.dir * t
    }

    /// Distance t > 0 at which the ray meets the horizontal plane z = `z`, or
    /// `None` if it runs parallel to it or away from it.
    pub fn plane_z(&self, z: f64) -> Option<f64> {
        if self.dir.z.abs() < 1e-12 {
            return None;
        }
        let t = (z - self.origin.z) / self.dir.z;
        (t > 0.0).then_some(t)
    }

    /// The point where the ray meets the plane z = `z`.
    pub fn intersect_plane_z(&self, z: f64) -> Option<Vector3<f64>> {
        self.plane_z(z).map(|t| self.at(t))
    }
}

/// Crossing-number point-in-polygon test (any simple polygon, either orientation).
pub fn point_in_polygon(poly: &[[f64; 2]], x: f64, y: f64) -> bool {
    let n = poly.len();
    let mut inside = false;
    let mut j = n.wrapping_sub(1);
    for i in 0..n {
        let (xi, yi) = (poly[i][0], poly[i][1]);
        let (xj, yj) = (poly[j][0], poly[j][1]);
        if (yi > y) != (yj > y) && x < (xj - xi) * (y - yi) / (yj - yi) + xi {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// First intersection (t > 0) of a ray with a unit direction and a capsule
/// (segment a–b, radius r), with the outward unit normal there.
pub fn ray_capsule(ray: &Ray, a: &[f64; 3], b: &[f64; 3], r: f64) -> Option<(f64, [f64; 3])> {
    capsule_raw([ray.origin.x, ray.origin.y, ray.origin.z], [ray.dir.x, ray.dir.y, ray.dir.z], a, b, r)
}

#[inline(always)]
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// [`ray_capsule`] on plain arrays: origin `o`, unit direction `d`.
pub fn capsule_raw(o: [f64; 3], d: [f64; 3], a: &[f64; 3], b: &[f64; 3], r: f64) -> Option<(f64, [f64; 3])> {
    CapsuleFrom::new(o, a, b, r).hit(d)
}

/// A capsule (segment a–b, radius r) as met by rays from one origin `o`:
/// the terms of the intersection that do not depend on the ray's direction,
/// computed once (the renderer's rays all start at the camera centre).
/// [`CapsuleFrom::hit`] computes bit for bit what [`capsule_raw`] does.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CapsuleFrom {
    o: [f64; 3],
    pa: [f64; 3],
    ba: [f64; 3],
    r: f64,
    baba: f64,
    /// `o` minus the midpoint of a–b (centre of the bounding sphere).
    oc_mid: [f64; 3],
    /// |oc_mid|² minus the bounding sphere's radius squared.
    occ_mid: f64,
    /// `o − a`, and the terms of the cylinder's quadratic that use only it.
    oa: [f64; 3],
    baoa: f64,
    cc: f64,
    /// Per end cap (a, b): `o` minus its centre, and |that|² − r².
    caps: [([f64; 3], f64); 2],
}

impl CapsuleFrom {
    /// The direction-independent terms for rays from `o`.
    pub fn new(o: [f64; 3], a: &[f64; 3], b: &[f64; 3], r: f64) -> CapsuleFrom {
        let pa = *a;
        let ba = sub(*b, pa);
        let mid = [pa[0] + 0.5 * ba[0], pa[1] + 0.5 * ba[1], pa[2] + 0.5 * ba[2]];
        let oc_mid = sub(o, mid);
        let baba = dot(ba, ba);
        let big = 0.5 * baba.sqrt() + r;
        let occ_mid = dot(oc_mid, oc_mid) - big * big;
        let oa = sub(o, pa);
        let baoa = dot(ba, oa);
        let oaoa = dot(oa, oa);
        let cc = baba * oaoa - baoa * baoa - r * r * baba;
        let cap = |c: [f64; 3]| {
            let oc = sub(o, c);
            (oc, dot(oc, oc) - r * r)
        };
        CapsuleFrom { o, pa, ba, r, baba, oc_mid, occ_mid, oa, baoa, cc, caps: [cap(pa), cap(*b)] }
    }

    /// First intersection (t > 0) of the ray from the origin along the unit
    /// direction `d` with the capsule, with the outward unit normal there.
    #[inline]
    pub fn hit(&self, d: [f64; 3]) -> Option<(f64, [f64; 3])> {
        let (o, pa, ba, baba, r) = (self.o, self.pa, self.ba, self.baba, self.r);
        // Quick reject with the bounding sphere.
        let bq = dot(d, self.oc_mid);
        let occ = self.occ_mid;
        if bq * bq - occ < 0.0 || (bq > 0.0 && occ > 0.0) {
            return None;
        }
        let bard = dot(ba, d);
        let baoa = self.baoa;
        let rdoa = dot(d, self.oa);
        let mut t_hit: Option<f64> = None;
        // Cylinder body (Inigo Quilez's capsule intersection).
        let aa = baba - bard * bard;
        if aa > 1e-18 {
            let bb = baba * rdoa - baoa * bard;
            let h = bb * bb - aa * self.cc;
            if h >= 0.0 {
                let t = (-bb - h.sqrt()) / aa;
                let y = baoa + t * bard;
                if t > 0.0 && y > 0.0 && y < baba {
                    t_hit = Some(t);
                }
            }
        }
        if t_hit.is_none() {
            // End caps: spheres at a and b.
            for (oc, cq) in self.caps {
                let bq = dot(d, oc);
                let h = bq * bq - cq;
                if h >= 0.0 {
                    let t = -bq - h.sqrt();
                    if t > 0.0 && t_hit.is_none_or(|best| t < best) {
                        t_hit = Some(t);
                    }
                }
            }
        }
        let t = t_hit?;
        let p = [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]];
        let s = if baba > 0.0 { (dot(sub(p, pa), ba) / baba).clamp(0.0, 1.0) } else { 0.0 };
        let n = [
            (p[0] - (pa[0] + ba[0] * s)) / r,
            (p[1] - (pa[1] + ba[1] * s)) / r,
            (p[2] - (pa[2] + ba[2] * s)) / r,
        ];
        Some((t, n))
    }
}
