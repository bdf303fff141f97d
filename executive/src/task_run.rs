//! The task loop: push an object along waypoints with a learned model (paper Sec. V).
//!
//! Closed loop, one poke at a time:
//! 1. wait for a settled object pose from perception;
//! 2. if the centre is within the task's tolerance of the waypoint being
//!    approached, the waypoint is reached: go on to the next;
//! 3. otherwise plan the poke `(phi, alpha)` whose predicted motion points
//!    from the pose to the waypoint ([`learner::Planner`], several local
//!    starts), with the push length shrinking near the waypoint; choose the
//!    tool that can make it (the one in use if both can);
//! 4. poke, measure the response; with online update on, the observed poke
//!    joins the training data and the model is retrained every few pokes.
//!
//! # What sees what
//!
//! The loop (steps 1–4) sees the object through perception only. The
//! metrics come from an [`Evaluation`] of the simulator's ground truth (the
//! [`crate::TruthRecorder`]), whose data never flow back into planning.

use crate::ctx::{Ctx, CtxError};
use crate::running_set::{RunningSet, SetError};
use crate::session::{Outcome, Session};
use crate::task_result::{TaskPoke, TaskResult};
use poke_planning::LocalCorrectionError;
use learner::measure::MeasureConfig;
use poke_planning::PlanError;
use poke_planning::{PokeGeometry, PokeSetup, RouteCache};
use learner::{quality, search, PokeModel, PokeRecord, SearchConfig, Source};
use poke_planning::{aim_point, ContactOffset, ContactOffsetConfig, CutReason, LocalCorrection, LocalCorrectionConfig, PokeCandidate, PokePlan, Planner, PushWatch, TaskDescription};
use poke_contract::{GroundTruth, PokeRejection, PokeStatus};
use poke_description::RobotDescription;
use std::io::Write;
use std::time::Instant;

/// Measured |(vx, vy)| below which a poke counts as having left the object still.
const NO_MOTION: f64 = 0.05;
/// Half-width (rad) in phi and alpha of the neighbourhood of a poke that left
/// the object still, avoided until the object moves.
const DEAD_POKE_RADIUS: f64 = 0.35;
/// Motion (m, rad) after which the avoided pokes are forgotten.
const DEAD_POKE_MOTION: f64 = 0.003;
const DEAD_POKE_MOTION_RAD: f64 = 0.05;

/// A poke whose push was cut because the object strayed (away from the
/// waypoint or out of the corridor) is avoided, like a dead one, while the
/// object is within this distance (m) and heading (rad) of where it strayed.
const STRAYED_POKE_NEAR: f64 = 0.03;
const STRAYED_POKE_NEAR_RAD: f64 = 0.3;

/// A push that ended at least this much (m) short of its planned length was cut.
const CUT_MARGIN: f64 = 0.001;

/// Pokes in a row that make no progress and end with the object unseen before the task gives up.
pub const MAX_UNSEEN_IN_A_ROW: usize = 4;
/// Plans in a row that no allowed tool reaches (each followed by parking) before the task fails.
pub const MAX_UNREACHABLE_IN_A_ROW: usize = 3;
/// Pokes that do not bring the object [`PROGRESS_MIN`] closer to the
/// waypoint (its perceived distance, with a heading error counted as the arc
/// it moves the object's corners) before the task stops: the object is where
/// no reachable poke moves it toward the waypoint. (20 stopped a `square` run
/// that stood 28 pokes at a corner by the PA-10's reach edge and then went
/// on to reach every corner.)
pub const MAX_POKES_WITHOUT_PROGRESS: usize = 40;
/// Progress that counts, m (see [`MAX_POKES_WITHOUT_PROGRESS`]).
pub const PROGRESS_MIN: f64 = 0.002;

/// The header of the pokes CSV file.
pub const POKES_HEADER: &str =
    "n,t_s,target,tool,x,y,heading,phi,alpha,push_length,pred_vx,pred_vy,pred_omega,vx,vy,omega,flags,plan_us,offset_x,offset_y,contact_lag,cut";

/// Settings of the task loop's learning.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskRunOptions {
    /// Online model update.
    pub online_update: bool,
    /// Task pokes between online retrainings.
    pub retrain_every: usize,
    /// Seed of the online update.
    pub seed: u64,
}

/// Why a task stopped before its last waypoint.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    /// The running set failed or a stop was requested.
    #[error(transparent)]
    Set(#[from] SetError),
    /// The tools' kinematics.
    #[error(transparent)]
    Ctx(#[from] CtxError),
    /// The local correction's settings.
    #[error(transparent)]
    LocalCorrection(#[from] LocalCorrectionError),
    /// The planner failed.
    #[error("planning: {0}")]
    Planning(#[from] PlanError),
    /// The object was not seen settled too often.
    #[error("the object was not seen settled {times} times in a row")]
    NotSeen {
        /// Times in a row (allowed: fewer than [`MAX_UNSEEN_IN_A_ROW`]).
        times: usize,
    },
    /// No progress toward a waypoint for too long.
    #[error("{pokes} pokes without bringing the object {:.0} mm closer to waypoint {waypoint}: it is at [{:.3}, {:.3}], {:.1} mm away (best {:.1} mm); no reachable poke moved it there", PROGRESS_MIN * 1e3, at[0], at[1], remaining * 1e3, best * 1e3)]
    NoProgress {
        /// Pokes without progress (allowed: [`MAX_POKES_WITHOUT_PROGRESS`]).
        pokes: usize,
        /// The waypoint (1-based).
        waypoint: usize,
        /// Where the object is, m.
        at: [f64; 2],
        /// Its remaining distance, m.
        remaining: f64,
        /// The best so far, m.
        best: f64,
    },
    /// The task's `max_pokes` ran out.
    #[error("max_pokes = {max} reached before waypoint {waypoint}")]
    MaxPokes {
        /// The task's max_pokes.
        max: usize,
        /// The waypoint (1-based).
        waypoint: usize,
    },
    /// No allowed tool reaches the planned poke.
    #[error("no allowed tool reaches the planned poke (phi {:.1} deg, alpha {:.1} deg) with the object at [{:.3}, {:.3}]", phi.to_degrees(), alpha.to_degrees(), at[0], at[1])]
    Unreachable {
        /// The planned poke, rad.
        phi: f64,
        /// The planned poke, rad.
        alpha: f64,
        /// Where the object is, m.
        at: [f64; 2],
    },
    /// The controller refused a poke.
    #[error("poke refused: {reason:?} (value {value}, limit {limit})")]
    Refused {
        /// Why.
        reason: Option<PokeRejection>,
        /// The value refused.
        value: f64,
        /// The limit it broke.
        limit: f64,
    },
}

impl TaskError {
    /// Whether the task stopped because a stop was requested.
    pub fn is_interrupted(&self) -> bool {
        matches!(self, TaskError::Set(SetError::Interrupted))
    }
}

/// The evaluation of a task run against the simulator's ground truth.
pub trait Evaluation {
    /// The ground truth at `tick` (or the latest, if it does not come).
    fn at(&self, tick: u64) -> Option<GroundTruth>;
    /// Waypoint `target` was declared reached with the object truly at `pose`.
    fn reached(&self, target: usize, pose: [f64; 3]);
    /// The next waypoint is the target from `tick` on.
    fn next_target_from(&self, tick: u64);
}

/// The tool setups with the push travel set to `travel`.
pub fn with_travel(setups: &[PokeSetup], travel: f64) -> Vec<PokeSetup> {
    setups
        .iter()
        .map(|s| {
            let mut s = s.clone();
            s.config.travel_after_contact = travel;
            s
        })
        .collect()
}

/// The planner's reachability hook: whether an allowed tool can make the
/// candidate poke with the object at `pose`, each tool's approach starting at `from`.
/// `caches[t]`: tool `t`'s routes with the object at `pose`.
pub fn any_tool_reaches(
    setups: &[PokeSetup],
    allowed: &[usize],
    pose: [f64; 3],
    from: &[[f64; 2]],
    caches: &[RouteCache],
    c: &PokeCandidate,
) -> bool {
    allowed.iter().any(|&t| PokeGeometry::plan_cached(&setups[t], pose, c.phi, c.alpha, from[t], &caches[t]).is_ok())
}

/// The first allowed tool (the current one first) that can make the poke.
fn pick_tool(
    setups: &[PokeSetup],
    allowed: &[usize],
    current: usize,
    pose: [f64; 3],
    phi: f64,
    alpha: f64,
    from: &[[f64; 2]],
) -> Option<(usize, PokeGeometry)> {
    let order = std::iter::once(current).chain(allowed.iter().copied().filter(|&t| t != current));
    for t in order {
        if !allowed.contains(&t) {
            continue;
        }
        if let Ok(g) = PokeGeometry::plan(&setups[t], pose, phi, alpha, from[t]) {
            return Some((t, g));
        }
    }
    None
}

/// A task to run: the task (in the table's and the robot's frame), the
/// robot, the tools' setups and the planner.
pub struct TaskRun<'a> {
    /// Learning settings.
    pub opts: &'a TaskRunOptions,
    /// The task as given, in the table's frame (evaluation only).
    pub table_task: &'a TaskDescription,
    /// The task in the robot's frame (what perception reports).
    pub task: &'a TaskDescription,
    /// The robot.
    pub desc: &'a RobotDescription,
    /// One setup per tool.
    pub setups: &'a [PokeSetup],
    /// The tools the task may use.
    pub allowed: &'a [usize],
    /// The planner.
    pub planner: &'a Planner,
}

/// The loop's state and outputs.
struct Loop<'a, 'x, E, W: Write> {
    ctx: Ctx<'a>,
    model: &'x mut PokeModel,
    training: &'x mut Vec<PokeRecord>,
    truth: &'x E,
    pokes: &'x mut csv::Writer<W>,
    result: &'x mut TaskResult,
    wall: Instant,
    mcfg: MeasureConfig,
    speed: f64,
    id_base: u64,
    next_id: u64,
    after_ns: u64,
    target: usize,
    unseen: usize,
    unreachable: usize,
    since_retrain: usize,
    // The tools' reach for the planner's reachability hook: at the longest
    // push first; if no poke is reachable so, at the shortest (the push is
    // then cut to what the tool reaches).
    longest: Vec<PokeSetup>,
    shortest: Vec<PokeSetup>,
    // Pokes that left the object where it was, at the pose they were planned
    // for: the planner avoids their neighbourhood until the object moves.
    dead: Vec<(f64, f64)>,
    // Pokes cut because the object strayed, with the pose they were planned at.
    strayed: Vec<([f64; 3], (f64, f64))>,
    // The pusher meets the object later or earlier than planned where the
    // camera calibration cannot absorb the arm's error: learnt from the pokes.
    offset: ContactOffset,
    // The residuals of this task's pokes, if the task asks for them.
    local: LocalCorrection,
    dead_at: [f64; 3],
    // (target, its least remaining distance, pokes since that improved).
    progress: (usize, f64, usize),
}

/// The object's perceived pose against the waypoint being approached.
struct Seen {
    pose: [f64; 3],
    truth_now: [f64; 3],
    wp: [f64; 2],
    want_heading: Option<f64>,
    dist: f64,
    dheading: f64,
}

/// A planned poke.
struct Planned {
    plan: PokePlan,
    push: f64,
    plan_us: f64,
    plan_wall_us: f64,
    /// The contact offset the plan was made with.
    d: [f64; 2],
    /// Where the contact geometry was planned (the pose plus the offset).
    at: [f64; 3],
    from: Vec<[f64; 2]>,
    seg_from: [f64; 2],
}

/// How a made poke went.
struct Made {
    flags: u32,
    response: [f64; 3],
    status: PokeStatus,
    travel: f64,
    why: Option<CutReason>,
}

impl<'a> TaskRun<'a> {
    /// Runs the loop until the last waypoint is reached, filling `result`
    /// and writing a row per poke to `pokes`; `model` and `training` are
    /// updated by the online update.
    #[allow(clippy::too_many_arguments)]
    pub fn run<S: RunningSet, E: Evaluation, W: Write>(
        &self,
        s: &mut Session<S>,
        model: &mut PokeModel,
        training: &mut Vec<PokeRecord>,
        truth: &E,
        pokes: &mut csv::Writer<W>,
        result: &mut TaskResult,
        wall: Instant,
    ) -> Result<(), TaskError> {
        let mut ocfg = ContactOffsetConfig::default();
        // No larger than the descent's clearance of any tool (see its docs).
        ocfg.max = self.setups.iter().map(|s| s.config.min_clearance).fold(ocfg.max, f64::min);
        let mut lp = Loop {
            ctx: Ctx::new(self.desc, self.setups, self.allowed[0])?,
            model,
            training,
            truth,
            pokes,
            result,
            wall,
            mcfg: MeasureConfig::default(),
            speed: self.task.speed.min(self.desc.control.max_tip_speed),
            id_base: (std::process::id() as u64) << 32 | 0x8000_0000,
            next_id: 0,
            after_ns: 0,
            target: 0,
            unseen: 0,
            unreachable: 0,
            since_retrain: 0,
            longest: with_travel(self.setups, self.planner.config().push_max),
            shortest: with_travel(self.setups, self.planner.config().push_min),
            dead: Vec::new(),
            strayed: Vec::new(),
            offset: ContactOffset::new(ocfg),
            local: LocalCorrection::new(LocalCorrectionConfig::default())?,
            dead_at: [f64::NAN; 3],
            progress: (usize::MAX, f64::INFINITY, 0usize),
        };
        if s.by_hand.is_some() {
            // Realtime: a person puts the object at the task's start, with
            // the pusher out of the way.
            lp.ctx.park(s, None)?;
            lp.after_ns = s.wait_placed(self.task.start, &crate::Region::new(self.setups))?;
        }
        while lp.target < self.task.waypoints.len() {
            s.set.check()?;
            self.step(s, &mut lp)?;
        }
        Ok(())
    }

    /// One pass: a settled pose; the waypoint reached, or a poke toward it.
    fn step<S: RunningSet, E: Evaluation, W: Write>(&self, s: &mut Session<S>, lp: &mut Loop<'a, '_, E, W>) -> Result<(), TaskError> {
        let Some(pose) = s.wait_settled(lp.after_ns, &mut lp.ctx)? else {
            lp.unseen += 1;
            if lp.unseen >= MAX_UNSEEN_IN_A_ROW {
                return Err(TaskError::NotSeen { times: lp.unseen });
            }
            lp.ctx.park(s, None)?;
            lp.after_ns = s.poses.latest_t_ns;
            return Ok(());
        };
        lp.unseen = 0;
        let truth_now = lp.truth.at(s.tick()).map(|g| g.object_pose).unwrap_or([f64::NAN; 3]);
        let wp = self.task.waypoints[lp.target];
        let want_heading = self.task.headings.as_ref().map(|h| h[lp.target]);
        let dist = (wp[0] - pose[0]).hypot(wp[1] - pose[1]);
        let dheading = want_heading.map_or(0.0, |h| learner::angles::wrap_pi(h - pose[2]));
        let seen = Seen { pose, truth_now, wp, want_heading, dist, dheading };
        if dist <= self.task.tolerance && dheading.abs() <= self.task.heading_tolerance {
            self.reach(s, lp, &seen);
            return Ok(());
        }
        self.check_progress(lp, &seen)?;
        let planned = self.plan(s, lp, &seen)?;
        let Some((tool, g)) = self.pick(s, lp, &seen, &planned)? else { return Ok(()) };
        let made = self.make(s, lp, &seen, &planned, tool, &g)?;
        self.learn(s, lp, &seen, &planned, &g, &made);
        let tp = self.record(lp, &seen, planned, tool, &made);
        self.update_online(s, lp, &tp, &made);
        lp.result.pokes.push(tp);
        lp.progress.2 += 1;
        Ok(())
    }

    /// The waypoint is reached: scores it against the ground truth and goes on to the next.
    fn reach<S: RunningSet, E: Evaluation, W: Write>(&self, s: &mut Session<S>, lp: &mut Loop<'a, '_, E, W>, seen: &Seen) {
        let target = lp.target;
        // Evaluation: the true pose against the waypoint in the table's frame.
        let gt = lp.truth.at(s.tick()).map(|g| g.object_pose).unwrap_or([f64::NAN; 3]);
        let table_wp = self.table_task.waypoints[target];
        let true_err = (gt[0] - table_wp[0]).hypot(gt[1] - table_wp[1]);
        lp.truth.reached(target, gt);
        if let Some(h) = self.table_task.headings.as_ref().map(|h| h[target]) {
            lp.result.heading_errors.push(learner::angles::wrap_pi(h - gt[2]).abs());
        }
        lp.result.waypoints_reached += 1;
        lp.result.perceived_errors.push(seen.dist);
        println!(
            "  waypoint {}/{} [{:.3}, {:.3}] reached after {} pokes: perceived {:.1} mm away, truly {:.1} mm (wall {:.1} s)",
            target + 1,
            self.task.waypoints.len(),
            seen.wp[0],
            seen.wp[1],
            lp.result.pokes.len(),
            seen.dist * 1000.0,
            true_err * 1000.0,
            lp.wall.elapsed().as_secs_f64()
        );
        lp.target += 1;
        lp.truth.next_target_from(s.tick() + 1);
    }

    /// Fails if the object has not come closer for too long, or the task's pokes ran out.
    fn check_progress<E, W: Write>(&self, lp: &mut Loop<'a, '_, E, W>, seen: &Seen) -> Result<(), TaskError> {
        let target = lp.target;
        let remaining = seen.dist.hypot(self.setups[0].circumradius * seen.dheading);
        if lp.progress.0 != target || remaining < lp.progress.1 - PROGRESS_MIN {
            lp.progress = (target, remaining, 0);
        } else if lp.progress.2 >= MAX_POKES_WITHOUT_PROGRESS {
            return Err(TaskError::NoProgress {
                pokes: lp.progress.2,
                waypoint: target + 1,
                at: [seen.pose[0], seen.pose[1]],
                remaining,
                best: lp.progress.1,
            });
        }
        if lp.result.pokes.len() >= self.task.max_pokes {
            return Err(TaskError::MaxPokes { max: self.task.max_pokes, waypoint: target + 1 });
        }
        Ok(())
    }

    /// Plans the poke toward the waypoint with the reachability of the
    /// allowed tools at a nominal push length.
    fn plan<S: RunningSet, E, W: Write>(&self, s: &mut Session<S>, lp: &mut Loop<'a, '_, E, W>, seen: &Seen) -> Result<Planned, TaskError> {
        let (pose, wp) = (seen.pose, seen.wp);
        let from = lp.ctx.froms(s)?;
        let (t0, cpu0) = (Instant::now(), poke_runtime::time::thread_cpu_ns());
        let moved = (pose[0] - lp.dead_at[0]).hypot(pose[1] - lp.dead_at[1]) > DEAD_POKE_MOTION
            || (learner::angles::wrap_pi(pose[2] - lp.dead_at[2])).abs() > DEAD_POKE_MOTION_RAD;
        if moved {
            lp.dead.clear();
        }
        lp.strayed.retain(|(at, _)| {
            (pose[0] - at[0]).hypot(pose[1] - at[1]) < STRAYED_POKE_NEAR && learner::angles::wrap_pi(pose[2] - at[2]).abs() < STRAYED_POKE_NEAR_RAD
        });
        let (dead, strayed) = (&lp.dead, &lp.strayed);
        let near_dead = |phi: f64, alpha: f64| {
            dead.iter().chain(strayed.iter().map(|(_, pa)| pa)).any(|&(p, a)| {
                learner::angles::wrap_pi(phi - p).abs() < DEAD_POKE_RADIUS && learner::angles::wrap_pi(alpha - a).abs() < DEAD_POKE_RADIUS
            })
        };
        // The contact geometry is planned where the pusher will meet the object.
        let d = lp.offset.offset();
        let at = [pose[0] + d[0], pose[1] + d[1], pose[2]];
        let caches: Vec<RouteCache> = self.setups.iter().map(|_| RouteCache::new(at)).collect();
        let allowed = self.allowed;
        let reach_with =
            |sized: &[PokeSetup], c: &PokeCandidate| !near_dead(c.phi, c.alpha) && any_tool_reaches(sized, allowed, at, &from, &caches, c);
        // Follow the segment from the previous waypoint (the start for the first).
        let seg_from = if lp.target == 0 { [self.task.start[0], self.task.start[1]] } else { self.task.waypoints[lp.target - 1] };
        let aim = aim_point(seg_from, wp, [pose[0], pose[1]], self.task.lookahead);
        let corrected = lp.local.corrected(&*lp.model);
        let (mut plan, mut push) =
            self.planner.plan_towards_pose(&corrected, pose, aim, seen.want_heading, |c| reach_with(&lp.longest, c))?;
        if !plan.reachable {
            (plan, push) = self.planner.plan_towards_pose(&corrected, pose, aim, seen.want_heading, |c| reach_with(&lp.shortest, c))?;
        }
        let plan_us = (poke_runtime::time::thread_cpu_ns() - cpu0) as f64 * 1e-3;
        let plan_wall_us = t0.elapsed().as_secs_f64() * 1e6;
        Ok(Planned { plan, push, plan_us, plan_wall_us, d, at, from, seg_from })
    }

    /// The tool and geometry of the planned poke: the push with the expected
    /// contact delay added; if its end leaves every tool's reach, the push
    /// as planned, then shorter ones down to the shortest. `None` (after
    /// parking) if no tool reaches it.
    fn pick<S: RunningSet, E, W: Write>(
        &self,
        s: &mut Session<S>,
        lp: &mut Loop<'a, '_, E, W>,
        seen: &Seen,
        p: &Planned,
    ) -> Result<Option<(usize, PokeGeometry)>, TaskError> {
        let (push, plan) = (p.push, &p.plan);
        let push_min = self.planner.config().push_min;
        let picked = [push + lp.offset.extra_travel(), push, 0.75 * push, 0.5 * push, 0.25 * push, push_min]
            .iter()
            .filter(|&&travel| travel >= push_min)
            .find_map(|&travel| {
                pick_tool(&with_travel(self.setups, travel), self.allowed, lp.ctx.tool, p.at, plan.phi, plan.alpha, &p.from)
            });
        let Some((tool, g)) = picked else {
            // Nothing reachable from here: the way around the object depends
            // on where the pusher stands. Park (alternately at the two
            // corners) and plan again; give up after a few tries.
            lp.unreachable += 1;
            if lp.unreachable > MAX_UNREACHABLE_IN_A_ROW {
                return Err(TaskError::Unreachable { phi: plan.phi, alpha: plan.alpha, at: [seen.pose[0], seen.pose[1]] });
            }
            println!("  no tool reaches a poke from here: parking and planning again");
            lp.ctx.park_attempt(s, Some(seen.pose), lp.unreachable - 1)?;
            lp.after_ns = 0;
            return Ok(None);
        };
        lp.unreachable = 0;
        if tool != lp.ctx.tool {
            // The new tool's approach starts where its tip is and is routed
            // around the object with every tip of the hand kept clear of it.
            println!(
                "  tool {} -> {} (the planned poke is out of the current tool's reach)",
                self.desc.tools[lp.ctx.tool].name, self.desc.tools[tool].name
            );
            lp.ctx.tool = tool;
        }
        Ok(Some((tool, g)))
    }

    /// Sends the poke, follows it (cutting the push when the object has
    /// moved as far as the waypoint was, moves away from it, or strays out
    /// of the task's corridor) and measures the response.
    fn make<S: RunningSet, E, W: Write>(
        &self,
        s: &mut Session<S>,
        lp: &mut Loop<'a, '_, E, W>,
        seen: &Seen,
        p: &Planned,
        tool: usize,
        g: &PokeGeometry,
    ) -> Result<Made, TaskError> {
        let (pose, speed) = (seen.pose, lp.speed);
        lp.next_id += 1;
        let reply = s.send_poke(g, tool, speed, lp.id_base + lp.next_id)?;
        if reply.accepted != 1 {
            return Err(TaskError::Refused { reason: PokeRejection::from_code(reply.reason), value: reply.value, limit: reply.limit });
        }
        // A task that also turns the object pokes it near the waypoint: there
        // only the corridor rule applies.
        let max_move = self.task.headings.is_none().then_some(seen.dist);
        let watch = PushWatch::new(p.seg_from, seen.wp, [pose[0], pose[1]], max_move, self.task.corridor);
        let mut why = None;
        let (outcome, cut_sent) = s.follow_watching(lp.id_base + lp.next_id, |smp| {
            why = watch.should_cut([smp.pose[0], smp.pose[1]]);
            why.is_some()
        })?;
        let mut cut = false;
        let (flags, response, status, travel) = match outcome {
            Outcome::Aborted(st) => (quality::ABORTED, [f64::NAN; 3], st, g.travel_after_contact),
            Outcome::Done(st) => {
                // How far the push went, from its phase's duration.
                let seconds = st.push_end_ns.saturating_sub(st.push_start_ns) as f64 * 1e-9;
                let pushed = poke_kinematics::push_travel(g.push_length, speed, seconds);
                // A cut that came after the push had ended changed nothing.
                cut = cut_sent && pushed < g.push_length - CUT_MARGIN;
                let after_contact = if cut { pushed - g.gap } else { g.travel_after_contact };
                let push_min = self.planner.config().push_min;
                match s.measure(&mut lp.ctx, &st, pose, after_contact.clamp(push_min, g.travel_after_contact), &lp.mcfg)? {
                    // Cut before (nearly) the planned contact: the response per
                    // travel after contact is not defined; kept, but not valid.
                    Ok(m) if after_contact < push_min => (m.flags & !quality::VALID, m.response, st, after_contact.max(0.0)),
                    Ok(m) => (m.flags, m.response, st, after_contact),
                    Err(_) => (quality::MARKER_LOST, [f64::NAN; 3], st, after_contact.max(0.0)),
                }
            }
        };
        let why = if cut { why } else { None };
        Ok(Made { flags, response, status, travel, why })
    }

    /// What the poke teaches: strayed and dead pokes to avoid, the contact
    /// offset, the local correction.
    fn learn<S: RunningSet, E, W: Write>(&self, s: &mut Session<S>, lp: &mut Loop<'a, '_, E, W>, seen: &Seen, p: &Planned, g: &PokeGeometry, m: &Made) {
        let (pose, plan, response) = (seen.pose, &p.plan, m.response);
        if matches!(m.why, Some(CutReason::Away | CutReason::Corridor)) {
            lp.strayed.push((pose, (plan.phi, plan.alpha)));
        }
        lp.after_ns = s.poses.latest_t_ns;
        if m.flags & quality::VALID != 0 {
            if response[0].hypot(response[1]) < NO_MOTION {
                lp.offset.missed(g.direction, plan.alpha);
            } else {
                lp.offset.observe(g.direction, g.gap, &s.poses.samples, pose, m.status.push_start_ns, m.status.push_end_ns, lp.speed);
            }
        }
        if m.flags & quality::VALID != 0 && response[0].hypot(response[1]) < NO_MOTION {
            if lp.dead.is_empty() {
                lp.dead_at = pose;
            }
            lp.dead.push((plan.phi, plan.alpha));
        }
        if self.task.local_correction && m.flags & quality::VALID != 0 {
            // Against the model's own prediction: plan.predicted is corrected.
            let _ = lp.local.observe(plan.phi, plan.alpha, lp.model.predict(plan.phi, plan.alpha), response);
        }
    }

    /// Writes the poke's row to the pokes file and prints it; the poke.
    fn record<E, W: Write>(&self, lp: &mut Loop<'a, '_, E, W>, seen: &Seen, p: Planned, tool: usize, m: &Made) -> TaskPoke {
        let (pose, response, flags) = (seen.pose, m.response, m.flags);
        let cut_why = m.why.map_or("", CutReason::as_str);
        let tp = TaskPoke {
            t_s: m.status.push_start_ns as f64 * 1e-9,
            tool,
            pose,
            plan: p.plan,
            push_length: m.travel,
            cut: m.why,
            plan_us: p.plan_us,
            plan_wall_us: p.plan_wall_us,
        };
        let plan = &tp.plan;
        let row = [
            (lp.result.pokes.len() + 1).to_string(),
            format!("{:.3}", tp.t_s),
            lp.target.to_string(),
            tool.to_string(),
            format!("{:.5}", pose[0]),
            format!("{:.5}", pose[1]),
            format!("{:.5}", pose[2]),
            format!("{:.5}", plan.phi),
            format!("{:.5}", plan.alpha),
            format!("{:.5}", tp.push_length),
            format!("{:.4}", plan.predicted[0]),
            format!("{:.4}", plan.predicted[1]),
            format!("{:.3}", plan.predicted[2]),
            format!("{:.4}", response[0]),
            format!("{:.4}", response[1]),
            format!("{:.3}", response[2]),
            flags.to_string(),
            format!("{:.0}", p.plan_us),
            format!("{:.4}", p.d[0]),
            format!("{:.4}", p.d[1]),
            format!("{:.4}", lp.offset.lag()),
            cut_why.to_string(),
        ];
        let _ = lp.pokes.write_record(&row);
        let _ = lp.pokes.flush();
        println!(
            "  poke {:>3} -> waypoint {}: object [{:.3}, {:.3}, {:5.1} deg] (true [{:.3}, {:.3}], evaluation only) {:.1} mm away; phi {:6.1} deg, alpha {:6.1} deg, push {:.1} mm{}, tool {}, predicted direction error {:.1} deg; measured [{:.3}, {:.3}, {:.2}] (plan {:.0} us CPU)",
            lp.result.pokes.len() + 1,
            lp.target + 1,
            pose[0],
            pose[1],
            pose[2].to_degrees(),
            seen.truth_now[0],
            seen.truth_now[1],
            seen.dist * 1000.0,
            plan.phi.to_degrees(),
            plan.alpha.to_degrees(),
            tp.push_length * 1000.0,
            if cut_why.is_empty() { String::new() } else { format!(" (cut: {cut_why})") },
            self.desc.tools[tool].name,
            plan.direction_error.to_degrees(),
            response[0],
            response[1],
            response[2],
            p.plan_us
        );
        tp
    }

    /// With the online update on, the valid poke joins the training data and
    /// the model is retrained (with the simulator parked) every few pokes.
    fn update_online<S: RunningSet, E, W: Write>(&self, s: &mut Session<S>, lp: &mut Loop<'a, '_, E, W>, tp: &TaskPoke, m: &Made) {
        if !(self.opts.online_update && m.flags & quality::VALID != 0) {
            return;
        }
        let (plan, response) = (&tp.plan, m.response);
        lp.training.push(PokeRecord {
            object: lp.model.object.clone(),
            phi: plan.phi,
            alpha: plan.alpha,
            speed: lp.speed,
            push_length: tp.push_length,
            vx: response[0],
            vy: response[1],
            omega: response[2],
            flags: m.flags,
            t_start_ns: m.status.push_start_ns,
            t_end_ns: m.status.push_end_ns.max(m.status.push_start_ns),
            source: Source::Commanded,
        });
        lp.since_retrain += 1;
        if lp.since_retrain < self.opts.retrain_every {
            return;
        }
        lp.since_retrain = 0;
        let cfg = SearchConfig { hidden1: [1, 6], hidden2: [1, 4], ensemble_members: 0, seed: self.opts.seed, threads: 2, ..SearchConfig::default() };
        let t = Instant::now();
        let (object, training) = (&lp.model.object, &*lp.training);
        let r = s.parked(|| search(object, training, &cfg));
        match r {
            Ok(r) => {
                *lp.model = r.model;
                lp.local.rebase(&*lp.model);
                lp.result.retrainings += 1;
                println!("  model updated online on {} pokes in {:.1} s", lp.model.meta.n_pokes, t.elapsed().as_secs_f64());
            }
            Err(e) => println!("  online update skipped: {e}"),
        }
    }
}
