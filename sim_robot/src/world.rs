//! The table physics: one polygonal object on a table, poked by kinematic
//! cylinder pushers, simulated with rapier3d at 1 ms steps.
//!
//! Modelling choices (see `/work/shared/robots.md`, "Pitfalls"; every
//! choice below is pinned by a test in `sim_robot/tests/physics.rs`):
//! - the object is a convex prism from its [`ObjectDescription`], mass at
//!   the centroid, mid-height; yaw inertia `mass · polar_moment / area`.
//!   It is **planar**: roll and pitch are locked (no tipping). The prism
//!   does not touch the table; in rapier the weight rests on one small
//!   sphere per vertex, flush with the underside;
//! - the support *friction* acts at the description's support points (a
//!   grid for `uniform`, the perimeter for `rim`, the vertices for
//!   `corners`), each carrying an equal share of the load (a box on a plane
//!   would touch at its corners only). Rapier itself cannot spread the
//!   load that way: with roll and pitch free its regularised solve loads
//!   the centre of a grid ~4x more than the corners;
//! - **support friction is applied by this module, not by rapier**:
//!   rapier 0.36's Coulomb friction solves both tangent directions of a
//!   contact together and caps the result radially, so with an anisotropic
//!   contact mass (any support point off the centre of a turning body) the
//!   friction force is not opposite to the sliding velocity (up to 26° off
//!   at the corners of the 9 cm square, −3.5 % effective friction and
//!   10–15 % too much turning). Here each support point `i` with normal
//!   force `N_i` (an equal share of the support load rapier carried in its
//!   last step) gets exactly `-mu_support · N_i ·
//!   u_i/|u_i|`, `u_i` its sliding velocity at the start of the step,
//!   applied as an impulse before rapier's step. If that impulse would
//!   overshoot (friction doing work on the resulting motion) it is scaled
//!   down to where it stops doing work: the object stops, it never reverses;
//! - pusher-object friction is rapier's `FrictionModel::Coulomb` (the default
//!   `Simplified` model adds a twist constraint that suppresses turning);
//!   `Min` combine rule with a pass-through coefficient on the pusher, so
//!   the pair gets the description's `mu_pusher`;
//! - collision groups: the support spheres touch only the table, the prism
//!   only the pushers; contacts are regenerated every step (rapier's
//!   contact recycling freezes lever arms while bodies slide);
//! - pushers are kinematic, position-based bodies moved with
//!   `set_next_kinematic_position`, so rapier sees their true velocity.
//!
//! Known limitation: the vertical share of the pusher's friction is
//! statically indeterminate and rapier resolves it arbitrarily: the pusher
//! may carry or add up to `mu_pusher` × its normal force vertically. This
//! changes the support load (and so the push force) by up to that amount,
//! not the motion: the load stays evenly spread, and the sliding direction
//! depends only on load ratios.
//!
//! Frames: `world` = table frame of the contract (origin at the table centre
//! on its surface, z up). The table top is at z = 0.

use crate::servo::ServoArrayParams;
use core::fmt;
use poke_description::object::ObjectDescription;
use rapier3d::prelude::*;
use serde::Deserialize;
use std::path::Path;

/// Friction given to the table and the pushers: with the `Min` combine rule
/// the object's own coefficient wins (the pusher-object pair gets
/// `mu_pusher`; the support spheres carry 0, their friction is applied by
/// `SupportFriction`).
const PASS_THROUGH_FRICTION: f32 = 100.0;
const G_TABLE: Group = Group::GROUP_1;
const G_SUPPORT: Group = Group::GROUP_2;
const G_PRISM: Group = Group::GROUP_3;
const G_PUSHER: Group = Group::GROUP_4;
/// A pusher counts as touching when its normal impulse in the last step is above this, N s.
const CONTACT_IMPULSE: f32 = 0.0;
/// Depth below its resting height at which the object counts as pressed
/// into the table, m.
const FLOOR_GUARD_DEPTH: f32 = 0.001;
/// Where unused pushers wait: this high above the table (plus 0.2 m per index), m.
const PARK_HEIGHT: f64 = 1.0;

/// Table and physics parameters (`[table]` of `config/sim.toml`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableParams {
    /// Table top extent along world x and y, m; the table spans ±size/2 around the origin.
    pub size: [f64; 2],
    /// Table top thickness, m.
    pub thickness: f64,
    /// Gravity, m/s² (downwards).
    pub gravity: f64,
    /// Physics step, s (the servo tick: 0.001).
    pub dt: f64,
    /// Target number of support points for `uniform` and `rim` support.
    pub support_points: usize,
    /// Radius of the support spheres, m.
    pub support_radius: f64,
    /// rapier solver iterations per step.
    pub solver_iterations: usize,
    /// rapier `length_unit`: the typical object size, m (scales rapier's tolerances).
    pub length_unit: f64,
    /// Contact constraint natural frequency, Hz (rapier's default is 30).
    pub contact_frequency_hz: f64,
    /// Contact constraint damping ratio (rapier's default is 10).
    pub contact_damping_ratio: f64,
    /// A pusher moving farther than this in one step is teleported (no
    /// velocity, so it does not fling the object), m.
    pub max_pusher_step: f64,
}

impl Default for TableParams {
    fn default() -> Self {
        TableParams {
            size: [0.6, 0.8],
            thickness: 0.02,
            gravity: 9.81,
            dt: 0.001,
            support_points: 25,
            support_radius: 0.001,
            solver_iterations: 8,
            length_unit: 0.1,
            contact_frequency_hz: 30.0,
            contact_damping_ratio: 10.0,
            max_pusher_step: 0.01,
        }
    }
}

/// The whole of `config/sim.toml` that this library reads: `[table]`,
/// `[servo]` (other sections, e.g. `[camera]`, are ignored here). Command
/// checking has no section: its rules are the contract's.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct SimConfig {
    /// Table and physics.
    pub table: TableParams,
    /// Servo array parameters.
    pub servo: ServoArrayParams,
}

/// Geometry of one pusher: a cylinder whose tip is the centre of its lower end face.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PusherGeometry {
    /// Cylinder radius, m.
    pub radius: f64,
    /// Cylinder length, m.
    pub length: f64,
}

/// Why a world could not be built or a call was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum WorldError {
    /// A table parameter is out of range.
    #[error("table.{field} = {value}: {rule}")]
    Param {
        /// Field of `[table]`.
        field: &'static str,
        /// The value.
        value: f64,
        /// The rule.
        rule: &'static str,
    },
    /// A pusher geometry value is out of range.
    #[error("pusher[{index}].{field} = {value} m: must be finite and > 0")]
    Pusher {
        /// Pusher index.
        index: usize,
        /// `radius` or `length`.
        field: &'static str,
        /// The value, m.
        value: f64,
    },
    /// `set_pushers` got a different number of poses than there are pushers.
    #[error("pusher poses: {given} given: the world has {expected} pushers")]
    PusherCount {
        /// Poses given.
        given: usize,
        /// Pushers in the world.
        expected: usize,
    },
    /// A pusher pose is not finite, or its axis is (nearly) zero.
    #[error(fmt = pusher_pose)]
    PusherPose {
        /// Pusher index.
        index: usize,
        /// `tip` or `axis`.
        field: &'static str,
        /// The offending component (or the axis length).
        value: f64,
    },
    /// An object pose component is not finite.
    #[error("object pose {field} = {value}: must be finite")]
    PoseNotFinite {
        /// `x`, `y` or `heading`.
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// The object would not lie entirely on the table.
    #[error("object vertex {vertex} at [{:.4}, {:.4}] m: must be on the table, |x| <= {} m, |y| <= {} m", .position[0], .position[1], .half_size[0], .half_size[1])]
    OffTable {
        /// A vertex of the footprint that is off the table.
        vertex: usize,
        /// Its world position, m.
        position: [f64; 2],
        /// Half the table size, m.
        half_size: [f64; 2],
    },
    /// rapier could not build the object's convex hull.
    #[error("object vertices: rapier could not build a convex hull")]
    Shape,
}

fn pusher_pose(index: &usize, field: &&'static str, value: &f64, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    if *field == "axis" {
        write!(f, "pusher[{index}].axis: length {value}: must be finite and > 1e-6")
    } else {
        write!(f, "pusher[{index}].{field} = {value}: must be finite")
    }
}


/// Why `config/sim.toml` could not be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read, or is not valid TOML for the format
    /// (syntax, missing or unknown field, type).
    #[error(transparent)]
    File(#[from] poke_description::ConfigError),
    /// A `[table]` value is out of range.
    #[error("{origin}: {error}")]
    Table {
        /// Path or origin text.
        origin: String,
        /// The problem.
        error: WorldError,
    },
    /// A `[servo]` value is out of range.
    #[error("{origin}: {error}")]
    Servo {
        /// Path or origin text.
        origin: String,
        /// The problem.
        error: crate::servo::ServoError,
    },
}


impl SimConfig {
    /// Reads and validates `config/sim.toml`.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let (text, origin) = poke_description::read_toml_text(path.as_ref())?;
        Self::from_toml_str(&text, &origin)
    }

    /// Parses and validates the configuration from TOML text.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let c: SimConfig = poke_description::parse_toml(text, origin)?;
        c.table.validate().map_err(|error| ConfigError::Table { origin: origin.into(), error })?;
        c.servo.validate().map_err(|error| ConfigError::Servo { origin: origin.into(), error })?;
        Ok(c)
    }
}

impl TableParams {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), WorldError> {
        let pos = |field, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(WorldError::Param { field, value, rule: "must be finite and > 0" })
            }
        };
        pos("size[0]", self.size[0])?;
        pos("size[1]", self.size[1])?;
        pos("thickness", self.thickness)?;
        pos("gravity", self.gravity)?;
        pos("support_radius", self.support_radius)?;
        pos("length_unit", self.length_unit)?;
        pos("contact_frequency_hz", self.contact_frequency_hz)?;
        pos("max_pusher_step", self.max_pusher_step)?;
        if !(self.dt.is_finite() && self.dt > 0.0 && self.dt <= 0.01) {
            return Err(WorldError::Param { field: "dt", value: self.dt, rule: "must be in (0, 0.01] s" });
        }
        if !(self.contact_damping_ratio.is_finite() && self.contact_damping_ratio >= 0.0) {
            return Err(WorldError::Param {
                field: "contact_damping_ratio",
                value: self.contact_damping_ratio,
                rule: "must be finite and >= 0",
            });
        }
        if !(3..=400).contains(&self.support_points) {
            return Err(WorldError::Param {
                field: "support_points",
                value: self.support_points as f64,
                rule: "must be in 3..=400",
            });
        }
        if !(1..=100).contains(&self.solver_iterations) {
            return Err(WorldError::Param {
                field: "solver_iterations",
                value: self.solver_iterations as f64,
                rule: "must be in 1..=100",
            });
        }
        Ok(())
    }
}

impl PusherGeometry {
    fn validate(&self, index: usize) -> Result<(), WorldError> {
        for (field, value) in [("radius", self.radius), ("length", self.length)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(WorldError::Pusher { index, field, value });
            }
        }
        Ok(())
    }
}

#[derive(Debug, Clone)]
struct Pusher {
    body: RigidBodyHandle,
    collider: ColliderHandle,
    geometry: PusherGeometry,
    tip: [f64; 3],
    axis: [f64; 3],
}

fn v3(p: [f64; 3]) -> Vector {
    Vector::new(p[0] as f32, p[1] as f32, p[2] as f32)
}

/// Coulomb friction of the support points, applied outside rapier (see the
/// module docs). Pure and allocation-free after construction.
#[derive(Debug, Clone)]
struct SupportFriction {
    /// Support points in the object frame, m.
    points: Vec<[f64; 2]>,
    /// Normal force at each point from the last step, N.
    normals: Vec<f64>,
    mass: f64,
    izz: f64,
    mu: f64,
}

/// Sliding speeds below this count as rest (no friction direction), m/s.
const STICK_SPEED: f64 = 1e-7;

impl SupportFriction {
    /// Sliding velocity of point `p` (world-rotated arm) for twist `v`.
    fn slip(v: [f64; 3], p: [f64; 2]) -> [f64; 2] {
        [v[0] - v[2] * p[1], v[1] + v[2] * p[0]]
    }

    fn arm(&self, i: usize, c: f64, s: f64) -> [f64; 2] {
        let q = self.points[i];
        [c * q[0] - s * q[1], s * q[0] + c * q[1]]
    }

    /// The planar twist after this step's support friction, from twist `v`
    /// (vx, vy, ω) at `heading`: the Coulomb impulse evaluated at `v`,
    /// scaled down if it would overshoot.
    fn apply(&self, v: [f64; 3], heading: f64, dt: f64) -> [f64; 3] {
        if !(v.iter().all(|x| x.is_finite())) {
            return v;
        }
        let (s, c) = heading.sin_cos();
        let minv = [1.0 / self.mass, 1.0 / self.mass, 1.0 / self.izz];
        // Explicit: P = -Σ mu N_i dt û_i(v).
        let mut p = [0.0; 3];
        let mut any = false;
        for i in 0..self.points.len() {
            let r = self.arm(i, c, s);
            let u = Self::slip(v, r);
            let n = u[0].hypot(u[1]);
            let k = self.mu * self.normals[i] * dt;
            if n > STICK_SPEED && k > 0.0 {
                let (gx, gy) = (-k * u[0] / n, -k * u[1] / n);
                p[0] += gx;
                p[1] += gy;
                p[2] += r[0] * gy - r[1] * gx;
                any = true;
            }
        }
        if !any {
            return v;
        }
        let dv = [p[0] * minv[0], p[1] * minv[1], p[2] * minv[2]];
        // The friction's power at the resulting twist v + a·dv is linear in
        // a: P(a) = -Σ N_i û_i·(u_i(v) + a·u_i(dv)). Full step if friction
        // still opposes the motion at its end; otherwise the step that ends
        // where it stops doing work (no overshoot, no reversal).
        let (mut num, mut den) = (0.0, 0.0);
        for i in 0..self.points.len() {
            let r = self.arm(i, c, s);
            let u0 = Self::slip(v, r);
            let n = u0[0].hypot(u0[1]);
            if n > STICK_SPEED {
                let du = Self::slip(dv, r);
                num += self.normals[i] * n;
                den -= self.normals[i] * (u0[0] * du[0] + u0[1] * du[1]) / n;
            }
        }
        let a = if den > num { num / den } else { 1.0 };
        [v[0] + a * dv[0], v[1] + a * dv[1], v[2] + a * dv[2]]
    }
}

/// The simulated table with one object and its pushers.
pub struct TableWorld {
    world: PhysicsWorld,
    params: TableParams,
    description: ObjectDescription,
    object: RigidBodyHandle,
    prism: ColliderHandle,
    supports: Vec<ColliderHandle>,
    friction: SupportFriction,
    table: ColliderHandle,
    pushers: Vec<Pusher>,
    steps: u64,
    resets: u64,
    teleports: u64,
    floor_guards: u64,
}

impl TableWorld {
    /// Builds the world: the table, the object at `initial_pose = [x, y,
    /// heading]` (resting on the table) and one parked pusher per entry of
    /// `pushers` (far above the table until [`set_pushers`](Self::set_pushers)).
    pub fn new(
        params: &TableParams,
        description: &ObjectDescription,
        pushers: &[PusherGeometry],
        initial_pose: [f64; 3],
    ) -> Result<Self, WorldError> {
        params.validate()?;
        for (i, p) in pushers.iter().enumerate() {
            p.validate(i)?;
        }
        Self::check_pose(params, description, initial_pose)?;

        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -params.gravity as f32);
        let ip = &mut world.integration_parameters;
        ip.dt = params.dt as f32;
        ip.friction_model = FrictionModel::Coulomb;
        ip.num_solver_iterations = params.solver_iterations;
        ip.length_unit = params.length_unit as f32;
        let soft = SpringCoefficients::new(params.contact_frequency_hz as f32, params.contact_damping_ratio as f32);
        ip.contact_softness = soft;
        ip.static_contact_softness = soft;
        // Manifolds go to the solver as they are (no merging of parallel
        // contact normals across sub-shapes).
        ip.contact_clustering = false;
        // Recycled contacts keep their lever arms frozen until the bodies
        // have moved 5 % of `length_unit`: a sliding pusher or a turning
        // object would then push and rub at stale points. Regenerate every step.
        ip.contact_recycling = false;

        // Table: a fixed box whose top face is z = 0.
        let h = params.thickness * 0.5;
        let table = world.insert_collider(
            ColliderBuilder::cuboid((params.size[0] * 0.5) as f32, (params.size[1] * 0.5) as f32, h as f32)
                .translation(Vector::new(0.0, 0.0, -h as f32))
                .friction(PASS_THROUGH_FRICTION)
                .friction_combine_rule(CoefficientCombineRule::Min)
                .restitution(0.0)
                .collision_groups(InteractionGroups::new(G_TABLE, G_SUPPORT, InteractionTestMode::And)),
            None,
        );

        // Object: body origin at the centroid, mid-height (the centre of mass).
        let half_h = description.height() * 0.5;
        let body = RigidBodyBuilder::dynamic()
            .pose(Self::object_pose_3d(initial_pose, half_h))
            // Planar object: no roll or pitch, so no tipping; the lock carries
            // the pusher's tipping moment, as in the planar quasi-static model.
            .locked_axes(LockedAxes::ROTATION_LOCKED_X | LockedAxes::ROTATION_LOCKED_Y)
            .linear_damping(0.0)
            .angular_damping(0.0)
            .can_sleep(false)
            .build();
        let object = world.insert_body(body);
        let mut hull = Vec::with_capacity(description.n_vertices() * 2);
        for v in description.vertices() {
            hull.push(Vector::new(v[0] as f32, v[1] as f32, -half_h as f32));
            hull.push(Vector::new(v[0] as f32, v[1] as f32, half_h as f32));
        }
        let prism_builder = ColliderBuilder::convex_hull(&hull).ok_or(WorldError::Shape)?;
        let mass = description.mass();
        let izz = mass * description.polar_moment() / description.area();
        // Roll and pitch are locked; their inertia only has to be positive.
        let ixy = mass * description.height().powi(2) / 12.0 + 0.5 * izz;
        let prism = world.insert_collider(
            prism_builder
                .mass_properties(MassProperties::new(Vector::ZERO, mass as f32, Vector::new(ixy as f32, ixy as f32, izz as f32)))
                .friction(description.mu_pusher() as f32)
                .friction_combine_rule(CoefficientCombineRule::Min)
                .restitution(0.0)
                .collision_groups(InteractionGroups::new(G_PRISM, G_PUSHER, InteractionTestMode::And)),
            Some(object),
        );
        // Friction points: the description's support layout. Rapier only
        // carries the weight, on one sphere per vertex (roll and pitch are
        // locked, so where the weight rests does not matter to rapier).
        let r = params.support_radius.min(0.25 * description.height());
        let points = description.support_points(params.support_points, r);
        let mut supports = Vec::with_capacity(description.n_vertices());
        for v in description.vertices() {
            // Pull the sphere in so it stays under the footprint.
            let len = v[0].hypot(v[1]).max(1e-9);
            let k = (1.0 - 2.0 * r / len).max(0.0);
            let c = world.insert_collider(
                ColliderBuilder::ball(r as f32)
                    .translation(Vector::new((v[0] * k) as f32, (v[1] * k) as f32, (-half_h + r) as f32))
                    .density(0.0)
                    // Support friction is applied by `SupportFriction`.
                    .friction(0.0)
                    .friction_combine_rule(CoefficientCombineRule::Min)
                    .restitution(0.0)
                    .collision_groups(InteractionGroups::new(G_SUPPORT, G_TABLE, InteractionTestMode::And)),
                Some(object),
            );
            supports.push(c);
        }

        let mut pusher_list = Vec::with_capacity(pushers.len());
        for (i, g) in pushers.iter().enumerate() {
            let tip = [0.0, 0.0, PARK_HEIGHT + 0.2 * i as f64];
            let axis = [0.0, 0.0, 1.0];
            let pose = Self::pusher_pose(g, tip, axis);
            let body = world.insert_body(RigidBodyBuilder::kinematic_position_based().pose(pose).build());
            let collider = world.insert_collider(
                ColliderBuilder::cylinder((g.length * 0.5) as f32, g.radius as f32)
                    .friction(PASS_THROUGH_FRICTION)
                    .friction_combine_rule(CoefficientCombineRule::Min)
                    .restitution(0.0)
                    .collision_groups(InteractionGroups::new(G_PUSHER, G_PRISM, InteractionTestMode::And)),
                Some(body),
            );
            pusher_list.push(Pusher { body, collider, geometry: *g, tip, axis });
        }

        let friction = SupportFriction {
            points: points.clone(),
            normals: vec![0.0; points.len()],
            mass,
            izz,
            mu: description.mu_support(),
        };
        Ok(TableWorld {
            world,
            friction,
            params: *params,
            description: description.clone(),
            object,
            prism,
            supports,
            table,
            pushers: pusher_list,
            steps: 0,
            resets: 0,
            teleports: 0,
            floor_guards: 0,
        })
    }

    fn object_pose_3d(pose: [f64; 3], half_h: f64) -> Pose {
        Pose::from_parts(
            Vector::new(pose[0] as f32, pose[1] as f32, half_h as f32),
            Rotation::from_rotation_z(pose[2] as f32),
        )
    }

    fn pusher_pose(g: &PusherGeometry, tip: [f64; 3], axis: [f64; 3]) -> Pose {
        // The cylinder's own axis is local +y; its centre is half a length up the axis.
        let a = v3(axis).normalize();
        let centre = v3(tip) + a * (g.length * 0.5) as f32;
        Pose::from_parts(centre, Rotation::from_rotation_arc(Vector::Y, a))
    }

    fn check_pose(params: &TableParams, d: &ObjectDescription, pose: [f64; 3]) -> Result<(), WorldError> {
        for (field, value) in [("x", pose[0]), ("y", pose[1]), ("heading", pose[2])] {
            if !value.is_finite() {
                return Err(WorldError::PoseNotFinite { field, value });
            }
        }
        let half = [params.size[0] * 0.5, params.size[1] * 0.5];
        for (i, p) in d.vertices().iter().enumerate() {
            let w = ObjectDescription::to_world(pose, *p);
            if w[0].abs() > half[0] || w[1].abs() > half[1] {
                return Err(WorldError::OffTable { vertex: i, position: w, half_size: half });
            }
        }
        Ok(())
    }

    /// Sets where every pusher will be at the end of the next [`step`](Self::step):
    /// `(tip position [x, y, z] in world, m; axis direction from the tip up
    /// along the cylinder, any length > 1e-6)`, one entry per pusher, in order.
    /// A pusher that would move farther than `max_pusher_step` in one step is
    /// teleported instead (no velocity; counted by [`pusher_teleports`](Self::pusher_teleports)).
    /// On error nothing is changed. Does not allocate. Teleporting a pusher
    /// into the object makes rapier push the object out of it.
    pub fn set_pushers(&mut self, poses: &[([f64; 3], [f64; 3])]) -> Result<(), WorldError> {
        if poses.len() != self.pushers.len() {
            return Err(WorldError::PusherCount { given: poses.len(), expected: self.pushers.len() });
        }
        for (index, (tip, axis)) in poses.iter().enumerate() {
            for &c in tip {
                if !c.is_finite() {
                    return Err(WorldError::PusherPose { index, field: "tip", value: c });
                }
            }
            let len = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
            if !(len.is_finite() && len > 1e-6) {
                return Err(WorldError::PusherPose { index, field: "axis", value: len });
            }
        }
        for (p, (tip, axis)) in self.pushers.iter_mut().zip(poses) {
            let len = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
            let axis = [axis[0] / len, axis[1] / len, axis[2] / len];
            let d = [tip[0] - p.tip[0], tip[1] - p.tip[1], tip[2] - p.tip[2]];
            let jump = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let pose = Self::pusher_pose(&p.geometry, *tip, axis);
            if let Some(body) = self.world.bodies.get_mut(p.body) {
                if jump > self.params.max_pusher_step {
                    body.set_position(pose, true);
                    body.set_next_kinematic_position(pose);
                    self.teleports += 1;
                } else {
                    body.set_next_kinematic_position(pose);
                }
            }
            p.tip = *tip;
            p.axis = axis;
        }
        Ok(())
    }

    /// Advances the simulation by one step (`dt`, 1 ms): support friction,
    /// then rapier (pusher contacts, weight, integration), then the floor
    /// guard (an object pressed into the table is put back on it). This module adds
    /// no allocation; rapier's step may allocate while its buffers grow.
    pub fn step(&mut self) {
        let dt = self.params.dt;
        if let Some(b) = self.world.bodies.get_mut(self.object) {
            let v = b.linvel();
            let w = b.angvel();
            let x = *b.rotation() * Vector::X;
            let heading = (x.y as f64).atan2(x.x as f64);
            let v0 = [v.x as f64, v.y as f64, w.z as f64];
            let v1 = self.friction.apply(v0, heading, dt);
            if v1 != v0 {
                b.set_linvel(Vector::new(v1[0] as f32, v1[1] as f32, v.z), true);
                b.set_angvel(Vector::new(w.x, w.y, v1[2] as f32), true);
            }
        }
        self.world.step();
        self.guard_floor();
        // Normal forces for the next step's friction: the load the table
        // carried in this step, in equal shares over the support points (a
        // flat rigid underside that cannot pitch).
        let k = 1.0 / dt;
        let mut total = 0.0;
        for &s in &self.supports {
            total += self
                .world
                .narrow_phase
                .contact_pair(s, self.table)
                .map_or(0.0, |p| p.total_impulse_magnitude() as f64 * k);
        }
        let share = total / self.friction.normals.len().max(1) as f64;
        for n in self.friction.normals.iter_mut() {
            *n = share;
        }
        self.steps += 1;
    }

    /// Keeps the object on the table. A kinematic pusher pressing down on the
    /// top face has unbounded force: it would press the support spheres
    /// through the table top (a real arm would stall or the object break).
    /// The object is put back at its resting height, with no downward speed.
    fn guard_floor(&mut self) {
        let rest = (self.description.height() * 0.5) as f32;
        if let Some(b) = self.world.bodies.get_mut(self.object) {
            let t = b.translation();
            if t.z < rest - FLOOR_GUARD_DEPTH {
                let mut p = *b.position();
                p.translation.z = rest;
                b.set_position(p, true);
                let v = b.linvel();
                b.set_linvel(Vector::new(v.x, v.y, v.z.max(0.0)), true);
                self.floor_guards += 1;
            }
        }
    }

    /// Steps in which the object had been pressed into the table and was put
    /// back on it (see [`step`](Self::step)).
    pub fn floor_guards(&self) -> u64 {
        self.floor_guards
    }

    fn body(&self) -> Option<&RigidBody> {
        self.world.bodies.get(self.object)
    }

    /// Object pose in world: x, y (centroid, m) and heading (rad, in (-π, π]),
    /// the direction of the object's x axis projected on the table.
    pub fn object_pose(&self) -> [f64; 3] {
        match self.body() {
            Some(b) => {
                let t = b.translation();
                let x = *b.rotation() * Vector::X;
                [t.x as f64, t.y as f64, (x.y as f64).atan2(x.x as f64)]
            }
            None => [0.0; 3],
        }
    }

    /// Object velocity in world: vx, vy of the centroid (m/s) and ω about z (rad/s).
    pub fn object_velocity(&self) -> [f64; 3] {
        match self.body() {
            Some(b) => {
                let v = b.linvel();
                let w = b.angvel();
                [v.x as f64, v.y as f64, w.z as f64]
            }
            None => [0.0; 3],
        }
    }

    /// Height of the object's centre of mass above the table, m (height/2 at rest).
    pub fn object_z(&self) -> f64 {
        self.body().map_or(0.0, |b| b.translation().z as f64)
    }

    /// Full 3-D pose of the object frame's mid-height origin: translation (m)
    /// and rotation quaternion `[x, y, z, w]`. The underside is at local
    /// z = -height/2, the top face (markers) at +height/2.
    pub fn object_transform(&self) -> ([f64; 3], [f64; 4]) {
        match self.body() {
            Some(b) => {
                let t = b.translation();
                let q = b.rotation();
                ([t.x as f64, t.y as f64, t.z as f64], [q.x as f64, q.y as f64, q.z as f64, q.w as f64])
            }
            None => ([0.0; 3], [0.0, 0.0, 0.0, 1.0]),
        }
    }

    /// The object's footprint polygon in world (x, y, m), counter-clockwise,
    /// from the current pose. Allocates (camera rate, not the 1 kHz path).
    pub fn object_polygon_world(&self) -> Vec<[f64; 2]> {
        self.description.polygon_world(self.object_pose())
    }

    fn pair_touching(&self, collider: ColliderHandle, other: ColliderHandle) -> bool {
        // rapier recycles manifolds between steps without refreshing the
        // points' `dist`, so "touching" is judged by the solver's result: a
        // normal impulse was applied in the last step.
        match self.world.narrow_phase.contact_pair(collider, other) {
            Some(pair) => pair.total_impulse_magnitude() > CONTACT_IMPULSE,
            None => false,
        }
    }

    /// True while any pusher touches the object.
    pub fn in_contact(&self) -> bool {
        (0..self.pushers.len()).any(|i| self.pusher_in_contact(i))
    }

    /// True while pusher `index` touches the object (false for a bad index).
    pub fn pusher_in_contact(&self, index: usize) -> bool {
        self.pushers.get(index).is_some_and(|p| self.pair_touching(p.collider, self.prism))
    }

    /// Contact force pusher `index` applied to the object during the last
    /// step, N, world frame: normal force plus friction.
    pub fn pusher_force(&self, index: usize) -> [f64; 3] {
        let Some(p) = self.pushers.get(index) else { return [0.0; 3] };
        let Some(pair) = self.world.narrow_phase.contact_pair(p.collider, self.prism) else { return [0.0; 3] };
        // Normal: the manifold normal points from collider1 to collider2,
        // so the impulse pushes collider2 along it.
        let mut normal = pair.total_impulse();
        // Friction: rapier stores the world-space friction impulse of the
        // last solver substep applied to collider1's body, and the total
        // over the substeps in the constraint's tangent basis; scale the
        // former to the latter's magnitude.
        let mut friction = Vector::ZERO;
        for m in pair.manifolds() {
            for c in &m.points {
                let last = c.data.warmstart_tangent_impulse.norm();
                if last > 0.0 {
                    friction += c.data.warmstart_tangent_world * (c.data.tangent_impulse.norm() / last);
                }
            }
        }
        if pair.collider1 == self.prism {
            normal = -normal;
        } else {
            friction = -friction;
        }
        let f = (normal + friction) / self.params.dt as f32;
        [f.x as f64, f.y as f64, f.z as f64]
    }

    /// Normal force at every friction support point in the last step, N:
    /// equal shares of the load the table carried (same order as
    /// `ObjectDescription::support_points(table.support_points, ..)`).
    pub fn support_forces(&self) -> &[f64] {
        &self.friction.normals
    }

    /// The friction support points in the object frame, m.
    pub fn support_points(&self) -> &[[f64; 2]] {
        &self.friction.points
    }

    /// Number of friction support points of the object.
    pub fn n_support_points(&self) -> usize {
        self.friction.points.len()
    }

    /// Puts the object at rest at `pose = [x, y, heading]` (a person putting it back).
    /// Refused (nothing changed) if not finite or not entirely on the table.
    pub fn reset_object(&mut self, pose: [f64; 3]) -> Result<(), WorldError> {
        Self::check_pose(&self.params, &self.description, pose)?;
        let p = Self::object_pose_3d(pose, self.description.height() * 0.5);
        if let Some(b) = self.world.bodies.get_mut(self.object) {
            b.set_position(p, true);
            b.set_linvel(Vector::ZERO, true);
            b.set_angvel(Vector::ZERO, true);
        }
        self.resets += 1;
        Ok(())
    }

    /// The current tip position of pusher `index` (as last set), m; zeros for a bad index.
    pub fn pusher_tip(&self, index: usize) -> [f64; 3] {
        self.pushers.get(index).map_or([0.0; 3], |p| p.tip)
    }

    /// The current unit axis of pusher `index` (as last set); zeros for a bad index.
    pub fn pusher_axis(&self, index: usize) -> [f64; 3] {
        self.pushers.get(index).map_or([0.0; 3], |p| p.axis)
    }

    /// A pose that parks pusher `index` far above the table (out of the way).
    pub fn parked_pusher(index: usize) -> ([f64; 3], [f64; 3]) {
        ([0.0, 0.0, PARK_HEIGHT + 0.2 * index as f64], [0.0, 0.0, 1.0])
    }

    /// Number of pushers.
    pub fn n_pushers(&self) -> usize {
        self.pushers.len()
    }

    /// Steps taken since construction.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Object resets since construction.
    pub fn resets(&self) -> u64 {
        self.resets
    }

    /// Pusher moves that were too long for one step and were teleported.
    pub fn pusher_teleports(&self) -> u64 {
        self.teleports
    }

    /// The object description the world was built from.
    pub fn description(&self) -> &ObjectDescription {
        &self.description
    }

    /// The table parameters.
    pub fn params(&self) -> &TableParams {
        &self.params
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SQUARE: &str = r#"
name = "square"
vertices = [[-0.045, -0.045], [0.045, -0.045], [0.045, 0.045], [-0.045, 0.045]]
height = 0.04
mass = 0.08
mu_support = 0.4
mu_pusher = 0.3
support = "uniform"
[[marker]]
name = "red"
position = [0.02, 0.0]
radius = 0.009
colour = [220, 40, 40]
[[marker]]
name = "blue"
position = [-0.02, 0.0]
radius = 0.009
colour = [40, 70, 220]
"#;

    fn square() -> ObjectDescription {
        ObjectDescription::from_toml_str(SQUARE, "test").unwrap()
    }

    #[test]
    fn object_rests_at_half_height_and_stays_put() {
        let mut w = TableWorld::new(&TableParams::default(), &square(), &[], [0.1, -0.05, 0.3]).unwrap();
        for _ in 0..500 {
            w.step();
        }
        let p = w.object_pose();
        assert!((p[0] - 0.1).abs() < 1e-5 && (p[1] + 0.05).abs() < 1e-5 && (p[2] - 0.3).abs() < 1e-5, "{p:?}");
        assert!((w.object_z() - 0.02).abs() < 5e-4, "z {}", w.object_z());
        // The support carries the weight: sum of normal forces = m g.
        let total: f64 = w.support_forces().iter().sum();
        assert!((total - 0.08 * 9.81).abs() < 0.02 * 0.08 * 9.81, "support {total} N");
    }

    #[test]
    fn rejects_bad_pose_params_and_pushers() {
        let d = square();
        let p = TableParams::default();
        let e = TableWorld::new(&p, &d, &[], [0.29, 0.0, 0.0]).err().unwrap();
        assert!(matches!(e, WorldError::OffTable { .. }), "{e}");
        let e = TableWorld::new(&p, &d, &[], [f64::NAN, 0.0, 0.0]).err().unwrap();
        assert_eq!(e.to_string(), "object pose x = NaN: must be finite");
        let e = TableWorld::new(&p, &d, &[PusherGeometry { radius: -0.01, length: 0.05 }], [0.0; 3]).err().unwrap();
        assert_eq!(e.to_string(), "pusher[0].radius = -0.01 m: must be finite and > 0");
        let mut bad = p;
        bad.support_points = 0;
        assert!(matches!(TableWorld::new(&bad, &d, &[], [0.0; 3]), Err(WorldError::Param { field: "support_points", .. })));
        let mut w = TableWorld::new(&p, &d, &[PusherGeometry { radius: 0.005, length: 0.05 }], [0.0; 3]).unwrap();
        assert!(matches!(w.set_pushers(&[]), Err(WorldError::PusherCount { given: 0, expected: 1 })));
        assert!(matches!(w.set_pushers(&[([0.0; 3], [0.0; 3])]), Err(WorldError::PusherPose { field: "axis", .. })));
        assert!(matches!(w.reset_object([0.0, 1.0, 0.0]), Err(WorldError::OffTable { .. })));
        assert!(w.reset_object([0.1, 0.1, 1.0]).is_ok());
    }

    #[test]
    fn sim_toml_in_repo_loads() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/sim.toml");
        let c = SimConfig::load(path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.table.dt, 0.001);
        let bad = "[table]\nsize = [0.6, 0.8]\n";
        assert!(matches!(SimConfig::from_toml_str(bad, "x"), Err(ConfigError::File(poke_description::ConfigError::Parse { .. }))));
    }
}
