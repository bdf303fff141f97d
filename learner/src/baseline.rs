//! The classical quasi-static pusher-slider model (physics baseline).
//!
//! Model (Lynch, Maekawa, Tanie 1992; Lynch & Mason 1996):
//! - support friction under uniform pressure, approximated by an ellipsoidal
//!   limit surface centred at the footprint's centroid `g`: a pusher force `f`
//!   at the contact point `p` (lever `r = p - g`) moves the object with the
//!   twist `v_g ∝ f`, `omega ∝ (r × f) / c²`, where
//!   `c = (1/A) ∫ |x - g| dA` is computed from the polygon
//!   ([`Footprint::mean_distance_from`]);
//! - Coulomb friction at the point contact with coefficient `mu_pusher`: the
//!   force lies in the friction cone around the inward normal `n`;
//! - modes: *separation* if the pusher velocity `d` has no inward component
//!   (`d·n <= 0`): zero response; *sticking* if the force `f = M⁻¹ d` that
//!   makes the contact point move with the pusher lies inside the friction
//!   cone (equivalently: `d` inside the motion cone), with
//!   `M = I + r⊥ r⊥ᵀ / c²` the map from contact force to contact-point
//!   velocity; otherwise *sliding*: the force lies on the cone edge on the side
//!   the pusher slides to, scaled so the contact point's normal velocity equals
//!   the pusher's.
//!
//! The support friction coefficient only scales the force, not the motion, and
//! the motion is quasi-static, so the response does not depend on speed.
//! The response is returned for the object frame's origin (the twist is moved
//! from `g` to the origin when they differ).

use crate::angles::wrap_2pi;
use crate::footprint::{Footprint, FootprintError};
use crate::response::ResponseModel;
use poke_numeric::vec2::dot;

pub use crate::footprint::{boundary_point, BoundaryPoint};

/// The quasi-static model of one object.
#[derive(Debug, Clone, PartialEq)]
pub struct QuasiStaticModel {
    vertices: Vec<[f64; 2]>,
    mu_pusher: f64,
    centroid: [f64; 2],
    c: f64,
}

/// The contact mode of a poke.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ContactMode {
    /// The pusher moves away from (or along) the boundary: no motion.
    Separation,
    /// The contact point moves with the pusher.
    Sticking,
    /// The pusher slides along the boundary towards increasing `phi` (tangent `+t`).
    SlidingPositive,
    /// The pusher slides along the boundary towards decreasing `phi`.
    SlidingNegative,
}

/// Why a baseline model could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BaselineError {
    /// The footprint is invalid.
    #[error("{0}")]
    Footprint(FootprintError),
    /// The pusher friction coefficient is out of range.
    #[error("mu_pusher = {value}: must be finite and in [0, 10]")]
    MuPusher {
        /// The value given.
        value: f64,
    },
}


impl QuasiStaticModel {
    /// The model of an object with this footprint and pusher friction.
    pub fn new(footprint: &Footprint, mu_pusher: f64) -> Result<Self, BaselineError> {
        footprint.validate().map_err(BaselineError::Footprint)?;
        if !(mu_pusher.is_finite() && (0.0..=10.0).contains(&mu_pusher)) {
            return Err(BaselineError::MuPusher { value: mu_pusher });
        }
        let centroid = footprint.centroid();
        let c = footprint.mean_distance_from(centroid);
        Ok(QuasiStaticModel { vertices: footprint.vertices.clone(), mu_pusher, centroid, c })
    }

    /// `c = (1/A) ∫ |x - g| dA`, m: the limit surface's moment-to-force ratio.
    pub fn friction_radius(&self) -> f64 {
        self.c
    }

    /// The centre of friction (footprint centroid), object frame, m.
    pub fn centroid(&self) -> [f64; 2] {
        self.centroid
    }

    /// The pusher friction coefficient.
    pub fn mu_pusher(&self) -> f64 {
        self.mu_pusher
    }

    /// The object's velocity for a pusher moving at `speed` (m/s): `[vx, vy]`
    /// in m/s (object frame) and `omega` in rad/s. Equals `speed` times
    /// [`QuasiStaticModel::response`].
    pub fn velocity(&self, phi: f64, alpha: f64, speed: f64) -> [f64; 3] {
        let r = self.response_with_mode(phi, alpha).0;
        [r[0] * speed, r[1] * speed, r[2] * speed]
    }

    /// The normalized response `[vx, vy, omega]` (see the crate docs).
    /// Non-finite input gives NaN.
    pub fn response(&self, phi: f64, alpha: f64) -> [f64; 3] {
        self.response_with_mode(phi, alpha).0
    }

    /// The normalized response and the contact mode.
    pub fn response_with_mode(&self, phi: f64, alpha: f64) -> ([f64; 3], ContactMode) {
        if !(phi.is_finite() && alpha.is_finite()) {
            return ([f64::NAN; 3], ContactMode::Separation);
        }
        let Some(bp) = boundary_point(&self.vertices, wrap_2pi(phi)) else {
            return ([f64::NAN; 3], ContactMode::Separation);
        };
        let n = bp.inward_normal;
        let t = bp.tangent;
        let (sa, ca) = alpha.sin_cos();
        // Push direction: the inward normal turned by alpha (counter-clockwise).
        let d = [ca * n[0] - sa * n[1], sa * n[0] + ca * n[1]];
        let dn = dot(d, n);
        if dn <= 1e-12 {
            return ([0.0; 3], ContactMode::Separation);
        }
        let g = self.centroid;
        let r = [bp.point[0] - g[0], bp.point[1] - g[1]];
        let c2 = self.c * self.c;
        let rp = [-r[1], r[0]];
        // M = I + u uᵀ with u = r⊥ / c;  M⁻¹ = I - u uᵀ / (1 + |u|²).
        let m_mul = |f: [f64; 2]| {
            let k = dot(rp, f) / c2;
            [f[0] + k * rp[0], f[1] + k * rp[1]]
        };
        let m_inv_mul = |v: [f64; 2]| {
            let k = dot(rp, v) / (c2 + dot(rp, rp));
            [v[0] - k * rp[0], v[1] - k * rp[1]]
        };
        let twist = |f: [f64; 2], scale: f64| -> [f64; 3] {
            let w = dot(rp, f) / c2 * scale;
            let vg = [f[0] * scale, f[1] * scale];
            // Move the twist from the centroid g to the frame origin o:
            // v_o = v_g + w × (o - g) = v_g + w (g_y, -g_x).
            [vg[0] + w * g[1], vg[1] - w * g[0], w]
        };
        let mu = self.mu_pusher;
        let f = m_inv_mul(d);
        let (fn_, ft) = (dot(f, n), dot(f, t));
        if fn_ > 0.0 && ft.abs() <= mu * fn_ {
            return (twist(f, 1.0), ContactMode::Sticking);
        }
        // Sliding: the force is on a cone edge; the pusher's sliding velocity
        // relative to the contact point must point along that edge's tangential part.
        let mut fallback: Option<([f64; 3], ContactMode, f64)> = None;
        for sigma in [1.0, -1.0] {
            let fe = [n[0] + sigma * mu * t[0], n[1] + sigma * mu * t[1]];
            let ve = m_mul(fe);
            let ven = dot(ve, n);
            if ven <= 1e-12 {
                continue;
            }
            let kappa = dn / ven;
            let vs = [d[0] - kappa * ve[0], d[1] - kappa * ve[1]];
            let slide = sigma * dot(vs, t);
            let mode = if sigma > 0.0 { ContactMode::SlidingPositive } else { ContactMode::SlidingNegative };
            if slide >= 0.0 {
                return (twist(fe, kappa), mode);
            }
            if fallback.as_ref().is_none_or(|(_, _, s)| slide > *s) {
                fallback = Some((twist(fe, kappa), mode, slide));
            }
        }
        match fallback {
            Some((r, m, _)) => (r, m),
            None => ([0.0; 3], ContactMode::Separation),
        }
    }
}

impl ResponseModel for QuasiStaticModel {
    fn predict(&self, phi: f64, alpha: f64) -> [f64; 3] {
        self.response(phi, alpha)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::record::{quality, PokeRecord, Source};
    use poke_numeric::SplitMix64;
    use core::f64::consts::{FRAC_PI_2, PI, TAU};

    /// `n` pokes uniform in phi and alpha, answered by the baseline (a stand-in
    /// for real pokes, tests only).
    pub(crate) fn baseline_pokes(m: &QuasiStaticModel, object: &str, n: usize, seed: u64) -> Vec<PokeRecord> {
        let mut rng = SplitMix64::new(seed);
        (0..n)
            .map(|i| {
                let phi = rng.uniform(0.0, TAU);
                let alpha = crate::angles::wrap_pi(rng.uniform(-PI, PI));
                let r = m.response(phi, alpha);
                PokeRecord {
                    object: object.into(),
                    phi,
                    alpha,
                    speed: 0.02,
                    push_length: 0.02,
                    vx: r[0],
                    vy: r[1],
                    omega: r[2],
                    flags: quality::VALID,
                    t_start_ns: i as u64 * 3_000_000_000,
                    t_end_ns: i as u64 * 3_000_000_000 + 1_000_000_000,
                    source: Source::Commanded,
                }
            })
            .collect()
    }

    fn square() -> QuasiStaticModel {
        QuasiStaticModel::new(&Footprint::rectangle(0.09, 0.09), 0.3).unwrap()
    }

    #[test]
    fn central_normal_push_translates_straight() {
        let m = square();
        // phi = pi: centre of the -x face, alpha = 0: push along +x.
        let (r, mode) = m.response_with_mode(PI, 0.0);
        assert_eq!(mode, ContactMode::Sticking);
        assert!((r[0] - 1.0).abs() < 1e-12 && r[1].abs() < 1e-12 && r[2].abs() < 1e-12, "{r:?}");
        // The other faces.
        let r = m.response(FRAC_PI_2, 0.0); // +y face, push along -y
        assert!(r[0].abs() < 1e-12 && (r[1] + 1.0).abs() < 1e-12 && r[2].abs() < 1e-12, "{r:?}");
    }

    #[test]
    fn off_centre_push_rotates_away_from_the_contact_side() {
        let m = square();
        let h: f64 = 0.045;
        let a: f64 = 0.01; // contact on the -x face at y = +a, push along +x
        let phi = PI - (a / h).atan();
        let (r, mode) = m.response_with_mode(phi, 0.0);
        assert_eq!(mode, ContactMode::Sticking);
        assert!(r[2] < 0.0, "push on the +y side moving +x turns clockwise: {r:?}");
        // Independent closed form for a sticking normal push at offset a
        // (lever h along the normal): omega = -a / (c² + a² + h²),
        // vx = (c² + h²) / (c² + a² + h²), vy = -a h / (c² + a² + h²).
        let c = 0.09 * (2f64.sqrt() + (1.0 + 2f64.sqrt()).ln()) / 6.0;
        let den = c * c + a * a + h * h;
        assert!((r[2] + a / den).abs() < 1e-9, "omega {} vs {}", r[2], -a / den);
        assert!((r[0] - (c * c + h * h) / den).abs() < 1e-9);
        assert!((r[1] + a * h / den).abs() < 1e-9);
        // Mirror: contact on the -y side turns counter-clockwise.
        assert!(m.response(PI + (a / h).atan(), 0.0)[2] > 0.0);
    }

    #[test]
    fn pushes_pointing_away_give_zero() {
        let m = square();
        for alpha in [FRAC_PI_2 + 1e-9, 2.0, PI, -2.5, -FRAC_PI_2 - 0.01] {
            for phi in [0.0, 1.0, 3.0, 5.5] {
                let (r, mode) = m.response_with_mode(phi, alpha);
                assert_eq!(r, [0.0; 3]);
                assert_eq!(mode, ContactMode::Separation);
            }
        }
        // Continuity at the grazing angle: the response vanishes.
        let r = m.response(0.2, FRAC_PI_2 - 1e-6);
        assert!(r.iter().all(|v| v.abs() < 1e-4), "{r:?}");
    }

    #[test]
    fn response_is_independent_of_speed() {
        let m = square();
        for &(phi, alpha) in &[(0.3, 0.2), (2.0, -0.9), (4.0, 0.6)] {
            let r = m.response(phi, alpha);
            for speed in [0.005, 0.05, 0.5] {
                let v = m.velocity(phi, alpha, speed);
                for k in 0..3 {
                    assert!((v[k] / speed - r[k]).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn sticking_moves_the_contact_point_with_the_pusher_and_sliding_keeps_the_normal_speed() {
        let fp = Footprint::rectangle(0.08, 0.05);
        for mu in [0.0, 0.3, 1.0] {
            let m = QuasiStaticModel::new(&fp, mu).unwrap();
            for i in 0..200 {
                let phi = 0.0314 * i as f64;
                for alpha in [-1.2, -0.6, -0.1, 0.0, 0.25, 0.8, 1.4] {
                    let (r, mode) = m.response_with_mode(phi, alpha);
                    let bp = boundary_point(&fp.vertices, phi).unwrap();
                    let n = bp.inward_normal;
                    let d = [alpha.cos() * n[0] - alpha.sin() * n[1], alpha.sin() * n[0] + alpha.cos() * n[1]];
                    // Contact-point velocity: v_o + omega × p (origin = centroid here).
                    let p = bp.point;
                    let vc = [r[0] - r[2] * p[1], r[1] + r[2] * p[0]];
                    assert!((dot(vc, n) - dot(d, n)).abs() < 1e-9, "normal speed matches, mode {mode:?}");
                    match mode {
                        ContactMode::Sticking => {
                            assert!((vc[0] - d[0]).abs() < 1e-9 && (vc[1] - d[1]).abs() < 1e-9);
                        }
                        ContactMode::SlidingPositive | ContactMode::SlidingNegative => {
                            // The force (∝ v_g) lies on the friction-cone edge.
                            let f = [r[0], r[1]];
                            let ratio = dot(f, bp.tangent) / dot(f, n);
                            let s = if mode == ContactMode::SlidingPositive { 1.0 } else { -1.0 };
                            assert!((ratio - s * mu).abs() < 1e-9, "mu {mu} ratio {ratio}");
                            // The pusher slides the way the force's tangential part points.
                            let slide = dot([d[0] - vc[0], d[1] - vc[1]], bp.tangent);
                            assert!(s * slide >= -1e-12 || mu == 0.0);
                        }
                        ContactMode::Separation => panic!("inward push separated"),
                    }
                }
            }
        }
    }

    #[test]
    fn response_is_continuous_across_the_stick_slip_transition() {
        let m = square();
        let phi = 0.1;
        let mut prev = m.response(phi, -1.5);
        let mut modes = std::collections::HashSet::new();
        for k in 1..=3000 {
            let alpha = -1.5 + 3.0 * k as f64 / 3000.0;
            let (r, mode) = m.response_with_mode(phi, alpha);
            modes.insert(format!("{mode:?}"));
            // omega (rad/m) is compared as c * omega (dimensionless).
            let c = m.friction_radius();
            let jump = (r[0] - prev[0]).abs().max((r[1] - prev[1]).abs()).max(c * (r[2] - prev[2]).abs());
            assert!(jump < 0.005, "jump {jump} at alpha {alpha}");
            prev = r;
        }
        assert_eq!(modes.len(), 3, "{modes:?}");
    }

    #[test]
    fn bad_parameters_are_rejected() {
        let e = QuasiStaticModel::new(&Footprint::rectangle(0.1, 0.1), -0.1).unwrap_err();
        assert!(e.to_string().contains("mu_pusher = -0.1"));
        assert!(QuasiStaticModel::new(&Footprint { vertices: vec![] }, 0.3).is_err());
    }
}
