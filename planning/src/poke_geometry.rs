//! Where the pusher goes for a poke `(phi, alpha)`: pure planar geometry.
//!
//! Inputs are only what the learner knows without any physics: the object's
//! pose as perception reports it, its shape (the footprint polygon and height
//! from its description, i.e. what vision knows), the pusher's radius, the
//! tool's reachable box and the poke parameters. Nothing here models how the
//! object will respond.
//!
//! For a poke at point of contact `phi` and angle `alpha` (see the crate docs):
//! - contact point `c` = the pose applied to [`boundary_point`]`(phi)`;
//!   inward normal `n` (world); push direction `d` = `n` rotated by `alpha`
//!   counter-clockwise;
//! - **inward push** (`cos alpha > 0`): the pusher's centre touches the object
//!   at `c` when it is at `t = c - n r` (`r` the pusher radius). It starts at
//!   `start = t - d g` and travels `push_length = g + travel_after_contact`, so
//!   it meets the object after `g` (the *gap*). `g` is
//!   [`PokeGeometryConfig::gap`], lengthened to `min_clearance / cos alpha`
//!   for grazing angles so that the pusher descends at least `min_clearance`
//!   beside the object (the clearance of `start` from the edge's line is
//!   `g cos alpha`). Because the distance of the pusher's centre from a convex
//!   object is a convex function along the push line and decreases where it
//!   equals `r` (at `t`), the pusher touches the object first at `c`;
//! - **outward push** (`cos alpha <= 0`): the pusher starts just outside the
//!   boundary at `c`, `start = c - n (r + min_clearance)`, and travels the same
//!   `push_length = gap + travel_after_contact` away from it (it never touches
//!   the object: its distance from a convex object only grows).
//!
//! Heights: the push is at the robot's pushing height; the approach and the
//! retraction at `min(tool reach z max, object height + approach_clearance)`.
//! When that is not at least `min_overhead` above the object's top (Hoap-3:
//! the arm cannot lift the pusher over a 3 cm object), the approach is routed
//! around the object through up to four planar via points on a circle of
//! radius `circumradius + r + via_margin` around the object's centre.
//!
//! Tools mounted together (the Hoap-3's two sticks) move together: the setup
//! can carry [`TipMap`]s of the other tools' tips (`PokeSetup::companions`),
//! and then every route keeps those tips clear of the object as well (by
//! `path_clearance`, taking the other pushers as wide as this one), and a
//! poke whose push or descent would put another tip on the object is
//! refused ([`GeometryError::Companion`]). Where the arcs around the object
//! sweep another tip over it, the route is searched on a grid of the reach
//! box instead ([`crate::grid_route`]), between the radial projections of the
//! two ends on the via circle.

use crate::geometry_error::GeometryError;
use crate::poke_setup::PokeSetup;
use crate::route_around::route_around;
use crate::route_cache::RouteCache;
use core::f64::consts::PI;
use learner::boundary_point;
use poke_numeric::vec2::{add_scaled, rotate, to_world};

/// Longest push the controller accepts, m (CONTRACT.md: `0 < push_length <= 0.15`).
pub const MAX_PUSH_LENGTH: f64 = 0.15;
/// Most via points a poke request carries (CONTRACT.md: `n_via` 0..=4).
pub const MAX_VIA: usize = 4;

/// A planned poke in `world` (m), ready to be sent as a poke request.
#[derive(Debug, Clone, PartialEq)]
pub struct PokeGeometry {
    /// Point of contact, rad.
    pub phi: f64,
    /// Angle of contact, rad.
    pub alpha: f64,
    /// The contact point on the boundary, `world`.
    pub contact: [f64; 2],
    /// Unit inward normal at the contact point, `world`.
    pub inward_normal: [f64; 2],
    /// Unit push direction, `world` (the inward normal rotated by `alpha`).
    pub direction: [f64; 2],
    /// True if the push has an inward component (`cos alpha > 0`).
    pub inward: bool,
    /// Pusher centre where the push starts (outside the object).
    pub start: [f64; 2],
    /// Pusher centre where the push ends.
    pub end: [f64; 2],
    /// Pusher travel from `start` to `end`, m.
    pub push_length: f64,
    /// Pusher travel before the nominal contact (0 for outward pushes), m.
    pub gap: f64,
    /// Pusher travel after the nominal contact, m: the divisor of the
    /// response (`push_length - gap` inward, `push_length` outward).
    pub travel_after_contact: f64,
    /// Tip height of the push, m.
    pub push_height: f64,
    /// Tip height of the approach and retraction, m.
    pub approach_height: f64,
    /// Planar via points of the approach (at most [`MAX_VIA`]), `world`.
    pub via: Vec<[f64; 2]>,
}

impl PokeGeometry {
    /// Plans the poke `(phi, alpha)` on the object at `pose = [x, y, heading]`
    /// (as perceived). `from` is the pusher's current position (x, y): the
    /// approach starts there, and it is routed around the object through via
    /// points if the setup cannot lift the pusher over it. Fails if the poke
    /// does not fit the tool's reach box (draw another candidate then).
    pub fn plan(setup: &PokeSetup, pose: [f64; 3], phi: f64, alpha: f64, from: [f64; 2]) -> Result<Self, GeometryError> {
        Self::plan_cached(setup, pose, phi, alpha, from, &RouteCache::default())
    }

    /// [`PokeGeometry::plan`] for many pokes of one tool on the object at one
    /// pose (a planner's reachability hook): `cache`, made for `pose`, holds
    /// what their routes share. Use one cache per tool: it depends on the
    /// setup's reach box, pusher radius, clearances and companions (not on
    /// the push length).
    pub fn plan_cached(
        setup: &PokeSetup,
        pose: [f64; 3],
        phi: f64,
        alpha: f64,
        from: [f64; 2],
        cache: &RouteCache,
    ) -> Result<Self, GeometryError> {
        let inputs = [
            ("pose[0]", pose[0]),
            ("pose[1]", pose[1]),
            ("pose[2]", pose[2]),
            ("from[0]", from[0]),
            ("from[1]", from[1]),
        ];
        for (field, value) in inputs {
            if !value.is_finite() {
                return Err(GeometryError::Input { field, value, allowed: "finite" });
            }
        }
        if !(phi.is_finite() && (0.0..2.0 * PI).contains(&phi)) {
            return Err(GeometryError::Input { field: "phi", value: phi, allowed: "in [0, 2pi) rad" });
        }
        if !(alpha.is_finite() && alpha > -PI && alpha <= PI) {
            return Err(GeometryError::Input { field: "alpha", value: alpha, allowed: "in (-pi, pi] rad" });
        }
        let cfg = &setup.config;
        let r = setup.pusher_radius;
        let bp = boundary_point(&setup.vertices, phi)
            .ok_or(GeometryError::Input { field: "phi", value: phi, allowed: "a ray that meets the footprint" })?;
        let contact = to_world(pose, bp.point);
        let inward_normal = rotate(bp.inward_normal, pose[2]);
        let direction = rotate(inward_normal, alpha);
        let outward = [-inward_normal[0], -inward_normal[1]];
        let cos_a = alpha.cos();
        let inward = cos_a > 0.0;
        let (start, gap, travel) = if inward {
            let touch = add_scaled(contact, outward, r);
            let gap = cfg.gap.max(cfg.min_clearance / cos_a);
            (add_scaled(touch, direction, -gap), gap, cfg.travel_after_contact)
        } else {
            let start = add_scaled(contact, outward, r + cfg.min_clearance);
            (start, 0.0, cfg.gap + cfg.travel_after_contact)
        };
        let push_length = gap + travel;
        if push_length > MAX_PUSH_LENGTH {
            return Err(GeometryError::PushLength { value: push_length });
        }
        let end = add_scaled(start, direction, push_length);
        if !setup.in_reach(start) {
            return Err(setup.unreachable("start", start));
        }
        if !setup.in_reach(end) {
            return Err(setup.unreachable("end", end));
        }
        if !setup.companions.is_empty() {
            // The other tips must stay clear where this one descends and
            // along the push (beside the object as it was).
            let poly = setup.polygon_world(pose);
            let need = setup.pusher_radius + cfg.min_clearance;
            for (point, a, b) in [("start", start, start), ("push", start, end)] {
                // Exact below `need` only: the check stops at the first close pass.
                if let Some((clearance, tool)) = setup.companion_clearance_below(a, b, &poly, need) {
                    if clearance < need {
                        return Err(GeometryError::Companion { point, tool, clearance, need });
                    }
                }
            }
        }
        let via = if setup.lift_over { Vec::new() } else { route_around(setup, pose, from, start, Some(cache))? };
        Ok(PokeGeometry {
            phi,
            alpha,
            contact,
            inward_normal,
            direction,
            inward,
            start,
            end,
            push_length,
            gap,
            travel_after_contact: travel,
            push_height: setup.push_height,
            approach_height: setup.approach_height,
            via,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::poke_geometry_config::PokeGeometryConfig;
    use poke_description::TipMap;
    use poke_numeric::vec2::dist;

    fn square_setup(reach: f64, approach_top: f64) -> PokeSetup {
        let h = 0.045;
        PokeSetup::new(
            &[[-h, -h], [h, -h], [h, h], [-h, h]],
            0.04,
            0.005,
            [-reach, -reach, 0.005],
            [reach, reach, approach_top],
            0.015,
            PokeGeometryConfig::default(),
        )
        .unwrap()
    }

    /// A second tool's tip 15 cm ahead (+x) of this one, at the same height.
    fn with_companion_ahead(setup: PokeSetup, dx: f64) -> PokeSetup {
        let (min, max) = ([setup.reach_min[0], setup.reach_min[1]], [setup.reach_max[0], setup.reach_max[1]]);
        let map = TipMap::new(1, min, max, [2, 2], vec![[dx, 0.0, 0.0]; 4]).unwrap();
        setup.with_companions(vec![map])
    }

    #[test]
    fn a_route_cache_changes_no_poke() {
        // A companion that sweeps the object for many approaches, so routes
        // go to the grid search; one cache per pose, shared by every poke.
        let setup = with_companion_ahead(square_setup(0.2, 0.03), 0.15);
        let (mut grid_routes, mut same, mut searched) = (0, 0, 0);
        for (k, pose) in [[0.0, 0.0, 0.0], [0.005, -0.01, 0.3], [-0.01, 0.01, 1.0]].into_iter().enumerate() {
            let cache = RouteCache::new(pose);
            let from = [[-0.2, 0.1], [-0.2, -0.1], [-0.19, 0.12]][k];
            for i in 0..24 {
                for j in 0..6 {
                    let (phi, alpha) = (i as f64 * PI / 12.0, -1.2 + j as f64 * 0.5);
                    let plain = PokeGeometry::plan(&setup, pose, phi, alpha, from);
                    let cached = PokeGeometry::plan_cached(&setup, pose, phi, alpha, from, &cache);
                    assert_eq!(plain, cached, "pose {pose:?}, phi {phi}, alpha {alpha}");
                    same += 1;
                    grid_routes += plain.is_ok_and(|g| g.via.len() > 2) as usize;
                }
            }
            searched += cache.grid.get().is_some() as usize;
            // Asked about another pose, the cache (full of this pose's grid) is not used.
            let other = [pose[0] + 0.01, pose[1], pose[2] + 0.2];
            for i in 0..24 {
                let (phi, alpha) = (i as f64 * PI / 12.0, 0.3);
                assert_eq!(PokeGeometry::plan(&setup, other, phi, alpha, from), PokeGeometry::plan_cached(&setup, other, phi, alpha, from, &cache));
            }
        }
        println!("{same} pokes, {grid_routes} with more than two via points, {searched} of 3 poses searched the grid");
        assert!(grid_routes > 0 && searched == 3, "routes go round the companion on the grid");
    }

    #[test]
    fn route_keeps_the_other_tools_tip_clear_of_the_object_too() {
        let setup = with_companion_ahead(square_setup(0.2, 0.03), 0.15);
        assert!(!setup.lift_over);
        let pose = [0.0, 0.0, 0.0];
        let (from, to) = ([-0.2, 0.1], [-0.2, -0.1]);
        // The straight way is clear for this tip (x = -0.2) but sweeps the
        // companion (x = -0.05) through the object's edge.
        let need = setup.pusher_radius + setup.config.path_clearance;
        assert!(outside_distance(pose, 0.045, [-0.05, 0.0]) < need);
        let via = setup.route(pose, from, to).unwrap();
        assert!(!via.is_empty() && via.len() <= MAX_VIA, "{via:?}");
        let mut way = vec![from];
        way.extend(via.iter().copied());
        way.push(to);
        for w in way.windows(2) {
            for k in 0..=200 {
                let t = k as f64 / 200.0;
                let p = [w[0][0] + (w[1][0] - w[0][0]) * t, w[0][1] + (w[1][1] - w[0][1]) * t];
                let c = [p[0] + 0.15, p[1]];
                assert!(outside_distance(pose, 0.045, p) >= need - 1e-6, "this tip at {p:?} on {way:?}");
                assert!(outside_distance(pose, 0.045, c) >= need - 1e-3, "companion at {c:?} on {way:?}");
            }
        }
        // Without the companion the straight way is taken.
        assert!(square_setup(0.2, 0.03).route(pose, from, to).unwrap().is_empty());
    }

    #[test]
    fn poke_that_would_put_the_other_tip_on_the_object_is_refused() {
        // The companion 6 cm ahead: pushing the object's -x side inwards
        // (phi = pi, alpha = 0) puts it over the object.
        let setup = with_companion_ahead(square_setup(0.2, 0.03), 0.06);
        let e = PokeGeometry::plan(&setup, [0.0, 0.0, 0.0], PI, 0.0, [-0.15, 0.0]).unwrap_err();
        assert!(matches!(e, GeometryError::Companion { point: "start", tool: 1, .. }), "{e}");
        assert!(e.to_string().starts_with("start: the tip of tool 1 (on the same hand) passes 0.0 mm from the object"), "{e}");
        // From the +x side the companion is 6 cm beyond the pusher, away from the object.
        assert!(PokeGeometry::plan(&setup, [0.0, 0.0, 0.0], 0.0, 0.0, [0.15, 0.0]).is_ok());
    }

    /// Signed distance of `p` from the square of half size `h` at `pose`
    /// (positive outside), computed independently in the object frame.
    fn outside_distance(pose: [f64; 3], h: f64, p: [f64; 2]) -> f64 {
        let (s, c) = pose[2].sin_cos();
        let d = [p[0] - pose[0], p[1] - pose[1]];
        let q = [c * d[0] + s * d[1], -s * d[0] + c * d[1]];
        let ex = (q[0].abs() - h).max(0.0);
        let ey = (q[1].abs() - h).max(0.0);
        if ex > 0.0 || ey > 0.0 {
            ex.hypot(ey)
        } else {
            -(h - q[0].abs()).min(h - q[1].abs())
        }
    }

    #[test]
    fn direction_follows_alpha_from_the_inward_normal() {
        let s = square_setup(0.3, 0.15);
        let pose = [0.01, -0.02, 0.0];
        // phi = pi: the contact is on the -x face; the inward normal is +x.
        let g = PokeGeometry::plan(&s, pose, PI, 0.0, [0.0, 0.0]).unwrap();
        assert!((g.contact[0] - (0.01 - 0.045)).abs() < 1e-12 && (g.contact[1] + 0.02).abs() < 1e-12);
        assert!((g.direction[0] - 1.0).abs() < 1e-12 && g.direction[1].abs() < 1e-12);
        // alpha = +30 deg turns the push CCW: towards +y, i.e. decreasing phi on that face.
        let g = PokeGeometry::plan(&s, pose, PI, 30f64.to_radians(), [0.0, 0.0]).unwrap();
        assert!((g.direction[0] - 30f64.to_radians().cos()).abs() < 1e-12);
        assert!((g.direction[1] - 30f64.to_radians().sin()).abs() < 1e-12);
        // A heading turns everything with the object: phi = 0 face at heading 90 deg is +y.
        let g = PokeGeometry::plan(&s, [0.0, 0.0, PI / 2.0], 0.0, 0.0, [0.0, 0.0]).unwrap();
        assert!((g.contact[1] - 0.045).abs() < 1e-12 && g.contact[0].abs() < 1e-12);
        assert!((g.direction[1] + 1.0).abs() < 1e-12);
        // alpha = pi points straight away.
        let g = PokeGeometry::plan(&s, pose, PI, PI, [0.0, 0.0]).unwrap();
        assert!((g.direction[0] + 1.0).abs() < 1e-12 && !g.inward);
    }

    #[test]
    fn start_is_outside_the_object_and_contact_comes_after_the_gap() {
        let s = square_setup(0.3, 0.15);
        let pose = [0.02, 0.01, 0.7];
        let r = s.pusher_radius;
        let mut rng = poke_numeric::SplitMix64::new(5);
        for _ in 0..2000 {
            let phi = rng.uniform(0.0, 2.0 * PI - 1e-9);
            let alpha = rng.uniform(-PI + 1e-9, PI);
            let g = match PokeGeometry::plan(&s, pose, phi, alpha, [0.0, 0.0]) {
                Ok(g) => g,
                Err(GeometryError::PushLength { .. }) => {
                    assert!(alpha.cos() < s.config.min_clearance / (MAX_PUSH_LENGTH - 0.03) + 1e-12);
                    continue;
                }
                Err(e) => panic!("{e}"),
            };
            // The pusher surface is at least min_clearance from the object at the start.
            let d0 = outside_distance(pose, 0.045, g.start) - r;
            assert!(d0 >= s.config.min_clearance - 1e-9, "phi {phi} alpha {alpha}: start clearance {d0}");
            assert!((dist(g.start, g.end) - g.push_length).abs() < 1e-12);
            // Walk the push line: no contact before the gap; inward pushes touch at the gap.
            let n = 400;
            let mut first_touch = None;
            for k in 0..=n {
                let t = g.push_length * k as f64 / n as f64;
                let p = add_scaled(g.start, g.direction, t);
                if outside_distance(pose, 0.045, p) < r - 1e-9 && first_touch.is_none() {
                    first_touch = Some(t);
                }
            }
            if g.inward {
                let t = first_touch.expect("inward push never touches");
                assert!(t >= g.gap - g.push_length / n as f64 - 1e-9, "touched at {t} before the gap {}", g.gap);
                assert!(t <= g.gap + 2.0 * g.push_length / n as f64, "touched at {t}, gap {}", g.gap);
                // The touch is at the contact point.
                let p = add_scaled(g.start, g.direction, g.gap);
                assert!((dist(p, g.contact) - r).abs() < 1e-9);
                assert!((g.travel_after_contact - (g.push_length - g.gap)).abs() < 1e-12);
            } else {
                assert!(first_touch.is_none(), "outward push phi {phi} alpha {alpha} touched at {first_touch:?}");
                assert_eq!(g.travel_after_contact, g.push_length);
            }
        }
    }

    #[test]
    fn unreachable_pokes_are_refused_naming_the_point() {
        let s = square_setup(0.2, 0.15);
        // Object near the +x edge of the box: pushing it from +x (phi = 0) starts outside.
        let e = PokeGeometry::plan(&s, [0.17, 0.0, 0.0], 0.0, 0.0, [0.0, 0.0]).unwrap_err();
        match e {
            GeometryError::Unreachable { point, value, .. } => {
                assert_eq!(point, "start");
                assert!((value[0] - (0.17 + 0.045 + 0.005 + 0.02)).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
        assert!(e.to_string().contains("start = [0.2400"), "{e}");
        let e = PokeGeometry::plan(&s, [0.0, 0.0, 0.0], 7.0, 0.0, [0.0, 0.0]).unwrap_err();
        assert!(e.to_string().contains("phi = 7"), "{e}");
    }

    #[test]
    fn heights_lift_over_when_the_arm_can_and_go_around_when_not() {
        let s = square_setup(0.3, 0.15);
        assert!((s.approach_height - 0.065).abs() < 1e-12 && s.lift_over);
        let g = PokeGeometry::plan(&s, [0.0; 3], 0.0, 0.0, [-0.2, 0.0]).unwrap();
        assert!(g.via.is_empty());
        let low = square_setup(0.3, 0.045);
        assert!((low.approach_height - 0.045).abs() < 1e-12 && !low.lift_over);
    }

    #[test]
    fn vias_avoid_the_object() {
        let s = square_setup(0.3, 0.04);
        assert!(!s.lift_over);
        let need = s.pusher_radius + s.config.path_clearance;
        let mut rng = poke_numeric::SplitMix64::new(9);
        let mut routed = 0;
        for _ in 0..500 {
            let pose = [rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), rng.uniform(-PI, PI)];
            let phi = rng.uniform(0.0, 2.0 * PI - 1e-9);
            let alpha = rng.uniform(-1.2, 1.2);
            // The pusher starts touching the object somewhere (after a push).
            let phi_from = rng.uniform(0.0, 2.0 * PI - 1e-9);
            let bp = boundary_point(&s.vertices, phi_from).unwrap();
            let from = add_scaled(to_world(pose, bp.point), rotate(bp.inward_normal, pose[2]), -s.pusher_radius);
            let g = match PokeGeometry::plan(&s, pose, phi, alpha, from) {
                Ok(g) => g,
                Err(GeometryError::NoRoute { .. }) => continue,
                Err(e) => panic!("{e}"),
            };
            assert!(g.via.len() <= MAX_VIA);
            if !g.via.is_empty() {
                routed += 1;
            }
            // Every leg of the approach keeps the pusher off the object,
            // checked by sampling points (independent of the segment distance).
            let mut pts = vec![from];
            pts.extend(g.via.iter().copied());
            pts.push(g.start);
            for (i, w) in pts.windows(2).enumerate() {
                for k in 0..=200 {
                    let p = add_scaled(w[0], [w[1][0] - w[0][0], w[1][1] - w[0][1]], k as f64 / 200.0);
                    let d = outside_distance(pose, 0.045, p);
                    if i == 0 {
                        // The first leg leaves the object radially from contact.
                        assert!(d >= s.pusher_radius - 1e-9, "leg 0 at {p:?}: distance {d}");
                    } else {
                        assert!(d >= need - 1e-6, "leg {i} at {p:?}: distance {d} < {need}");
                    }
                }
            }
        }
        assert!(routed > 200, "only {routed} of 500 pokes went around");
    }

    #[test]
    fn bad_setups_are_refused_naming_the_field() {
        let v = [[-0.01, -0.01], [0.01, -0.01], [0.01, 0.01], [-0.01, 0.01]];
        let cfg = PokeGeometryConfig { gap: -1.0, ..PokeGeometryConfig::default() };
        let e = PokeSetup::new(&v, 0.03, 0.005, [-0.1; 3], [0.1; 3], 0.01, cfg).unwrap_err();
        assert_eq!(e.to_string(), "poke_geometry.gap = -1: must be finite and > 0 m");
        let e = PokeSetup::new(&v, 0.03, 0.005, [-0.1, -0.1, 0.005], [0.1, 0.1, 0.01], 0.01, PokeGeometryConfig::default())
            .unwrap_err();
        assert!(matches!(e, GeometryError::Heights { .. }), "{e}");
        let e = PokeSetup::new(&v[..2], 0.03, 0.005, [-0.1; 3], [0.1; 3], 0.0, PokeGeometryConfig::default()).unwrap_err();
        assert!(matches!(e, GeometryError::Footprint(_)), "{e}");
    }
}
