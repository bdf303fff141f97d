//! A live poking session against the running process set: the ports, the
//! waits for a settled pose, parking the pusher out of the camera's view,
//! following a poke's phases and measuring its response. Shared by
//! `poke explore` and `poke task`.
//!
//! Everything here sees the object through perception only
//! (`poke/perception/object_pose`); the one sim-only service it uses is the
//! object reset, standing in for a person who puts the object back.

use crate::set::RunningSet;
use iceoryx2::port::client::Client;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ZeroCopySend;
use learner::measure::{MeasureConfig, MeasureError, PokeMeasurement, PoseSample, SettleDetector};
use poke_planning::{PokeGeometry, PokeSetup};
use learner::{quality, SplitMix64};
use crate::pacer::{Pacer, DEFAULT_FRAME_TICKS};
use poke_runtime::client::ControllerClient;
use poke_runtime::process;
use poke_contract::*;
use poke_description::{ObjectDescription, Park, RobotDescription};
use poke_kinematics::KinematicChain;
use std::f64::consts::PI;
use std::time::{Duration, Instant};

/// Margin beyond the circumradius by which the reach box is shrunk to give
/// the pokeable region of the object's centre, m.
pub(crate) const POKEABLE_MARGIN: f64 = 0.015;
/// Robot time to wait for a settled pose before resetting the object, ns.
pub(crate) const SETTLE_TIMEOUT_NS: u64 = 5_000_000_000;
/// Robot time after the push end to wait for a settled pose, ns.
pub(crate) const AFTER_TIMEOUT_NS: u64 = 3_000_000_000;
/// Robot time without a settled pose after which the pusher is parked out of view, ns.
pub(crate) const PARK_AFTER_NS: u64 = 500_000_000;
/// Wall-clock limit of any single wait (processes stuck), s.
pub(crate) const WALL_TIMEOUT_S: u64 = 120;


/// The union of the tools' reach boxes (x, y), shrunk by the object's
/// circumradius + margin: where the object's centre must be to be poked.
pub(crate) struct Region {
    pub(crate) min: [f64; 2],
    pub(crate) max: [f64; 2],
}

impl Region {
    pub(crate) fn new(setups: &[PokeSetup]) -> Self {
        let mut min = [f64::INFINITY; 2];
        let mut max = [f64::NEG_INFINITY; 2];
        for s in setups {
            for k in 0..2 {
                min[k] = min[k].min(s.reach_min[k]);
                max[k] = max[k].max(s.reach_max[k]);
            }
        }
        let m = setups[0].circumradius + POKEABLE_MARGIN;
        Region { min: [min[0] + m, min[1] + m], max: [max[0] - m, max[1] - m] }
    }
    pub(crate) fn contains(&self, p: [f64; 2]) -> bool {
        (0..2).all(|k| p[k] >= self.min[k] && p[k] <= self.max[k])
    }
    pub(crate) fn home(&self) -> [f64; 2] {
        [(self.min[0] + self.max[0]) * 0.5, (self.min[1] + self.max[1]) * 0.5]
    }
}

/// A request-response call: send, then poll the pending response.
pub(crate) fn call<Req, Resp>(client: &Client<Ipc, Req, (), Resp, ()>, req: Req, what: &str, timeout: Duration) -> Result<Resp, String>
where
    Req: core::fmt::Debug + ZeroCopySend + Copy + 'static,
    Resp: core::fmt::Debug + ZeroCopySend + Copy + 'static,
{
    let start = Instant::now();
    let pending = loop {
        match client.send_copy(req) {
            Ok(p) => break p,
            Err(e) => {
                if start.elapsed() > timeout {
                    return Err(format!("cannot send {what}: {e:?}"));
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        }
    };
    loop {
        match pending.receive() {
            Ok(Some(r)) => return Ok(*r.payload()),
            Ok(None) => {}
            Err(e) => return Err(format!("{what}: receive reply: {e:?}")),
        }
        if process::termination_requested() {
            return Err("interrupted".into());
        }
        if start.elapsed() > timeout {
            return Err(format!("no reply to {what} within {:.0} s", timeout.as_secs_f64()));
        }
        std::thread::sleep(Duration::from_micros(500));
    }
}

/// The perceived pose stream: every estimate since the last trim, and a
/// settle detector over the newest ones. Perception only, never ground truth.
pub(crate) struct PoseStream {
    pub(crate) sub: Subscriber<Ipc, ObjectPoseEstimate, ()>,
    pub(crate) samples: Vec<PoseSample>,
    pub(crate) settle: SettleDetector,
    pub(crate) settled: Option<[f64; 3]>,
    pub(crate) latest_t_ns: u64,
    pub(crate) first_t_ns: Option<u64>,
    /// Where the object was last seen (or put by a reset): parking routes
    /// around it when no newer pose is at hand.
    pub(crate) last_known: Option<[f64; 3]>,
    /// The shortest interval between two successive poses, ns: the camera's
    /// frame period.
    pub(crate) frame_period_ns: Option<u64>,
}

impl PoseStream {
    /// Drains the topic; returns true if a new sample arrived.
    pub(crate) fn poll(&mut self) -> bool {
        let mut any = false;
        while let Ok(Some(e)) = self.sub.receive() {
            let s = PoseSample::from(e.payload());
            if s.t_ns < self.latest_t_ns {
                continue;
            }
            if self.latest_t_ns > 0 && s.t_ns > self.latest_t_ns {
                let d = s.t_ns - self.latest_t_ns;
                self.frame_period_ns = Some(self.frame_period_ns.map_or(d, |p| p.min(d)));
            }
            self.latest_t_ns = s.t_ns;
            self.first_t_ns.get_or_insert(s.t_ns);
            self.settled = self.settle.push(s);
            if s.valid {
                self.last_known = Some(s.pose);
            }
            self.samples.push(s);
            any = true;
        }
        any
    }
    /// Keeps only the samples at or after `t_ns`.
    pub(crate) fn trim_before(&mut self, t_ns: u64) {
        self.samples.retain(|s| s.t_ns >= t_ns);
    }
}

/// What the campaign loop needs at hand.
pub(crate) struct Ports {
    pub(crate) poke: Client<Ipc, PokeRequest, (), PokeReply, ()>,
    pub(crate) poke_status: Subscriber<Ipc, PokeStatus, ()>,
    pub(crate) cut: Publisher<Ipc, PokeCut, ()>,
    pub(crate) reset: Client<Ipc, SimReset, (), SimResetReply, ()>,
    pub(crate) controller: ControllerClient,
    pub(crate) pacer: Pacer,
    pub(crate) poses: PoseStream,
}

pub(crate) fn open_ports(set: &RunningSet, measure: &MeasureConfig) -> Result<Ports, String> {
    let node = &set.node;
    let s = |e: ServiceOpenError| e.to_string();
    let poke = poke(node).map_err(s)?.client_builder().create().map_err(|e| format!("poke client: {e:?}"))?;
    let poke_status =
        poke_status(node).map_err(s)?.subscriber_builder().create().map_err(|e| format!("poke status: {e:?}"))?;
    let cut = poke_cut(node).map_err(s)?.publisher_builder().create().map_err(|e| format!("poke cut: {e:?}"))?;
    let reset = sim_reset(node).map_err(s)?.client_builder().create().map_err(|e| format!("sim reset client: {e:?}"))?;
    let sub = object_pose(node).map_err(s)?.subscriber_builder().create().map_err(|e| format!("object pose: {e:?}"))?;
    let settle = SettleDetector::new(measure).map_err(|e| e.to_string())?;
    Ok(Ports {
        poke,
        poke_status,
        cut,
        reset,
        controller: ControllerClient::new(node).map_err(s)?,
        pacer: Pacer::new(node, set.paced, Duration::from_secs(WALL_TIMEOUT_S))?,
        poses: PoseStream {
            sub,
            samples: Vec::new(),
            settle,
            settled: None,
            latest_t_ns: 0,
            first_t_ns: None,
            last_known: None,
            frame_period_ns: None,
        },
    })
}

impl Ports {
    /// Robot time of the newest joint state (1 kHz; it advances even when no
    /// camera frame arrives), ns.
    pub(crate) fn robot_now_ns(&mut self) -> u64 {
        self.pacer.gate.latest_state().map(|s| s.stamp.t_ns).unwrap_or(0).max(self.poses.latest_t_ns)
    }

    /// The tick of the newest joint state ([`Pacer::tick`]).
    pub(crate) fn tick(&mut self) -> u64 {
        self.pacer.tick()
    }

    /// Lets time pass in a wait loop ([`Pacer::pace`]), a camera frame
    /// period (measured from the pose stream) at a time.
    pub(crate) fn pace(&mut self) -> Result<(), String> {
        let period = self.poses.frame_period_ns.map_or(DEFAULT_FRAME_TICKS, |ns| ns / TICK_NS);
        self.pacer.pace(period)
    }
}

/// Polls the set and the ports once; fails if a process exited or on Ctrl-C.
pub(crate) fn keep_alive(set: &mut RunningSet) -> Result<(), String> {
    set.check()?;
    set.monitor.poll();
    if process::termination_requested() {
        return Err("interrupted".into());
    }
    Ok(())
}

/// Waits for a settled valid pose newer than `after_ns`; `None` if none came
/// within [`SETTLE_TIMEOUT_NS`] of robot time. If none comes within
/// [`PARK_AFTER_NS`], the pusher is parked out of the camera's view first.
pub(crate) fn wait_settled(set: &mut RunningSet, p: &mut Ports, after_ns: u64, c: &mut Ctx) -> Result<Option<[f64; 3]>, String> {
    let wall = Instant::now();
    let mut t_start = p.robot_now_ns().max(after_ns);
    let mut parks = 0;
    loop {
        keep_alive(set)?;
        p.poses.poll();
        if p.poses.latest_t_ns > after_ns {
            if let Some(pose) = p.poses.settled {
                return Ok(Some(pose));
            }
        }
        let now = p.robot_now_ns();
        if parks < 2 && now > t_start + PARK_AFTER_NS {
            c.park_attempt(set, p, None, parks)?;
            parks += 1;
            t_start = p.robot_now_ns();
        }
        if now > t_start + SETTLE_TIMEOUT_NS {
            return Ok(None);
        }
        if wall.elapsed() > Duration::from_secs(WALL_TIMEOUT_S) {
            return Err(format!("no object pose from perception within {WALL_TIMEOUT_S} s of wall time"));
        }
        p.pace()?;
    }
}

/// The pusher's current position (nominal kinematics), from the controller's status.
pub(crate) fn pusher_position(set: &mut RunningSet, p: &mut Ports) -> Result<[f64; 3], String> {
    let wall = Instant::now();
    loop {
        if let Some(s) = p.controller.latest_status() {
            return Ok(s.pusher_nominal);
        }
        keep_alive(set)?;
        if wall.elapsed() > Duration::from_secs(WALL_TIMEOUT_S) {
            return Err("no controller status".into());
        }
        p.pace()?;
    }
}

/// Puts the object back at the home pose (sim only: a person doing it).
/// Returns the robot time of the reset.
pub(crate) fn reset_object(
    set: &mut RunningSet,
    p: &mut Ports,
    region: &Region,
    object: &ObjectDescription,
    setups: &[PokeSetup],
    rng: &mut SplitMix64,
    id: u64,
) -> Result<u64, String> {
    let mut home = region.home();
    // A pusher that cannot pass over the object must not stand where it is put.
    if !setups[0].lift_over {
        let tip = pusher_position(set, p)?;
        let need = object.circumradius() + setups[0].pusher_radius + 0.01;
        let d = [home[0] - tip[0], home[1] - tip[1]];
        let n = d[0].hypot(d[1]);
        if n < need && tip[2] < object.height() + 0.01 {
            let u = if n > 1e-6 { [d[0] / n, d[1] / n] } else { [1.0, 0.0] };
            home = [
                (tip[0] + u[0] * need).clamp(region.min[0], region.max[0]),
                (tip[1] + u[1] * need).clamp(region.min[1], region.max[1]),
            ];
        }
    }
    let pose = [home[0], home[1], rng.uniform(-PI, PI)];
    let reply = call(&p.reset, SimReset { request_id: id, object_pose: pose }, "object reset", Duration::from_secs(30))?;
    if reply.accepted != 1 {
        return Err(format!("the simulator refused the object reset to {pose:?}"));
    }
    p.poses.settle.clear();
    p.poses.settled = None;
    p.poses.last_known = Some(pose);
    Ok(reply.tick * 1_000_000)
}

/// Moves tool `tool`'s tip from `from` out of the camera's view of the
/// object, at the approach height: to the first of `targets` where no other
/// tip of the hand stands on the object and a route around it exists (the
/// first one, straight, if none qualifies). `pose`: the object, if known.
#[allow(clippy::too_many_arguments)]
pub(crate) fn park(
    set: &mut RunningSet,
    p: &mut Ports,
    setup: &PokeSetup,
    tool: usize,
    pose: Option<[f64; 3]>,
    travel_speed: f64,
    targets: &[[f64; 2]],
    from: [f64; 3],
) -> Result<(), String> {
    let z = setup.approach_height;
    let (target, vias) = match pose {
        Some(q) => {
            let poly = setup.polygon_world(q);
            let need = setup.pusher_radius + setup.config.path_clearance;
            targets
                .iter()
                .filter(|c| setup.companion_clearance(**c, **c, &poly).is_none_or(|(dc, _)| dc >= need))
                .find_map(|c| setup.route(q, [from[0], from[1]], *c).ok().map(|v| (*c, v)))
                .unwrap_or((targets[0], Vec::new()))
        }
        None => (targets[0], Vec::new()),
    };
    let mut goal = PusherGoal {
        goal_id: p.controller.new_goal_id(),
        kind: GoalKind::Polyline.code(),
        tool: tool as u32,
        speed: travel_speed,
        axis: [0.0, 0.0, 1.0],
        ..PusherGoal::default()
    };
    if (from[0] - target[0]).hypot(from[1] - target[1]) < 0.01 && from[2] >= z - 0.005 {
        return Ok(()); // already parked
    }
    let mut pts = vec![[from[0], from[1], from[2].max(z)]];
    pts.extend(vias.iter().map(|v| [v[0], v[1], z]));
    pts.push([target[0], target[1], z]);
    for (k, q) in pts.iter().enumerate() {
        // The tip may stand a fraction of a millimetre outside the box (tracking error).
        for i in 0..3 {
            goal.points[k][i] = q[i].clamp(setup.reach_min[i], setup.reach_max[i]);
        }
    }
    goal.n_points = pts.len() as u32;
    p.controller.send_goal(&goal, Duration::from_secs(30)).map_err(|e| format!("park the pusher: {e}"))?;
    let wall = Instant::now();
    loop {
        keep_alive(set)?;
        p.poses.poll();
        if let Some(r) = p.controller.poll_goal(goal.goal_id, |_| {}) {
            return r.map(|_| ()).map_err(|e| format!("parking the pusher: {e}"));
        }
        if wall.elapsed() > Duration::from_secs(WALL_TIMEOUT_S) {
            return Err(format!("parking the pusher: not done within {WALL_TIMEOUT_S} s of wall time"));
        }
        p.pace()?;
    }
}

/// The tool in use, every tool's kinematics, and where to park.
pub(crate) struct Ctx<'a> {
    pub(crate) setups: &'a [PokeSetup],
    pub(crate) tool: usize,
    pub(crate) travel_speed: f64,
    pub(crate) parks: usize,
    /// Nominal kinematics of each tool (index = tool).
    chains: Vec<KinematicChain>,
    /// The robot description's park poses, if it has them.
    park: Option<Park>,
}

impl<'a> Ctx<'a> {
    /// A context for `desc` with `tool` in use.
    pub(crate) fn new(desc: &RobotDescription, setups: &'a [PokeSetup], tool: usize) -> Result<Ctx<'a>, String> {
        let chains = (0..desc.tools.len())
            .map(|t| KinematicChain::nominal(desc, t).map_err(|e| format!("tool {}: {e}", desc.tools[t].name)))
            .collect::<Result<_, _>>()?;
        Ok(Ctx { setups, tool, travel_speed: desc.control.travel_speed, parks: 0, chains, park: desc.park.clone() })
    }

    /// Where each tool's tip is now (nominal kinematics of the latest joint
    /// state); before any joint state, the tool in use's from the controller
    /// status and the others unknown.
    pub(crate) fn tips(&self, set: &mut RunningSet, p: &mut Ports) -> Result<Vec<Option<[f64; 3]>>, String> {
        if let Some(js) = p.pacer.gate.latest_state() {
            let q = poke_kinematics::joint_vector(&js);
            return Ok(self.chains.iter().map(|c| Some(c.tip(&q).position.into())).collect());
        }
        let mut out = vec![None; self.chains.len()];
        out[self.tool] = Some(pusher_position(set, p)?);
        Ok(out)
    }

    /// Where tool `tool`'s tip is now (the tool in use's if it is unknown).
    pub(crate) fn tip(&self, set: &mut RunningSet, p: &mut Ports, tool: usize) -> Result<[f64; 3], String> {
        match self.tips(set, p)?.get(tool).copied().flatten() {
            Some(t) => Ok(t),
            None => pusher_position(set, p),
        }
    }

    /// Where each tool's tip is now (x, y), where its approach starts; a
    /// tool whose tip is unknown (no joint state yet) gets the active one's.
    pub(crate) fn froms(&self, set: &mut RunningSet, p: &mut Ports) -> Result<Vec<[f64; 2]>, String> {
        let tips = self.tips(set, p)?;
        let active = match tips[self.tool] {
            Some(t) => t,
            None => pusher_position(set, p)?,
        };
        Ok(tips.into_iter().map(|t| t.map_or([active[0], active[1]], |t| [t[0], t[1]])).collect())
    }

    /// Parks around `pose` (else the object's last known pose).
    pub(crate) fn park(&mut self, set: &mut RunningSet, p: &mut Ports, pose: Option<[f64; 3]>) -> Result<(), String> {
        self.park_attempt(set, p, pose, 0)
    }

    /// Attempt `attempt` (0, 1, ...) at parking out of the camera's view:
    /// with the robot's park poses, the park tool at its points in turn;
    /// without, the tool in use at the robot-side corners of its reach box
    /// (the one farther from the object first, the other on odd attempts).
    pub(crate) fn park_attempt(&mut self, set: &mut RunningSet, p: &mut Ports, pose: Option<[f64; 3]>, attempt: usize) -> Result<(), String> {
        self.parks += 1;
        let pose = pose.or(p.poses.last_known);
        let (tool, targets) = match &self.park {
            Some(park) => {
                let n = park.points.len();
                (park.tool, (0..n).map(|k| park.points[(k + attempt) % n]).collect::<Vec<_>>())
            }
            None => {
                let setup = &self.setups[self.tool];
                let o = pose.map(|q| [q[0], q[1]]).unwrap_or(setup.home());
                let corners = [[setup.reach_min[0], setup.reach_max[1]], [setup.reach_min[0], setup.reach_min[1]]];
                let d = |c: [f64; 2]| (c[0] - o[0]).hypot(c[1] - o[1]);
                let first = usize::from((d(corners[0]) >= d(corners[1])) == (attempt % 2 == 1));
                (self.tool, vec![corners[first], corners[1 - first]])
            }
        };
        let from = self.tip(set, p, tool)?;
        park(set, p, &self.setups[tool], tool, pose, self.travel_speed, &targets, from)?;
        self.tool = tool;
        Ok(())
    }
}

/// How a sent poke ended.
pub(crate) enum Outcome {
    Done(PokeStatus),
    Aborted(PokeStatus),
}

/// Follows the poke's phases until it is done or aborted, reading poses on the way.
pub(crate) fn follow(set: &mut RunningSet, p: &mut Ports, poke_id: u64) -> Result<Outcome, String> {
    follow_watching(set, p, poke_id, |_| false).map(|(outcome, _)| outcome)
}

/// [`follow`], showing `watch` every valid pose perceived during the push:
/// when it says so, the push is ended there (a `PokeCut`). Also returns
/// whether a cut was delivered.
///
/// Paced, the watch sees each frame's pose at the tick perception's result
/// is delivered (one frame period after its exposure), and the controller
/// takes a cut on the next tick: the reaction is the same in every run.
pub(crate) fn follow_watching(
    set: &mut RunningSet,
    p: &mut Ports,
    poke_id: u64,
    mut watch: impl FnMut(&PoseSample) -> bool,
) -> Result<(Outcome, bool), String> {
    let wall = Instant::now();
    let mut pushing_since: Option<u64> = None;
    let mut cut = false;
    loop {
        keep_alive(set)?;
        let seen = p.poses.samples.len();
        p.poses.poll();
        if let Some(t0) = pushing_since {
            if !cut && p.poses.samples[seen..].iter().any(|s| s.valid && s.t_ns >= t0 && watch(s)) {
                cut = matches!(p.cut.send_copy(PokeCut { poke_id }), Ok(n) if n > 0);
            }
        }
        while let Ok(Some(s)) = p.poke_status.receive() {
            let s = *s.payload();
            if s.poke_id != poke_id {
                continue;
            }
            match PokePhase::from_code(s.phase) {
                Some(PokePhase::Push) => pushing_since = Some(s.push_start_ns),
                Some(PokePhase::Retract) => pushing_since = None,
                Some(PokePhase::Done) => return Ok((Outcome::Done(s), cut)),
                Some(PokePhase::Aborted) => return Ok((Outcome::Aborted(s), cut)),
                _ => {}
            }
        }
        if wall.elapsed() > Duration::from_secs(WALL_TIMEOUT_S) {
            return Err(format!("poke {poke_id} not done within {WALL_TIMEOUT_S} s of wall time"));
        }
        p.pace()?;
    }
}

/// Waits for the settled pose after the push and measures the response.
pub(crate) fn measure(
    set: &mut RunningSet,
    p: &mut Ports,
    c: &mut Ctx,
    status: &PokeStatus,
    status_pose: [f64; 3],
    travel: f64,
    cfg: &MeasureConfig,
) -> Result<Result<PokeMeasurement, MeasureError>, String> {
    let wall = Instant::now();
    let mut deadline = status.push_end_ns.max(p.robot_now_ns()) + AFTER_TIMEOUT_NS;
    let mut park_at = p.robot_now_ns() + PARK_AFTER_NS;
    let mut parks = 0;
    let mut fresh = true;
    loop {
        if parks < 2 && p.robot_now_ns() > park_at {
            let latest = p.poses.samples.iter().rev().find(|s| s.valid).map(|s| s.pose).unwrap_or(status_pose);
            c.park_attempt(set, p, Some(latest), parks)?;
            parks += 1;
            park_at = p.robot_now_ns() + PARK_AFTER_NS;
            deadline = p.robot_now_ns() + AFTER_TIMEOUT_NS;
        }
        if fresh {
            let m = PokeMeasurement::from_samples(&p.poses.samples, status.push_start_ns, status.push_end_ns, travel, cfg);
            match m {
                Err(MeasureError::NotSettledAfter { .. }) if p.robot_now_ns() < deadline => {}
                other => return Ok(other),
            }
        }
        keep_alive(set)?;
        fresh = p.poses.poll();
        if !fresh && p.robot_now_ns() >= deadline {
            fresh = true;
        }
        if wall.elapsed() > Duration::from_secs(WALL_TIMEOUT_S) {
            return Err(format!("robot time did not advance {} s past the push end within {WALL_TIMEOUT_S} s of wall time", AFTER_TIMEOUT_NS / 1_000_000_000));
        }
        p.pace()?;
    }
}

pub(crate) fn flag_names(flags: u32) -> String {
    let names = [
        (quality::VALID, "VALID"),
        (quality::MARKER_LOST, "MARKER_LOST"),
        (quality::NO_CONTACT, "NO_CONTACT"),
        (quality::OUT_OF_REACH, "OUT_OF_REACH"),
        (quality::ABORTED, "ABORTED"),
    ];
    let v: Vec<&str> = names.iter().filter(|(b, _)| flags & b != 0).map(|(_, n)| *n).collect();
    if v.is_empty() { "-".into() } else { v.join("|") }
}

/// Sends the poke `g` with `tool` at `speed` as request `poke_id`.
pub(crate) fn send_poke(p: &mut Ports, g: &PokeGeometry, tool: usize, speed: f64, poke_id: u64) -> Result<PokeReply, String> {
    let mut req = PokeRequest {
        poke_id,
        tool: tool as u32,
        start: g.start,
        direction: g.direction,
        push_length: g.push_length,
        speed,
        push_height: g.push_height,
        approach_height: g.approach_height,
        n_via: g.via.len() as u32,
        ..PokeRequest::default()
    };
    for (k, v) in g.via.iter().enumerate() {
        req.via[k] = *v;
    }
    p.poses.trim_before(p.poses.latest_t_ns.saturating_sub(2_000_000_000));
    call(&p.poke, req, "poke request", Duration::from_secs(30))
}
