//! The poke planner: where and how to poke so the object moves as desired.
//!
//! Given a [`ResponseModel`], the object's pose `[x, y, theta]` in `world` and a
//! desired object motion `X_des = [vx, vy, omega]` **in `world`** (any scale:
//! m/s and rad/s, or a displacement), the planner rotates `X_des` into the
//! object frame (`v_obj = R(-theta) v_world`, `omega` unchanged) and finds the
//! poke `(phi, alpha)` minimizing, with `W = diag(weights)`,
//!
//! - [`CostMode::Direction`] (default): `e = | u - W X_pred / max(|W X_pred|, min_response) |²`
//!   with `u = W X_des / |W X_des|`: only the direction counts (the paper's
//!   choice; the amplitude is set by the push speed and length). The floor
//!   `min_response` makes pokes that barely move the object cost about 1
//!   (as bad as a perpendicular motion) instead of having an arbitrary direction;
//! - [`CostMode::Scaled`]: `e = min over s in [0, 1/min_response] of | u - s W X_pred |²`:
//!   the best non-negative speed scale is optimized too (`e = sin²` of the
//!   angle when it is below 90°, 1 beyond).
//!
//! Search: the cost is evaluated on a coarse grid (`grid_phi x grid_alpha`
//! cell centres, `alpha` within `±alpha_limit`), the `starts` best grid points
//! are refined by Nelder-Mead on `(phi, alpha)`, and the best result wins.
//! A reachability hook (a [`PokeCandidate`]: angles, contact point and push direction in `world` → bool)
//! adds `unreachable_cost` to pokes a tool cannot make.
//!
//! `plan` does not allocate: the footprint is copied when the planner is built.

use learner::{boundary_point, Footprint, FootprintError, ResponseModel};
use poke_numeric::{wrap_2pi, wrap_pi};
use core::f64::consts::PI;
use serde::{Deserialize, Serialize};

/// Largest number of Nelder-Mead starts.
pub const MAX_STARTS: usize = 16;

/// Grids of up to this many cells are ranked by the model's cost before the
/// reachability hook is asked (fixed storage); larger ones are scanned.
const GRID_SORTED: usize = 1024;

/// How predicted and desired motions are compared (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CostMode {
    /// Compare unit directions.
    Direction,
    /// Optimize a non-negative speed scale as well.
    Scaled,
}

/// Planner parameters (a TOML table; every key optional).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Diagonal of `W` for `[vx, vy, omega]`; the paper uses `[1, 1, 0]`.
    /// The omega weight has units of length (m) if `X_des` mixes m/s and rad/s.
    pub weights: [f64; 3],
    /// Cost function.
    pub cost: CostMode,
    /// Floor on `|W X_pred|` in the cost (normalized units), > 0.
    pub min_response: f64,
    /// Grid cells along `phi` (over `[0, 2π)`).
    pub grid_phi: usize,
    /// Grid cells along `alpha` (over `[-alpha_limit, alpha_limit]`).
    pub grid_alpha: usize,
    /// Largest `|alpha|` searched, rad, in `(0, π]`. `π` searches every
    /// direction (the model alone decides which pokes move the object).
    pub alpha_limit: f64,
    /// Grid points refined by Nelder-Mead (1..=[`MAX_STARTS`]).
    pub starts: usize,
    /// Nelder-Mead iterations per start.
    pub max_iterations: usize,
    /// Nelder-Mead stops when the simplex is smaller than this (rad).
    pub tolerance: f64,
    /// Cost added to a poke the reachability hook refuses.
    pub unreachable_cost: f64,
    /// Push length rule: the fraction of the remaining distance one poke should cover.
    pub push_gain: f64,
    /// Shortest push, m.
    pub push_min: f64,
    /// Longest push, m.
    pub push_max: f64,
    /// The largest `|(vx, vy)|` a push can give (normalized by the pusher's
    /// speed: about 1, an object pushed does not outrun the pusher). No push
    /// is longer than `distance / max_response`, so even a poke whose
    /// predicted motion was far too weak does not carry the object past the
    /// waypoint.
    pub max_response: f64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            weights: [1.0, 1.0, 0.0],
            cost: CostMode::Direction,
            min_response: 0.05,
            grid_phi: 16,
            grid_alpha: 8,
            alpha_limit: PI,
            starts: 4,
            max_iterations: 40,
            tolerance: 1e-3,
            unreachable_cost: 10.0,
            push_gain: 0.5,
            push_min: 0.003,
            push_max: 0.03,
            max_response: 1.0,
        }
    }
}

/// A planner configuration value out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct PlannerConfigError {
    /// The message, naming the field, the value and the range.
    pub message: String,
}


impl PlannerConfig {
    /// Parses a TOML document with the keys of this struct and validates it.
    pub fn from_toml_str(text: &str) -> Result<Self, PlannerConfigError> {
        let c: PlannerConfig =
            toml::from_str(text).map_err(|e| PlannerConfigError { message: format!("planner config: {e}") })?;
        c.validate()?;
        Ok(c)
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), PlannerConfigError> {
        let err = |message: String| Err(PlannerConfigError { message });
        for (i, w) in self.weights.iter().enumerate() {
            if !(w.is_finite() && *w >= 0.0) {
                return err(format!("planner.weights[{i}] = {w}: must be finite and >= 0"));
            }
        }
        if self.weights.iter().all(|w| *w == 0.0) {
            return err("planner.weights = [0, 0, 0]: at least one weight must be > 0".into());
        }
        if !(self.min_response.is_finite() && self.min_response > 0.0) {
            return err(format!("planner.min_response = {}: must be finite and > 0", self.min_response));
        }
        if !(1..=256).contains(&self.grid_phi) {
            return err(format!("planner.grid_phi = {}: must be in 1..=256", self.grid_phi));
        }
        if !(1..=256).contains(&self.grid_alpha) {
            return err(format!("planner.grid_alpha = {}: must be in 1..=256", self.grid_alpha));
        }
        if !(self.alpha_limit > 0.0 && self.alpha_limit <= PI) {
            return err(format!("planner.alpha_limit = {} rad: must be in (0, pi]", self.alpha_limit));
        }
        if !(1..=MAX_STARTS).contains(&self.starts) || self.starts > self.grid_phi * self.grid_alpha {
            return err(format!(
                "planner.starts = {}: must be in 1..={MAX_STARTS} and <= grid_phi * grid_alpha",
                self.starts
            ));
        }
        if self.max_iterations > 10_000 {
            return err(format!("planner.max_iterations = {}: must be <= 10000", self.max_iterations));
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return err(format!("planner.tolerance = {}: must be finite and > 0", self.tolerance));
        }
        if !(self.unreachable_cost.is_finite() && self.unreachable_cost >= 0.0) {
            return err(format!("planner.unreachable_cost = {}: must be finite and >= 0", self.unreachable_cost));
        }
        if !(self.push_gain.is_finite() && self.push_gain > 0.0) {
            return err(format!("planner.push_gain = {}: must be finite and > 0", self.push_gain));
        }
        if !(self.push_min.is_finite() && self.push_min > 0.0) {
            return err(format!("planner.push_min = {} m: must be finite and > 0", self.push_min));
        }
        if !(self.push_max.is_finite() && self.push_max >= self.push_min) {
            return err(format!("planner.push_max = {} m: must be finite and >= push_min", self.push_max));
        }
        if !(self.max_response.is_finite() && self.max_response >= self.min_response) {
            return err(format!(
                "planner.max_response = {}: must be finite and >= min_response ({})",
                self.max_response, self.min_response
            ));
        }
        Ok(())
    }
}

/// Why a plan could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// An input is NaN or infinite.
    #[error("{field} = {value}: must be finite")]
    NonFinite {
        /// `pose[i]`, `desired[i]` or `waypoint[i]`.
        field: String,
        /// The value.
        value: f64,
    },
    /// `W X_des` is zero: no direction to aim for.
    #[error("desired = {desired:?}: W * desired is zero; give a direction with non-zero weight")]
    ZeroDesired {
        /// The desired motion given (world).
        desired: [f64; 3],
    },
}


/// A poke the reachability hook is asked about: its angles (wrapped to
/// `[0, 2π)` and `(-π, π]`) and where it touches and pushes in `world`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PokeCandidate {
    /// Point of contact, rad.
    pub phi: f64,
    /// Angle of contact, rad.
    pub alpha: f64,
    /// Contact point, `world`, m.
    pub contact_world: [f64; 2],
    /// Unit push direction, `world`.
    pub push_dir_world: [f64; 2],
}

/// A chosen poke.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PokePlan {
    /// Point of contact, rad, `[0, 2π)`.
    pub phi: f64,
    /// Angle of contact, rad, `(-π, π]`.
    pub alpha: f64,
    /// The cost `e` at the optimum (without the unreachable penalty when reachable).
    pub cost: f64,
    /// The model's response `[vx, vy, omega]`, object frame, normalized.
    pub predicted: [f64; 3],
    /// The same response in `world` (velocity rotated by the object heading).
    pub predicted_world: [f64; 3],
    /// Angle between `W X_des` and `W X_pred`, rad.
    pub direction_error: f64,
    /// Contact point, `world`, m.
    pub contact_world: [f64; 2],
    /// Inward normal at the contact point, `world`.
    pub normal_world: [f64; 2],
    /// Unit push direction, `world`.
    pub push_dir_world: [f64; 2],
    /// Whether the reachability hook accepted the poke.
    pub reachable: bool,
    /// Cost evaluations spent.
    pub evaluations: usize,
    /// Calls of the reachability hook (at most `evaluations`: a candidate
    /// whose model cost alone cannot change the search is not asked about).
    pub reach_checks: usize,
}

impl PokePlan {
    /// The pusher-centre path of the poke for a cylinder of `pusher_radius`:
    /// `[start, touch, end]` in `world`: the centre touching the boundary at the
    /// contact point is `contact - radius * normal`; the start lies `approach`
    /// before it and the end `push_length` after it, along the push direction.
    pub fn pusher_path(&self, pusher_radius: f64, approach: f64, push_length: f64) -> [[f64; 2]; 3] {
        let n = self.normal_world;
        let d = self.push_dir_world;
        let touch = [self.contact_world[0] - pusher_radius * n[0], self.contact_world[1] - pusher_radius * n[1]];
        [
            [touch[0] - approach * d[0], touch[1] - approach * d[1]],
            touch,
            [touch[0] + push_length * d[0], touch[1] + push_length * d[1]],
        ]
    }
}

/// The planner of one object.
#[derive(Debug, Clone, PartialEq)]
pub struct Planner {
    vertices: Vec<[f64; 2]>,
    cfg: PlannerConfig,
}

struct Ctx<'a, M: ?Sized, F> {
    planner: &'a Planner,
    model: &'a M,
    reachable: F,
    u: [f64; 3],
    pose: [f64; 3],
    evaluations: usize,
    reach_checks: usize,
    /// Skip the hook when the model cost alone settles a comparison.
    lazy: bool,
}

struct Eval {
    /// The cost; a lower bound of it (the hook not asked) when it is `>= bound`.
    cost: f64,
    pred: [f64; 3],
    reachable: bool,
}

fn rot(theta: f64, v: [f64; 2]) -> [f64; 2] {
    let (s, c) = theta.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

impl<M: ResponseModel + ?Sized, F: Fn(&PokeCandidate) -> bool> Ctx<'_, M, F> {
    fn angles(&self, phi: f64, alpha: f64) -> (f64, f64, f64) {
        let lim = self.planner.cfg.alpha_limit;
        let phi = wrap_2pi(phi);
        if lim >= PI {
            (phi, wrap_pi(alpha), 0.0)
        } else {
            let a = alpha.clamp(-lim, lim);
            (phi, a, (alpha - a).powi(2))
        }
    }

    fn geometry(&self, phi: f64, alpha: f64) -> Option<([f64; 2], [f64; 2], [f64; 2])> {
        let bp = boundary_point(&self.planner.vertices, phi)?;
        let th = self.pose[2];
        let p = rot(th, bp.point);
        let n = rot(th, bp.inward_normal);
        let d = rot(alpha, n);
        Some(([self.pose[0] + p[0], self.pose[1] + p[1]], n, d))
    }

    /// The cost of `(phi, alpha)`. The search only compares it with `bound`
    /// (or stores it when `bound` is infinite): when the model's cost alone
    /// is already `>= bound`, the unreachable penalty (>= 0) cannot change
    /// the outcome, and the hook, the expensive part, is not asked.
    fn eval(&mut self, phi: f64, alpha: f64, bound: f64) -> Eval {
        let (phi, alpha, cost, pred) = self.model_cost(phi, alpha);
        if self.lazy && cost >= bound {
            return Eval { cost, pred, reachable: false };
        }
        let reachable = self.reach(phi, alpha);
        Eval { cost: if reachable { cost } else { cost + self.planner.cfg.unreachable_cost }, pred, reachable }
    }

    /// The wrapped angles, the cost without the unreachable penalty (one
    /// evaluation) and the prediction.
    fn model_cost(&mut self, phi: f64, alpha: f64) -> (f64, f64, f64, [f64; 3]) {
        self.evaluations += 1;
        let (phi, alpha, outside) = self.angles(phi, alpha);
        let cfg = &self.planner.cfg;
        let pred = self.model.predict(phi, alpha);
        let w = cfg.weights;
        let wp = [w[0] * pred[0], w[1] * pred[1], w[2] * pred[2]];
        let norm = (wp[0] * wp[0] + wp[1] * wp[1] + wp[2] * wp[2]).sqrt();
        let u = self.u;
        let cost: f64 = if !norm.is_finite() {
            4.0
        } else {
            match cfg.cost {
                CostMode::Direction => {
                    let k = 1.0 / norm.max(cfg.min_response);
                    (0..3).map(|i| (u[i] - k * wp[i]).powi(2)).sum()
                }
                CostMode::Scaled => {
                    let s = if norm > 0.0 {
                        ((u[0] * wp[0] + u[1] * wp[1] + u[2] * wp[2]) / (norm * norm)).clamp(0.0, 1.0 / cfg.min_response)
                    } else {
                        0.0
                    };
                    (0..3).map(|i| (u[i] - s * wp[i]).powi(2)).sum()
                }
            }
        };
        (phi, alpha, cost + outside, pred)
    }

    /// The hook's answer for the (wrapped) angles.
    fn reach(&mut self, phi: f64, alpha: f64) -> bool {
        match self.geometry(phi, alpha) {
            Some((c, _, d)) => {
                self.reach_checks += 1;
                (self.reachable)(&PokeCandidate { phi, alpha, contact_world: c, push_dir_world: d })
            }
            None => false,
        }
    }

    fn nelder_mead(&mut self, start: [f64; 2], step: [f64; 2]) -> ([f64; 2], f64) {
        let cfg_iters = self.planner.cfg.max_iterations;
        let tol = self.planner.cfg.tolerance;
        let mut x = [start, [start[0] + step[0], start[1]], [start[0], start[1] + step[1]]];
        let mut f = [0.0; 3];
        for i in 0..3 {
            f[i] = self.eval(x[i][0], x[i][1], f64::INFINITY).cost;
        }
        for _ in 0..cfg_iters {
            // Order: x[0] best, x[2] worst.
            let mut idx = [0usize, 1, 2];
            idx.sort_by(|&a, &b| f[a].total_cmp(&f[b]));
            x = [x[idx[0]], x[idx[1]], x[idx[2]]];
            f = [f[idx[0]], f[idx[1]], f[idx[2]]];
            let size = (1..3)
                .map(|i| (x[i][0] - x[0][0]).abs().max((x[i][1] - x[0][1]).abs()))
                .fold(0.0, f64::max);
            if size < tol {
                break;
            }
            let c = [(x[0][0] + x[1][0]) / 2.0, (x[0][1] + x[1][1]) / 2.0];
            let at = |t: f64| [c[0] + t * (x[2][0] - c[0]), c[1] + t * (x[2][1] - c[1])];
            let xr = at(-1.0);
            // Each evaluation's bound is the largest value it is compared
            // with: a cost above it takes the same branch whatever it is.
            let fr = self.eval(xr[0], xr[1], f[2]).cost;
            if fr < f[0] {
                let xe = at(-2.0);
                let fe = self.eval(xe[0], xe[1], fr).cost;
                if fe < fr {
                    (x[2], f[2]) = (xe, fe);
                } else {
                    (x[2], f[2]) = (xr, fr);
                }
            } else if fr < f[1] {
                (x[2], f[2]) = (xr, fr);
            } else {
                let xc = if fr < f[2] { at(-0.5) } else { at(0.5) };
                let fc = self.eval(xc[0], xc[1], f[2].min(fr)).cost;
                if fc < f[2].min(fr) {
                    (x[2], f[2]) = (xc, fc);
                } else {
                    for i in 1..3 {
                        x[i] = [(x[0][0] + x[i][0]) / 2.0, (x[0][1] + x[i][1]) / 2.0];
                        f[i] = self.eval(x[i][0], x[i][1], f64::INFINITY).cost;
                    }
                }
            }
        }
        let mut b = 0;
        for i in 1..3 {
            if f[i] < f[b] {
                b = i;
            }
        }
        (x[b], f[b])
    }
}

fn check_finite(name: &str, v: &[f64]) -> Result<(), PlanError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(PlanError::NonFinite { field: format!("{name}[{i}]"), value: v[i] }),
        None => Ok(()),
    }
}

impl Planner {
    /// A planner for an object with this footprint (object frame).
    pub fn new(footprint: &Footprint, config: PlannerConfig) -> Result<Self, PlannerConfigError> {
        footprint
            .validate()
            .map_err(|e: FootprintError| PlannerConfigError { message: e.to_string() })?;
        config.validate()?;
        Ok(Planner { vertices: footprint.vertices.clone(), cfg: config })
    }

    /// The configuration.
    pub fn config(&self) -> &PlannerConfig {
        &self.cfg
    }

    /// Plans one poke with every poke reachable (see [`Planner::plan_with_reach`]).
    pub fn plan<M: ResponseModel + ?Sized>(
        &self,
        model: &M,
        pose: [f64; 3],
        desired_world: [f64; 3],
    ) -> Result<PokePlan, PlanError> {
        self.plan_with_reach(model, pose, desired_world, |_| true)
    }

    /// Plans one poke. `pose` = `[x, y, theta]` of the object in `world`;
    /// `desired_world` = desired `[vx, vy, omega]` in `world`; `reachable`
    /// gets each [`PokeCandidate`] and says whether a tool can make that poke.
    pub fn plan_with_reach<M: ResponseModel + ?Sized, F: Fn(&PokeCandidate) -> bool>(
        &self,
        model: &M,
        pose: [f64; 3],
        desired_world: [f64; 3],
        reachable: F,
    ) -> Result<PokePlan, PlanError> {
        self.search(model, pose, desired_world, reachable, true)
    }

    /// [`Planner::plan_with_reach`]; `lazy = false` asks the hook about every
    /// candidate (the tests compare both).
    fn search<M: ResponseModel + ?Sized, F: Fn(&PokeCandidate) -> bool>(
        &self,
        model: &M,
        pose: [f64; 3],
        desired_world: [f64; 3],
        reachable: F,
        lazy: bool,
    ) -> Result<PokePlan, PlanError> {
        check_finite("pose", &pose)?;
        check_finite("desired", &desired_world)?;
        let cfg = &self.cfg;
        let v = rot(-pose[2], [desired_world[0], desired_world[1]]);
        let des = [v[0], v[1], desired_world[2]];
        let w = cfg.weights;
        let wd = [w[0] * des[0], w[1] * des[1], w[2] * des[2]];
        let nd = (wd[0] * wd[0] + wd[1] * wd[1] + wd[2] * wd[2]).sqrt();
        if nd.is_nan() || nd <= 1e-300 {
            return Err(PlanError::ZeroDesired { desired: desired_world });
        }
        let u = [wd[0] / nd, wd[1] / nd, wd[2] / nd];
        let mut ctx = Ctx { planner: self, model, reachable, u, pose, evaluations: 0, reach_checks: 0, lazy };

        // Coarse grid; keep the `starts` best (sorted, fixed storage).
        let k = cfg.starts;
        let mut top = [(f64::INFINITY, [0.0f64; 2]); MAX_STARTS];
        let dphi = core::f64::consts::TAU / cfg.grid_phi as f64;
        let dalpha = 2.0 * cfg.alpha_limit / cfg.grid_alpha as f64;
        let insert = |top: &mut [(f64, [f64; 2]); MAX_STARTS], c: f64, x: [f64; 2]| {
            if c < top[k - 1].0 {
                let mut p = k - 1;
                while p > 0 && top[p - 1].0 > c {
                    top[p] = top[p - 1];
                    p -= 1;
                }
                top[p] = (c, x);
            }
        };
        let at = |i: usize, j: usize| [(i as f64 + 0.5) * dphi, -cfg.alpha_limit + (j as f64 + 0.5) * dalpha];
        let cells = cfg.grid_phi * cfg.grid_alpha;
        // A grid cell's model cost is at most 4 (inside the alpha limit), so
        // with a larger penalty no unreachable cell ties a reachable one and
        // ranking picks the same starts as the scan.
        if lazy && cells <= GRID_SORTED && cfg.unreachable_cost > 4.0 {
            // The model's costs first, then the hook in their order, only
            // while a cell can still enter the best `starts`.
            let mut order = [(0.0f64, 0usize, 0.0f64, 0.0f64); GRID_SORTED];
            for (n, o) in order.iter_mut().take(cells).enumerate() {
                let x = at(n / cfg.grid_alpha, n % cfg.grid_alpha);
                let (phi, alpha, c, _) = ctx.model_cost(x[0], x[1]);
                *o = (c, n, phi, alpha);
            }
            order[..cells].sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            for &(c, n, phi, alpha) in &order[..cells] {
                if c >= top[k - 1].0 {
                    break;
                }
                let c = if ctx.reach(phi, alpha) { c } else { c + cfg.unreachable_cost };
                insert(&mut top, c, at(n / cfg.grid_alpha, n % cfg.grid_alpha));
            }
        } else {
            for i in 0..cfg.grid_phi {
                for j in 0..cfg.grid_alpha {
                    let x = at(i, j);
                    let c = ctx.eval(x[0], x[1], top[k - 1].0).cost;
                    insert(&mut top, c, x);
                }
            }
        }
        let mut best = (f64::INFINITY, [0.0, 0.0]);
        for &(c0, x0) in top.iter().take(k) {
            if !c0.is_finite() {
                continue;
            }
            let (x, c) = ctx.nelder_mead(x0, [dphi / 2.0, dalpha / 2.0]);
            if c < best.0 {
                best = (c, x);
            }
        }
        let (phi, alpha, _) = ctx.angles(best.1[0], best.1[1]);
        let e = ctx.eval(phi, alpha, f64::INFINITY);
        let (contact, n, d) = ctx.geometry(phi, alpha).unwrap_or(([pose[0], pose[1]], [0.0, 0.0], [0.0, 0.0]));
        let pw = rot(pose[2], [e.pred[0], e.pred[1]]);
        let wp = [w[0] * e.pred[0], w[1] * e.pred[1], w[2] * e.pred[2]];
        let np = (wp[0] * wp[0] + wp[1] * wp[1] + wp[2] * wp[2]).sqrt();
        let cos = if np > 0.0 { (u[0] * wp[0] + u[1] * wp[1] + u[2] * wp[2]) / np } else { 0.0 };
        Ok(PokePlan {
            phi,
            alpha,
            cost: if e.reachable { e.cost } else { e.cost - cfg.unreachable_cost },
            predicted: e.pred,
            predicted_world: [pw[0], pw[1], e.pred[2]],
            direction_error: cos.clamp(-1.0, 1.0).acos(),
            contact_world: contact,
            normal_world: n,
            push_dir_world: d,
            reachable: e.reachable,
            evaluations: ctx.evaluations,
            reach_checks: ctx.reach_checks,
        })
    }

    /// The push length rule: the object moves about `|(vx, vy)_pred|` per metre
    /// of push, so a push of `push_gain * distance / |(vx, vy)_pred|` covers the
    /// fraction `push_gain` of the remaining `distance`; at most
    /// `distance / max_response` (the strongest response a push can give
    /// stops at the waypoint); clamped to `[push_min, push_max]` (it shrinks
    /// as the object nears the waypoint).
    pub fn push_length(&self, distance: f64, plan: &PokePlan) -> f64 {
        let ratio = plan.predicted[0].hypot(plan.predicted[1]).max(self.cfg.min_response);
        let d = distance.max(0.0);
        let l = (self.cfg.push_gain * d / ratio).min(d / self.cfg.max_response);
        if l.is_finite() {
            l.clamp(self.cfg.push_min, self.cfg.push_max)
        } else {
            self.cfg.push_min
        }
    }

    /// Plans a poke that moves the object towards `waypoint` (`world`, m)
    /// and, if `heading` is given, turns it towards that heading (rad); the
    /// desired motion is `[dx, dy, wrap(heading - theta)]` (omega 0 without a
    /// heading), weighted by `weights`. The push length covers `push_gain`
    /// of the remaining weighted distance `|(dx, dy, w_omega * dtheta)|`.
    pub fn plan_towards_pose<M: ResponseModel + ?Sized, F: Fn(&PokeCandidate) -> bool>(
        &self,
        model: &M,
        pose: [f64; 3],
        waypoint: [f64; 2],
        heading: Option<f64>,
        reachable: F,
    ) -> Result<(PokePlan, f64), PlanError> {
        check_finite("waypoint", &waypoint)?;
        if let Some(h) = heading {
            check_finite("heading", &[h])?;
        }
        let dx = waypoint[0] - pose[0];
        let dy = waypoint[1] - pose[1];
        let dtheta = heading.map_or(0.0, |h| wrap_pi(h - pose[2]));
        let plan = self.plan_with_reach(model, pose, [dx, dy, dtheta], reachable)?;
        let remaining = dx.hypot(dy).hypot(self.cfg.weights[2] * dtheta);
        let len = self.push_length(remaining, &plan);
        Ok((plan, len))
    }

    /// Plans a poke that moves the object's centre towards `waypoint`
    /// (`world`, m) and the push length for it (rotation as weighted by
    /// `weights[2]`: the desired omega is 0).
    pub fn plan_towards<M: ResponseModel + ?Sized, F: Fn(&PokeCandidate) -> bool>(
        &self,
        model: &M,
        pose: [f64; 3],
        waypoint: [f64; 2],
        reachable: F,
    ) -> Result<(PokePlan, f64), PlanError> {
        check_finite("waypoint", &waypoint)?;
        let dx = waypoint[0] - pose[0];
        let dy = waypoint[1] - pose[1];
        let plan = self.plan_with_reach(model, pose, [dx, dy, 0.0], reachable)?;
        let len = self.push_length(dx.hypot(dy), &plan);
        Ok((plan, len))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use learner::test_util::random_model;
    use learner::{Encoding, QuasiStaticModel};
    use std::time::Instant;

    fn setup() -> (Footprint, QuasiStaticModel) {
        let fp = Footprint::rectangle(0.09, 0.09);
        let m = QuasiStaticModel::new(&fp, 0.3).unwrap();
        (fp, m)
    }

    fn angle_of(v: [f64; 2]) -> f64 {
        v[1].atan2(v[0])
    }

    /// Under the ellipsoidal limit surface the centre moves parallel to the
    /// contact force, so a single poke can only move the square's centre within
    /// `atan(mu)` of a face normal (object frame: 0, 90, 180, 270 degrees).
    /// The best reachable error for a desired direction is therefore
    /// `max(0, distance to the nearest normal - atan(mu))`.
    fn best_possible_error_deg(dir_obj: f64, mu: f64) -> f64 {
        let d = (0..4)
            .map(|k| poke_numeric::angle_distance(dir_obj, k as f64 * PI / 2.0))
            .fold(f64::INFINITY, f64::min);
        (d - mu.atan()).max(0.0).to_degrees()
    }

    #[test]
    fn chosen_poke_moves_the_baseline_in_the_desired_direction() {
        let (fp, m) = setup();
        let planner = Planner::new(&fp, PlannerConfig::default()).unwrap();
        let pose = [0.3, -0.1, 0.7];
        let mut worst: f64 = 0.0;
        for k in 0..4 {
            for off_deg in [-14.0f64, -7.0, 0.0, 5.0, 12.0] {
                let dir_obj = k as f64 * PI / 2.0 + off_deg.to_radians();
                let dir = dir_obj + pose[2];
                let plan = planner.plan(&m, pose, [dir.cos(), dir.sin(), 0.0]).unwrap();
                // Independent check: ask the baseline itself about the chosen poke,
                // rotate its response into the world frame.
                let r = m.response(plan.phi, plan.alpha);
                let vw = rot(pose[2], [r[0], r[1]]);
                let err = poke_numeric::angle_distance(angle_of(vw), dir).to_degrees();
                worst = worst.max(err);
                assert!(err < 2.0, "desired {:.1} deg: got {:.2} deg off ({plan:?})", dir.to_degrees(), err);
                assert!(vw[0].hypot(vw[1]) > 0.2, "the poke actually moves the object: {vw:?}");
                assert!((plan.direction_error.to_degrees() - err).abs() < 1e-6);
                // The contact point lies on the object's boundary, in world.
                let local = rot(-pose[2], [plan.contact_world[0] - pose[0], plan.contact_world[1] - pose[1]]);
                assert!((local[0].abs().max(local[1].abs()) - 0.045).abs() < 1e-9, "{local:?}");
            }
        }
        println!("worst direction error over 20 reachable directions: {worst:.3} deg");
    }

    #[test]
    fn unreachable_directions_get_the_closest_possible_poke() {
        let (fp, m) = setup();
        let planner = Planner::new(&fp, PlannerConfig::default()).unwrap();
        let pose = [0.0, 0.0, -0.4];
        for k in 0..24 {
            let dir_obj = k as f64 * 15f64.to_radians() + 0.02;
            let dir = dir_obj + pose[2];
            let plan = planner.plan(&m, pose, [dir.cos(), dir.sin(), 0.0]).unwrap();
            let bound = best_possible_error_deg(dir_obj, 0.3);
            let err = plan.direction_error.to_degrees();
            assert!(err >= bound - 0.01, "beats physics? {err} < {bound}");
            assert!(err < bound + 1.0, "dir {:.0} deg: {err:.2} deg, best possible {bound:.2}", dir_obj.to_degrees());
        }
    }

    #[test]
    fn nonzero_rotation_weight_reaches_an_achievable_twist() {
        let (fp, m) = setup();
        let c = m.friction_radius();
        let cfg = PlannerConfig { weights: [1.0, 1.0, c], ..PlannerConfig::default() };
        let planner = Planner::new(&fp, cfg).unwrap();
        let pose = [0.0, 0.0, -1.2];
        for &(phi0, alpha0) in &[(2.9, 0.0), (0.4, -0.3), (4.0, 0.5), (5.5, 0.2)] {
            let target = m.response(phi0, alpha0);
            let tw = rot(pose[2], [target[0], target[1]]);
            let plan = planner.plan(&m, pose, [tw[0], tw[1], target[2]]).unwrap();
            assert!(plan.cost < 1e-4, "target ({phi0}, {alpha0}) {target:?}: {plan:?}");
            assert!(plan.direction_error.to_degrees() < 1.0, "{plan:?}");
            // Compare in the dimensionless space (vx, vy, c * omega).
            let r = m.response(plan.phi, plan.alpha);
            let (a, b) = ([target[0], target[1], c * target[2]], [r[0], r[1], c * r[2]]);
            let cos = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2])
                / ((a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt() * (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt());
            assert!(cos.acos().to_degrees() < 1.0);
        }
        // Pure rotation is asked for: the plan must at least turn the right way.
        let plan = planner.plan(&m, pose, [0.0, 0.0, 1.0]).unwrap();
        assert!(m.response(plan.phi, plan.alpha)[2] > 0.0, "{plan:?}");
    }

    #[test]
    fn reachability_hook_is_respected() {
        let (fp, m) = setup();
        let planner = Planner::new(&fp, PlannerConfig::default()).unwrap();
        let pose = [0.2, 0.0, 0.3];
        // Only contact points on the robot's side (world x below the object's centre).
        let reach = |c: &PokeCandidate| c.contact_world[0] < pose[0] - 0.01;
        // Reachable faces: normals at 17, 107 and -73 degrees (world), each
        // moving the object within atan(0.3) = 16.7 degrees of its normal.
        for dir_deg in [10.0f64, 25.0, 100.0, -70.0] {
            let dir = dir_deg.to_radians();
            let plan = planner.plan_with_reach(&m, pose, [dir.cos(), dir.sin(), 0.0], reach).unwrap();
            let chosen = PokeCandidate { phi: plan.phi, alpha: plan.alpha, contact_world: plan.contact_world, push_dir_world: plan.push_dir_world };
            assert!(plan.reachable && reach(&chosen), "{plan:?}");
            assert!(plan.direction_error.to_degrees() < 2.0, "{dir_deg}: {plan:?}");
        }
        // Nothing reachable: the plan says so.
        let plan = planner.plan_with_reach(&m, pose, [1.0, 0.0, 0.0], |_| false).unwrap();
        assert!(!plan.reachable);
    }

    #[test]
    fn skipping_the_hook_where_the_model_settles_it_changes_no_plan() {
        let (fp, base) = setup();
        let learned = random_model(Encoding::Periodic, 0, 3);
        let planner = Planner::new(&fp, PlannerConfig::default()).unwrap();
        let pose = [0.1, 0.2, 0.3];
        // Hooks of different shapes: a reach box, a band of push directions,
        // a scatter of refused pokes.
        let hooks: [&dyn Fn(&PokeCandidate) -> bool; 3] = [
            &|c| c.contact_world[0] < 0.12 && c.contact_world[1] > 0.17,
            &|c| c.push_dir_world[0] > -0.3,
            &|c| ((c.phi * 1e3) as i64 + (c.alpha * 1e3) as i64).rem_euclid(5) != 0,
        ];
        let (mut lazy_checks, mut eager_checks) = (0, 0);
        for model in [&base as &dyn ResponseModel, &learned] {
            for (h, hook) in hooks.iter().enumerate() {
                for k in 0..24 {
                    let dir = k as f64 * 0.37;
                    let want = [dir.cos(), dir.sin(), 0.0];
                    let lazy = planner.search(model, pose, want, hook, true).unwrap();
                    let eager = planner.search(model, pose, want, hook, false).unwrap();
                    let same = PokePlan { reach_checks: eager.reach_checks, ..lazy };
                    assert_eq!(same, eager, "hook {h}, direction {k}");
                    assert!(lazy.reach_checks <= eager.reach_checks);
                    lazy_checks += lazy.reach_checks;
                    eager_checks += eager.reach_checks;
                }
            }
        }
        println!("hook calls: {lazy_checks} lazy, {eager_checks} eager");
        assert!(lazy_checks < eager_checks, "{lazy_checks} vs {eager_checks}");
    }

    #[test]
    fn push_length_shrinks_near_the_waypoint() {
        let (fp, m) = setup();
        let planner = Planner::new(&fp, PlannerConfig::default()).unwrap();
        let pose = [0.0, 0.0, 0.0];
        let (plan, far) = planner.plan_towards(&m, pose, [0.2, 0.0], |_| true).unwrap();
        assert_eq!(far, 0.03, "clamped to push_max far away");
        let speed = plan.predicted[0].hypot(plan.predicted[1]);
        let near = planner.push_length(0.02, &plan);
        assert!((near - (0.5 * 0.02 / speed).min(0.02)).abs() < 1e-12, "{near}");
        // A weak predicted motion asks for a long push; it is cut so that
        // the strongest response (max_response) stops at the waypoint.
        let weak = PokePlan { predicted: [0.05, 0.0, 0.0], ..plan.clone() };
        assert_eq!(planner.push_length(0.02, &weak), 0.02, "0.5 * 0.02 / 0.05 = 0.2 m, cut to 0.02 / 1.0");
        assert_eq!(planner.push_length(0.0001, &plan), 0.003);
        assert!(planner.plan_towards(&m, pose, [0.0, 0.0], |_| true).is_err());
    }

    #[test]
    fn pusher_path_starts_outside_and_touches_the_contact() {
        let (fp, m) = setup();
        let planner = Planner::new(&fp, PlannerConfig::default()).unwrap();
        let plan = planner.plan(&m, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]).unwrap();
        let [start, touch, end] = plan.pusher_path(0.005, 0.02, 0.01);
        // Pushing +x: contact on the -x face, the pusher centre 5 mm outside it.
        assert!((plan.contact_world[0] + 0.045).abs() < 1e-9, "{plan:?}");
        assert!((touch[0] + 0.050).abs() < 1e-6);
        assert!(start[0] < touch[0] && end[0] > touch[0]);
        let d = ((end[0] - touch[0]).powi(2) + (end[1] - touch[1]).powi(2)).sqrt();
        assert!((d - 0.01).abs() < 1e-12);
    }

    #[test]
    fn bad_inputs_and_configs_are_refused() {
        let (fp, m) = setup();
        let planner = Planner::new(&fp, PlannerConfig::default()).unwrap();
        let e = planner.plan(&m, [0.0, f64::NAN, 0.0], [1.0, 0.0, 0.0]).unwrap_err();
        assert_eq!(e.to_string(), "pose[1] = NaN: must be finite");
        assert!(matches!(planner.plan(&m, [0.0; 3], [0.0, 0.0, 1.0]), Err(PlanError::ZeroDesired { .. })));
        let e = PlannerConfig::from_toml_str("weights = [1.0, -1.0, 0.0]").unwrap_err();
        assert!(e.message.contains("planner.weights[1] = -1"), "{}", e.message);
        let e = PlannerConfig::from_toml_str("starts = 40").unwrap_err();
        assert!(e.message.contains("planner.starts = 40"), "{}", e.message);
        let c = PlannerConfig::from_toml_str("cost = \"scaled\"\nalpha_limit = 1.5").unwrap();
        assert_eq!((c.cost, c.alpha_limit), (CostMode::Scaled, 1.5));
        // The scaled cost with a limited alpha range also finds the direction.
        let p = Planner::new(&fp, c).unwrap();
        let plan = p.plan(&m, [0.0; 3], [0.2, 1.0, 0.0]).unwrap();
        assert!(plan.direction_error.to_degrees() < 2.0 && plan.alpha.abs() <= 1.5, "{plan:?}");
    }

    /// Benchmark (`cargo test --release -p poke_planning -- --ignored --nocapture`):
    /// planning time per poke with the baseline and a learned model.
    #[test]
    #[ignore = "benchmark"]
    fn planning_time_benchmark() {
        let (fp, base) = setup();
        let planner = Planner::new(&fp, PlannerConfig::default()).unwrap();
        let learned = random_model(Encoding::Periodic, 0, 3);
        let n = 200;
        for (name, model) in [("baseline", &base as &dyn ResponseModel), ("learned_11_3_12_6_9_4", &learned)] {
            let mut evals = 0;
            let t0 = Instant::now();
            for k in 0..n {
                let dir = k as f64 * 0.37;
                let plan = planner.plan(model, [0.1, 0.2, 0.3], [dir.cos(), dir.sin(), 0.0]).unwrap();
                evals += plan.evaluations;
            }
            let per = t0.elapsed().as_secs_f64() / n as f64;
            println!(
                "{{\"bench\":\"plan_time\",\"model\":\"{name}\",\"ms_per_plan\":{:.4},\"evaluations\":{}}}",
                per * 1e3,
                evals / n
            );
        }
    }
}
