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

use crate::footprint::{boundary_point, Footprint, FootprintError};
use crate::grid_route::{Distances, Exit, FreeGrid};
use std::cell::{OnceCell, RefCell};
use poke_description::TipMap;
use core::f64::consts::PI;
use core::fmt;
use serde::{Deserialize, Serialize};

/// Longest push the controller accepts, m (CONTRACT.md: `0 < push_length <= 0.15`).
pub const MAX_PUSH_LENGTH: f64 = 0.15;
/// Most via points a poke request carries (CONTRACT.md: `n_via` 0..=4).
pub const MAX_VIA: usize = 4;
/// Step along a path at which the other tools' tips are checked, m (their
/// offset from this tip changes by ~1 mm per cm: straight between samples).
const COMPANION_STEP: f64 = 0.02;
/// Grid spacing of the route search with other tools' tips, m.
const ROUTE_CELL: f64 = 0.005;

/// Lengths of the poke geometry, m (a TOML table; every key optional).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PokeGeometryConfig {
    /// Pusher travel from the start to the nominal contact (inward pushes), m.
    pub gap: f64,
    /// Pusher travel after the nominal contact, m.
    pub travel_after_contact: f64,
    /// Least distance between the pusher's surface and the object's boundary
    /// where the pusher descends, m.
    pub min_clearance: f64,
    /// Approach height above the object's top (capped by the tool's reach), m.
    pub approach_clearance: f64,
    /// The pusher passes over the object only if the approach height is at
    /// least this much above the object's top; otherwise it goes around, m.
    pub min_overhead: f64,
    /// Radius of the via circle beyond `circumradius + pusher radius`, m.
    pub via_margin: f64,
    /// Least distance between the pusher's surface and the object along the
    /// approach when it goes around the object, m.
    pub path_clearance: f64,
}

impl Default for PokeGeometryConfig {
    fn default() -> Self {
        PokeGeometryConfig {
            gap: 0.02,
            travel_after_contact: 0.03,
            // The perceived object and the commanded pusher disagree by up to
            // ~1 cm on the simulated PA-10 (its kinematic error has a 12 mm z
            // component that the camera calibration maps into x, y): a
            // pusher descending 4 mm beside the object landed on it.
            min_clearance: 0.012,
            approach_clearance: 0.025,
            min_overhead: 0.01,
            via_margin: 0.015,
            path_clearance: 0.004,
        }
    }
}

impl PokeGeometryConfig {
    /// Checks every field: all finite, `gap`, `travel_after_contact`,
    /// `approach_clearance` and `via_margin` > 0, the clearances >= 0, and
    /// `path_clearance < via_margin` (else no chord of the via circle clears).
    pub fn validate(&self) -> Result<(), GeometryError> {
        let positive = [
            ("gap", self.gap),
            ("travel_after_contact", self.travel_after_contact),
            ("approach_clearance", self.approach_clearance),
            ("via_margin", self.via_margin),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(GeometryError::Config { field, value, allowed: "finite and > 0 m" });
            }
        }
        let non_negative =
            [("min_clearance", self.min_clearance), ("min_overhead", self.min_overhead), ("path_clearance", self.path_clearance)];
        for (field, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(GeometryError::Config { field, value, allowed: "finite and >= 0 m" });
            }
        }
        if self.path_clearance >= self.via_margin {
            return Err(GeometryError::Config {
                field: "path_clearance",
                value: self.path_clearance,
                allowed: "< via_margin",
            });
        }
        if self.gap + self.travel_after_contact > MAX_PUSH_LENGTH {
            return Err(GeometryError::Config {
                field: "travel_after_contact",
                value: self.travel_after_contact,
                allowed: "gap + travel_after_contact <= 0.15 m",
            });
        }
        Ok(())
    }
}

/// Why a poke geometry could not be planned (the candidate is then dropped).
#[derive(Debug, Clone, PartialEq)]
pub enum GeometryError {
    /// A configuration value is out of range.
    Config {
        /// The field of [`PokeGeometryConfig`] or of the setup.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        allowed: &'static str,
    },
    /// The footprint is not usable.
    Footprint(FootprintError),
    /// A poke parameter or the pose is out of range or not finite.
    Input {
        /// `phi`, `alpha`, `pose[0]`, ..., `from[1]`.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        allowed: &'static str,
    },
    /// The approach height is not above the push height.
    Heights {
        /// Approach height, m.
        approach: f64,
        /// Push height, m.
        push: f64,
    },
    /// The push would be longer than [`MAX_PUSH_LENGTH`] (a grazing angle needs
    /// a long run-up to keep the descent clear of the object).
    PushLength {
        /// The push length needed, m.
        value: f64,
    },
    /// A point of the poke lies outside the tool's reachable box.
    Unreachable {
        /// `start`, `end` or `via`.
        point: &'static str,
        /// The point (x, y), m.
        value: [f64; 2],
        /// The box's lower corner (x, y), m.
        reach_min: [f64; 2],
        /// The box's upper corner (x, y), m.
        reach_max: [f64; 2],
    },
    /// No route around the object with at most [`MAX_VIA`] via points inside the reach box.
    NoRoute {
        /// Via points the shortest route around needs.
        needed: usize,
    },
    /// Another tool's tip (on the same hand) would come too close to the object.
    Companion {
        /// Where: `start` (the descent), `push`, or `route`.
        point: &'static str,
        /// Index of that tool.
        tool: usize,
        /// Its distance from the object's footprint where the check found
        /// it too close (not necessarily the least along the way), m.
        clearance: f64,
        /// The distance it needs, m.
        need: f64,
    },
}

impl fmt::Display for GeometryError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GeometryError::Config { field, value, allowed } => write!(f, "poke_geometry.{field} = {value}: must be {allowed}"),
            GeometryError::Footprint(e) => write!(f, "poke geometry: {e}"),
            GeometryError::Input { field, value, allowed } => write!(f, "poke {field} = {value}: must be {allowed}"),
            GeometryError::Heights { approach, push } => write!(
                f,
                "approach height = {approach} m: must be above the push height {push} m (tool reach z max too low)"
            ),
            GeometryError::PushLength { value } => {
                write!(f, "push_length = {value} m: must be <= {MAX_PUSH_LENGTH} m (grazing angle)")
            }
            GeometryError::Unreachable { point, value, reach_min, reach_max } => write!(
                f,
                "{point} = [{:.4}, {:.4}] m: must be inside the tool's reach box x {:.3}..{:.3}, y {:.3}..{:.3} m",
                value[0], value[1], reach_min[0], reach_max[0], reach_min[1], reach_max[1]
            ),
            GeometryError::NoRoute { needed } => write!(
                f,
                "route around the object: {needed} via points needed inside the reach box: allowed at most {MAX_VIA}"
            ),
            GeometryError::Companion { point, tool, clearance, need } => write!(
                f,
                "{point}: the tip of tool {tool} (on the same hand) passes {:.1} mm from the object: must be >= {:.1} mm",
                clearance * 1e3,
                need * 1e3
            ),
        }
    }
}

impl std::error::Error for GeometryError {}

/// What stays fixed over a campaign: object shape, pusher, tool and heights.
#[derive(Debug, Clone, PartialEq)]
pub struct PokeSetup {
    /// Footprint vertices, object frame (origin at the object's centre), m.
    pub vertices: Vec<[f64; 2]>,
    /// Largest distance of a vertex from the object's centre, m.
    pub circumradius: f64,
    /// Object height, m.
    pub object_height: f64,
    /// Pusher (cylinder) radius, m.
    pub pusher_radius: f64,
    /// Tool's reachable box, lower corner (x, y, z), `world`, m.
    pub reach_min: [f64; 3],
    /// Tool's reachable box, upper corner (x, y, z), `world`, m.
    pub reach_max: [f64; 3],
    /// Tip height during the push (the robot's pushing height), m.
    pub push_height: f64,
    /// Approach and retraction height, m.
    pub approach_height: f64,
    /// True if the approach passes over the object (no via points needed).
    pub lift_over: bool,
    /// The lengths of the geometry.
    pub config: PokeGeometryConfig,
    /// The other tools' tips while this tool works (empty for a robot with
    /// one tool, or when they pass over the object): kept clear of it too.
    pub companions: Vec<TipMap>,
}

impl PokeSetup {
    /// Validates the inputs and derives the heights (see the module docs).
    pub fn new(
        vertices: &[[f64; 2]],
        object_height: f64,
        pusher_radius: f64,
        reach_min: [f64; 3],
        reach_max: [f64; 3],
        push_height: f64,
        config: PokeGeometryConfig,
    ) -> Result<Self, GeometryError> {
        config.validate()?;
        Footprint::new(vertices.to_vec()).map_err(GeometryError::Footprint)?;
        let checks = [
            ("object_height", object_height, object_height > 0.0, "finite and > 0 m"),
            ("pusher_radius", pusher_radius, pusher_radius > 0.0, "finite and > 0 m"),
            ("push_height", push_height, push_height >= reach_min[2], ">= the tool's reach z min"),
        ];
        for (field, value, ok, allowed) in checks {
            if !(value.is_finite() && ok) {
                return Err(GeometryError::Config { field, value, allowed });
            }
        }
        for k in 0..3 {
            if !(reach_min[k].is_finite() && reach_max[k].is_finite() && reach_min[k] < reach_max[k]) {
                return Err(GeometryError::Config {
                    field: "reach_max",
                    value: reach_max[k],
                    allowed: "finite and > reach_min on every axis",
                });
            }
        }
        let approach_height = reach_max[2].min(object_height + config.approach_clearance);
        if approach_height <= push_height {
            return Err(GeometryError::Heights { approach: approach_height, push: push_height });
        }
        let lift_over = approach_height >= object_height + config.min_overhead;
        let circumradius = vertices.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max);
        Ok(PokeSetup {
            vertices: vertices.to_vec(),
            circumradius,
            object_height,
            pusher_radius,
            reach_min,
            reach_max,
            push_height,
            approach_height,
            lift_over,
            config,
            companions: Vec::new(),
        })
    }

    /// The setup with the other tools' tip maps (see the module docs).
    pub fn with_companions(mut self, companions: Vec<TipMap>) -> Self {
        self.companions = companions;
        self
    }

    /// The least distance of the other tools' tips from the footprint `poly`
    /// while this tool's tip moves straight from `a` to `b`, with the tool
    /// it is; `None` without companions.
    pub fn companion_clearance(&self, a: [f64; 2], b: [f64; 2], poly: &[[f64; 2]]) -> Option<(f64, usize)> {
        self.companion_clearance_below(a, b, poly, f64::INFINITY)
    }

    /// [`PokeSetup::companion_clearance`], exact only below `enough`: a
    /// companion path that clears the object's circumcircle by `enough`
    /// counts as that far without the polygon test, and the first path
    /// found closer than `enough` is returned at once.
    fn companion_clearance_below(&self, a: [f64; 2], b: [f64; 2], poly: &[[f64; 2]], enough: f64) -> Option<(f64, usize)> {
        let n = poly.len().max(1) as f64;
        let centre = poly.iter().fold([0.0; 2], |c, p| [c[0] + p[0] / n, c[1] + p[1] / n]);
        let radius = poly.iter().map(|p| dist(*p, centre)).fold(0.0, f64::max);
        let steps = ((dist(a, b) / COMPANION_STEP).ceil() as usize).max(1);
        let mut worst: Option<(f64, usize)> = None;
        for m in &self.companions {
            let mut prev = m.companion_xy(a);
            let mut d = f64::INFINITY;
            for k in 0..=steps {
                let c = if k == 0 { prev } else { m.companion_xy(add(a, [b[0] - a[0], b[1] - a[1]], k as f64 / steps as f64)) };
                // Far from the circumcircle: clear without the polygon test.
                let dc = point_segment_distance(centre, prev, c) - radius;
                let dk = if dc >= enough { dc } else { segment_polygon_distance(prev, c, poly) };
                d = d.min(dk);
                prev = c;
                if d < enough && enough.is_finite() {
                    break;
                }
            }
            if worst.is_none_or(|w| d < w.0) {
                worst = Some((d, m.tool));
            }
            if d < enough && enough.is_finite() {
                break;
            }
        }
        worst
    }

    /// The companions pass `a` → `b` at least `need` from `poly`.
    fn companions_clear(&self, a: [f64; 2], b: [f64; 2], poly: &[[f64; 2]], need: f64) -> bool {
        self.companion_clearance_below(a, b, poly, need).is_none_or(|(d, _)| d >= need)
    }

    /// The footprint polygon in `world` for an object at `pose = [x, y, heading]`.
    pub fn polygon_world(&self, pose: [f64; 3]) -> Vec<[f64; 2]> {
        self.vertices.iter().map(|p| to_world(pose, *p)).collect()
    }

    /// True if the object's centre `xy` is in the pokeable region: the tool's
    /// reach box (x, y) shrunk by the circumradius plus `margin` on each side.
    pub fn pokeable(&self, xy: [f64; 2], margin: f64) -> bool {
        let m = self.circumradius + margin;
        (0..2).all(|k| xy[k] >= self.reach_min[k] + m && xy[k] <= self.reach_max[k] - m)
    }

    /// The centre of the tool's reach box (x, y), m.
    pub fn home(&self) -> [f64; 2] {
        [(self.reach_min[0] + self.reach_max[0]) * 0.5, (self.reach_min[1] + self.reach_max[1]) * 0.5]
    }

    /// Via points for moving the pusher from `from` to `to` (x, y, both
    /// outside the object) at the approach height without touching the object
    /// at `pose`: empty if the setup lifts the pusher over the object or the
    /// straight way clears it (see the module docs).
    pub fn route(&self, pose: [f64; 3], from: [f64; 2], to: [f64; 2]) -> Result<Vec<[f64; 2]>, GeometryError> {
        if self.lift_over {
            return Ok(Vec::new());
        }
        route_around(self, pose, from, to, None)
    }

    fn in_reach(&self, p: [f64; 2]) -> bool {
        (0..2).all(|k| p[k] >= self.reach_min[k] && p[k] <= self.reach_max[k])
    }

    fn unreachable(&self, point: &'static str, value: [f64; 2]) -> GeometryError {
        GeometryError::Unreachable {
            point,
            value,
            reach_min: [self.reach_min[0], self.reach_min[1]],
            reach_max: [self.reach_max[0], self.reach_max[1]],
        }
    }
}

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

fn to_world(pose: [f64; 3], p: [f64; 2]) -> [f64; 2] {
    let (s, c) = pose[2].sin_cos();
    [pose[0] + c * p[0] - s * p[1], pose[1] + s * p[0] + c * p[1]]
}

fn rotate(v: [f64; 2], angle: f64) -> [f64; 2] {
    let (s, c) = angle.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

fn add(a: [f64; 2], b: [f64; 2], k: f64) -> [f64; 2] {
    [a[0] + k * b[0], a[1] + k * b[1]]
}

/// Euclidean distance. A plain square root: `f64::hypot` guards against
/// overflow that table coordinates cannot reach, and costs several times more
/// (it was a third of the Hoap-3 planning time).
fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    dist2(a, b).sqrt()
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    dx * dx + dy * dy
}

fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// Distance from point `p` to segment `a`-`b`.
pub fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    point_segment_distance2(p, a, b).sqrt()
}

/// Squared [`point_segment_distance`].
fn point_segment_distance2(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let e = [b[0] - a[0], b[1] - a[1]];
    let l2 = e[0] * e[0] + e[1] * e[1];
    let t = if l2 > 0.0 { (((p[0] - a[0]) * e[0] + (p[1] - a[1]) * e[1]) / l2).clamp(0.0, 1.0) } else { 0.0 };
    dist2(p, add(a, e, t))
}

fn segments_cross(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    let sub = |p: [f64; 2], q: [f64; 2]| [p[0] - q[0], p[1] - q[1]];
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

/// Distance between segment `a`-`b` and the polygon `poly` (0 if they meet).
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

fn wrap(a: f64) -> f64 {
    let mut x = a % (2.0 * PI);
    if x > PI {
        x -= 2.0 * PI;
    } else if x <= -PI {
        x += 2.0 * PI;
    }
    x
}

/// What [`PokeGeometry::plan_cached`] keeps between pokes planned for one
/// tool and one object pose: the grid of free tip positions of a routing
/// search, the distances over it from where the tool starts and the
/// shortened paths to the grid points routes leave it at: the expensive
/// parts of a route when another tip sweeps the object. A cache asked about
/// another pose is not used.
#[derive(Debug, Default)]
pub struct RouteCache {
    key: Option<[f64; 3]>,
    grid: OnceCell<Option<FreeGrid>>,
    distances: RefCell<Option<([f64; 2], Option<Distances>)>>,
    /// The shortened paths to the grid's exit points, of these distances.
    prefixes: RefCell<Vec<(usize, Vec<[f64; 2]>)>>,
}

impl RouteCache {
    /// An empty cache for the object at `pose`.
    pub fn new(pose: [f64; 3]) -> Self {
        RouteCache { key: Some(pose), ..RouteCache::default() }
    }

    /// The grid route from `from` to `to` around the object at `pose`, on
    /// the grid `build` makes (kept, with the distances from `from`).
    fn route(
        &self,
        pose: [f64; 3],
        from: [f64; 2],
        to: [f64; 2],
        build: impl FnOnce() -> Option<FreeGrid>,
        ok: impl Fn([f64; 2], [f64; 2]) -> bool,
    ) -> Option<Vec<[f64; 2]>> {
        if self.key != Some(pose) {
            return build()?.route(from, to, ok);
        }
        let grid = self.grid.get_or_init(build).as_ref()?;
        let mut kept = self.distances.borrow_mut();
        let mut prefixes = self.prefixes.borrow_mut();
        if kept.as_ref().is_none_or(|(f, _)| *f != from) {
            *kept = Some((from, grid.distances(from, &ok)));
            prefixes.clear();
        }
        let d = kept.as_ref()?.1.as_ref()?;
        let goal = match d.exit(grid, to, &ok)? {
            Exit::Direct => return Some(vec![from, to]),
            Exit::Grid(goal) => goal,
        };
        // Routes that leave the grid at one point share their string pulling
        // up to it (Distances::finish gives the same points as pulling the
        // whole path).
        let k = match prefixes.iter().position(|(g, _)| *g == goal) {
            Some(k) => k,
            None => {
                prefixes.push((goal, d.prefix(grid, goal, &ok)));
                prefixes.len() - 1
            }
        };
        Some(Distances::finish(&prefixes[k].1, to, &ok))
    }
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
            let touch = add(contact, outward, r);
            let gap = cfg.gap.max(cfg.min_clearance / cos_a);
            (add(touch, direction, -gap), gap, cfg.travel_after_contact)
        } else {
            let start = add(contact, outward, r + cfg.min_clearance);
            (start, 0.0, cfg.gap + cfg.travel_after_contact)
        };
        let push_length = gap + travel;
        if push_length > MAX_PUSH_LENGTH {
            return Err(GeometryError::PushLength { value: push_length });
        }
        let end = add(start, direction, push_length);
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

/// Via points from `from` to `start` around the object (empty if the direct
/// way clears it). The first via is the radial projection of `from` on the
/// via circle and the last that of `start`: radial legs are safe for a convex
/// object (the distance from it grows along a ray from its centre); the arcs
/// between are chords short enough to clear the object's circumcircle.
fn route_around(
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
    let short = wrap(tb - ta);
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

#[cfg(test)]
mod tests {
    use super::*;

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
                let p = add(g.start, g.direction, t);
                if outside_distance(pose, 0.045, p) < r - 1e-9 && first_touch.is_none() {
                    first_touch = Some(t);
                }
            }
            if g.inward {
                let t = first_touch.expect("inward push never touches");
                assert!(t >= g.gap - g.push_length / n as f64 - 1e-9, "touched at {t} before the gap {}", g.gap);
                assert!(t <= g.gap + 2.0 * g.push_length / n as f64, "touched at {t}, gap {}", g.gap);
                // The touch is at the contact point.
                let p = add(g.start, g.direction, g.gap);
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
            let from = add(to_world(pose, bp.point), rotate(bp.inward_normal, pose[2]), -s.pusher_radius);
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
                    let p = add(w[0], [w[1][0] - w[0][0], w[1][1] - w[0][1]], k as f64 / 200.0);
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
    fn segment_distance_matches_known_cases() {
        let sq = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];
        assert_eq!(segment_polygon_distance([-3.0, 0.0], [3.0, 0.0], &sq), 0.0);
        assert!((segment_polygon_distance([-3.0, 2.0], [3.0, 2.0], &sq) - 1.0).abs() < 1e-12);
        assert!((segment_polygon_distance([2.0, 2.0], [3.0, 3.0], &sq) - 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(segment_polygon_distance([0.0, 0.0], [0.5, 0.5], &sq), 0.0);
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
