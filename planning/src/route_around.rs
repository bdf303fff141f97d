//! Routes of the pusher around the object at the approach height: arcs of
//! via points on a circle around it, or a grid search when the arcs sweep
//! another tool's tip over it (see [`crate::poke_geometry`]).

use crate::geometry_error::GeometryError;
use crate::grid_route::FreeGrid;
use crate::poke_geometry::MAX_VIA;
use crate::poke_setup::PokeSetup;
use crate::route_cache::RouteCache;
use core::f64::consts::PI;
use poke_numeric::polygon::segment_polygon_distance;
use poke_numeric::vec2::dist;
use poke_numeric::wrap_angle;

/// Grid spacing of the route search with other tools' tips, m.
const ROUTE_CELL: f64 = 0.005;

/// Via points from `from` to `start` around the object (empty if the direct
/// way clears it). The first via is the radial projection of `from` on the
/// via circle and the last that of `start`: radial legs are safe for a convex
/// object (the distance from it grows along a ray from its centre); the arcs
/// between are chords short enough to clear the object's circumcircle.
pub(crate) fn route_around(
    setup: &PokeSetup,
    pose: [f64; 3],
    from: [f64; 2],
    start: [f64; 2],
    cache: Option<&RouteCache>,
) -> Result<Vec<[f64; 2]>, GeometryError> {
    let cfg = &setup.config;
    let poly = setup.polygon_world(pose);
    let need = setup.pusher_radius + cfg.path_clearance;
    let clears = |a: [f64; 2], b: [f64; 2]| segment_polygon_distance(a, b, &poly) >= need;
    let others_clear = |a: [f64; 2], b: [f64; 2]| setup.companions_clear(a, b, &poly, need);
    if clears(from, start) && others_clear(from, start) {
        return Ok(Vec::new());
    }
    let c = [pose[0], pose[1]];
    let radius = setup.circumradius + setup.pusher_radius + cfg.via_margin;
    // A chord of the circle clears the circumcircle by `need` if its half
    // angle is at most acos((circumradius + need) / radius).
    let max_step = 2.0 * ((setup.circumradius + need) / radius).clamp(-1.0, 1.0).acos();
    let ta = (from[1] - c[1]).atan2(from[0] - c[0]);
    let tb = (start[1] - c[1]).atan2(start[0] - c[0]);
    let short = wrap_angle(tb - ta);
    let long = if short >= 0.0 { short - 2.0 * PI } else { short + 2.0 * PI };
    let mut best: Option<Vec<[f64; 2]>> = None;
    let mut fewest = usize::MAX;
    for sweep in [short, long] {
        let steps = ((sweep.abs() / max_step).ceil() as usize).max(1);
        let mut pts: Vec<[f64; 2]> = (0..=steps)
            .map(|k| {
                let t = ta + sweep * k as f64 / steps as f64;
                [c[0] + radius * t.cos(), c[1] + radius * t.sin()]
            })
            .collect();
        // Drop the radial end points where the direct leg clears anyway.
        if pts.len() >= 2 && clears(from, pts[1]) {
            pts.remove(0);
        }
        if pts.len() >= 2 && clears(pts[pts.len() - 2], start) {
            pts.pop();
        }
        fewest = fewest.min(pts.len());
        // The arcs keep this tip clear by construction; the other tips are checked.
        let legs_clear = || {
            let mut way = vec![from];
            way.extend(pts.iter().copied());
            way.push(start);
            way.windows(2).all(|w| others_clear(w[0], w[1]))
        };
        if pts.len() <= MAX_VIA && pts.iter().all(|p| setup.in_reach(*p)) && legs_clear() {
            if best.as_ref().is_none_or(|b| pts.len() < b.len()) {
                best = Some(pts);
            }
        }
    }
    if best.is_none() && !setup.companions.is_empty() {
        best = route_on_grid(setup, pose, &poly, radius, from, start, need, cache);
    }
    best.ok_or(GeometryError::NoRoute { needed: fewest })
}

/// The route around the object when the arcs sweep another tool's tip over
/// it: radially out from `from` to the via circle, a grid search through the
/// reach box where every tip clears the object, radially in to `start`.
#[allow(clippy::too_many_arguments)]
fn route_on_grid(
    setup: &PokeSetup,
    pose: [f64; 3],
    poly: &[[f64; 2]],
    radius: f64,
    from: [f64; 2],
    start: [f64; 2],
    need: f64,
    cache: Option<&RouteCache>,
) -> Option<Vec<[f64; 2]>> {
    let centre = [pose[0], pose[1]];
    let radial = |p: [f64; 2]| {
        let t = (p[1] - centre[1]).atan2(p[0] - centre[0]);
        let d = dist(p, centre);
        if d >= radius {
            p
        } else {
            [centre[0] + radius * t.cos(), centre[1] + radius * t.sin()]
        }
    };
    let (a, b) = (radial(from), radial(start));
    let others = |p: [f64; 2], q: [f64; 2]| setup.companions_clear(p, q, poly, need);
    if !(setup.in_reach(a) && setup.in_reach(b) && others(from, a) && others(b, start)) {
        return None;
    }
    // Half a cell of margin: grid legs between free points are not checked.
    let margin = 0.5 * ROUTE_CELL;
    let free = |p: [f64; 2]| {
        segment_polygon_distance(p, p, poly) >= need + margin && setup.companions_clear(p, p, poly, need + margin)
    };
    let ok = |p: [f64; 2], q: [f64; 2]| segment_polygon_distance(p, q, poly) >= need && others(p, q);
    let (lo, hi) = ([setup.reach_min[0], setup.reach_min[1]], [setup.reach_max[0], setup.reach_max[1]]);
    let build = || FreeGrid::new(lo, hi, ROUTE_CELL, free);
    let path = if ok(a, b) {
        vec![a, b]
    } else {
        match cache {
            Some(cache) => cache.route(pose, a, b, build, ok)?,
            None => build()?.route(a, b, ok)?,
        }
    };
    let mut via: Vec<[f64; 2]> = Vec::new();
    for p in std::iter::once(a).chain(path.into_iter()).chain(std::iter::once(b)) {
        if via.last().is_none_or(|l| dist(*l, p) > 1e-6) && dist(p, from) > 1e-6 && dist(p, start) > 1e-6 {
            via.push(p);
        }
    }
    (via.len() <= MAX_VIA).then_some(via)
}
