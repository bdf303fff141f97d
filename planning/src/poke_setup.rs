//! What stays fixed over a campaign ([`PokeSetup`]): the object's shape,
//! the pusher, the tool's reach and the heights.

use crate::geometry_error::GeometryError;
use crate::poke_geometry_config::PokeGeometryConfig;
use crate::route_around::route_around;
use learner::Footprint;
use poke_description::TipMap;
use poke_numeric::polygon::{point_segment_distance, segment_polygon_distance};
use poke_numeric::vec2::{add_scaled, dist, to_world};

/// Step along a path at which the other tools' tips are checked, m (their
/// offset from this tip changes by ~1 mm per cm: straight between samples).
const COMPANION_STEP: f64 = 0.02;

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
    pub(crate) fn companion_clearance_below(&self, a: [f64; 2], b: [f64; 2], poly: &[[f64; 2]], enough: f64) -> Option<(f64, usize)> {
        let n = poly.len().max(1) as f64;
        let centre = poly.iter().fold([0.0; 2], |c, p| [c[0] + p[0] / n, c[1] + p[1] / n]);
        let radius = poly.iter().map(|p| dist(*p, centre)).fold(0.0, f64::max);
        let steps = ((dist(a, b) / COMPANION_STEP).ceil() as usize).max(1);
        let mut worst: Option<(f64, usize)> = None;
        for m in &self.companions {
            let mut prev = m.companion_xy(a);
            let mut d = f64::INFINITY;
            for k in 0..=steps {
                let c = if k == 0 { prev } else { m.companion_xy(add_scaled(a, [b[0] - a[0], b[1] - a[1]], k as f64 / steps as f64)) };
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
    pub(crate) fn companions_clear(&self, a: [f64; 2], b: [f64; 2], poly: &[[f64; 2]], need: f64) -> bool {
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

    pub(crate) fn in_reach(&self, p: [f64; 2]) -> bool {
        (0..2).all(|k| p[k] >= self.reach_min[k] && p[k] <= self.reach_max[k])
    }

    pub(crate) fn unreachable(&self, point: &'static str, value: [f64; 2]) -> GeometryError {
        GeometryError::Unreachable {
            point,
            value,
            reach_min: [self.reach_min[0], self.reach_min[1]],
            reach_max: [self.reach_max[0], self.reach_max[1]],
        }
    }
}
