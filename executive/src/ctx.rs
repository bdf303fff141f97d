//! The tool in use, every tool's kinematics, and parking the pusher out of
//! the camera's view.

use crate::running_set::{RunningSet, SetError};
use crate::session::{Session, WALL_TIMEOUT_S};
use poke_planning::PokeSetup;
use poke_contract::*;
use poke_description::{Park, RobotDescription};
use poke_kinematics::KinematicChain;
use poke_runtime::client::ClientError;
use std::time::{Duration, Instant};

/// Realtime: times a goal aborted by stale hardware state (a moment the
/// hardware's joint states did not come, `controller_faults::STALE_STATE`)
/// is sent again before the abort counts.
pub const MAX_STALE_RETRIES: usize = 5;

/// Why a context could not be made.
#[derive(Debug, thiserror::Error)]
#[error("tool {tool}: {reason}")]
pub struct CtxError {
    /// The tool's name.
    pub tool: String,
    /// Why its kinematics could not be built.
    pub reason: String,
}

/// The tool in use, every tool's kinematics, and where to park.
pub struct Ctx<'a> {
    /// One setup per tool.
    pub setups: &'a [PokeSetup],
    /// The tool in use.
    pub tool: usize,
    /// Speed of moves between pokes, m/s.
    pub travel_speed: f64,
    /// Times the pusher was parked.
    pub parks: usize,
    /// Nominal kinematics of each tool (index = tool).
    chains: Vec<KinematicChain>,
    /// The robot description's park poses, if it has them.
    park: Option<Park>,
}

impl<'a> Ctx<'a> {
    /// A context for `desc` with `tool` in use.
    pub fn new(desc: &RobotDescription, setups: &'a [PokeSetup], tool: usize) -> Result<Ctx<'a>, CtxError> {
        let chains = (0..desc.tools.len())
            .map(|t| KinematicChain::nominal(desc, t).map_err(|e| CtxError { tool: desc.tools[t].name.clone(), reason: e.to_string() }))
            .collect::<Result<_, _>>()?;
        Ok(Ctx { setups, tool, travel_speed: desc.control.travel_speed, parks: 0, chains, park: desc.park.clone() })
    }

    /// Where each tool's tip is now (nominal kinematics of the latest joint
    /// state); before any joint state, the tool in use's from the controller
    /// status and the others unknown.
    pub fn tips<S: RunningSet>(&self, s: &mut Session<S>) -> Result<Vec<Option<[f64; 3]>>, SetError> {
        if let Some(js) = s.set.latest_state() {
            let q = poke_kinematics::joint_vector(&js);
            return Ok(self.chains.iter().map(|c| Some(c.tip(&q).position.into())).collect());
        }
        let mut out = vec![None; self.chains.len()];
        out[self.tool] = Some(s.pusher_position()?);
        Ok(out)
    }

    /// Where tool `tool`'s tip is now (the tool in use's if it is unknown).
    pub fn tip<S: RunningSet>(&self, s: &mut Session<S>, tool: usize) -> Result<[f64; 3], SetError> {
        match self.tips(s)?.get(tool).copied().flatten() {
            Some(t) => Ok(t),
            None => s.pusher_position(),
        }
    }

    /// Where each tool's tip is now (x, y), where its approach starts; a
    /// tool whose tip is unknown (no joint state yet) gets the active one's.
    pub fn froms<S: RunningSet>(&self, s: &mut Session<S>) -> Result<Vec<[f64; 2]>, SetError> {
        let tips = self.tips(s)?;
        let active = match tips[self.tool] {
            Some(t) => t,
            None => s.pusher_position()?,
        };
        Ok(tips.into_iter().map(|t| t.map_or([active[0], active[1]], |t| [t[0], t[1]])).collect())
    }

    /// Parks around `pose` (else the object's last known pose).
    pub fn park<S: RunningSet>(&mut self, s: &mut Session<S>, pose: Option<[f64; 3]>) -> Result<(), SetError> {
        self.park_attempt(s, pose, 0)
    }

    /// Attempt `attempt` (0, 1, ...) at parking out of the camera's view:
    /// with the robot's park poses, the park tool at its points in turn;
    /// without, the tool in use at the robot-side corners of its reach box
    /// (the one farther from the object first, the other on odd attempts).
    pub fn park_attempt<S: RunningSet>(&mut self, s: &mut Session<S>, pose: Option<[f64; 3]>, attempt: usize) -> Result<(), SetError> {
        self.parks += 1;
        let pose = pose.or(s.poses.last_known);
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
        let from = self.tip(s, tool)?;
        park(s, &self.setups[tool], tool, pose, self.travel_speed, &targets, from)?;
        self.tool = tool;
        Ok(())
    }
}

/// Moves tool `tool`'s tip from `from` out of the camera's view of the
/// object, at the approach height: to the first of `targets` where no other
/// tip of the hand stands on the object and a route around it exists (the
/// first one, straight, if none qualifies). `pose`: the object, if known.
fn park<S: RunningSet>(
    s: &mut Session<S>,
    setup: &PokeSetup,
    tool: usize,
    pose: Option<[f64; 3]>,
    travel_speed: f64,
    targets: &[[f64; 2]],
    from: [f64; 3],
) -> Result<(), SetError> {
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
        goal_id: s.set.new_goal_id(),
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
    s.set.send_goal(&goal).map_err(|source| SetError::Client { what: "park the pusher", source })?;
    let wall = Instant::now();
    let mut attempt = 0;
    loop {
        s.set.check()?;
        s.poll_poses();
        if let Some(r) = s.set.poll_goal(goal.goal_id) {
            match r {
                // Realtime: a park aborted by a moment of stale hardware
                // state is sent again (from where the tip now is).
                Err(ClientError::Aborted { faults, .. })
                    if s.pacer.is_realtime() && faults & controller_faults::STALE_STATE != 0 && attempt < MAX_STALE_RETRIES =>
                {
                    attempt += 1;
                    goal.goal_id = s.set.new_goal_id();
                    let tip = s.pusher_position()?;
                    for i in 0..3 {
                        goal.points[0][i] = [tip[0], tip[1], tip[2].max(z)][i].clamp(setup.reach_min[i], setup.reach_max[i]);
                    }
                    s.set.send_goal(&goal).map_err(|source| SetError::Client { what: "park the pusher", source })?;
                    continue;
                }
                r => return r.map_err(|source| SetError::Client { what: "parking the pusher", source }),
            }
        }
        if wall.elapsed() > Duration::from_secs(WALL_TIMEOUT_S) {
            return Err(SetError::WallTimeout { what: "parking the pusher: not done".into(), seconds: WALL_TIMEOUT_S });
        }
        s.pace()?;
    }
}
