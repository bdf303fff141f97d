//! The simulated hardware as the process sees it: servos + encoders, the
//! command checker, the "true" arm kinematics, the table physics and the
//! camera, stepped together one 1 ms tick at a time.

use nalgebra::Vector3;
use poke_contract::*;
use poke_description::{ObjectDescription, RobotDescription};
use poke_kinematics::{JointVector, KinematicChain};
use sim_robot::arm_scene::DemonstratorView;
use poke_hardware::{CommandGate, CommandLimits, CommandOutcome, CommandRejection, CommandValidator, CommandWatchdog, TimingMode};
use sim_robot::demonstrator::{DemonstratorSchedule, DemonstratorScript, STICK_TIP_Z};
use sim_robot::servo::{JointServoParams, ServoArray};
use sim_robot::world::{PusherGeometry, SimConfig, TableWorld};
use anyhow::Context as _;
use std::path::PathBuf;

/// Files and switches the hardware is built from.
pub struct HardwareConfig {
    pub robot: PathBuf,
    pub object: PathBuf,
    pub sim: PathBuf,
    pub camera: Option<PathBuf>,
    /// The table's reference marks (config/table.toml).
    pub table: PathBuf,
    pub kinematic_error: bool,
    pub seed: u64,
    pub lockstep: bool,
    pub object_pose: Option<[f64; 3]>,
    /// A scripted external pusher (`--demonstrator FILE`).
    pub demonstrator: Option<PathBuf>,
}

/// The scripted external pusher: its stroke schedule, pusher index in the
/// world and current position.
struct Demonstrator {
    schedule: DemonstratorSchedule,
    index: usize,
    view: DemonstratorView,
    xy: Option<[f64; 2]>,
}

/// Rate limit of the command messages, per kind (each rejection reason, and
/// clamping): the first [`RejectionLog::FIRST`] of a kind, then every
/// [`RejectionLog::EVERY`]th, so that a new kind is always named.
#[derive(Default)]
struct RejectionLog {
    /// Count per rejection kind (its discriminant), in order of appearance.
    kinds: heapless::Vec<(std::mem::Discriminant<CommandRejection>, u64), 16>,
    clamped: u64,
}

impl RejectionLog {
    const FIRST: u64 = 5;
    const EVERY: u64 = 1000;

    fn pass(count: u64) -> bool {
        count <= Self::FIRST || count % Self::EVERY == 0
    }

    /// Counts `r`; its count of that kind if it is to be logged.
    fn rejection(&mut self, r: &CommandRejection) -> Option<u64> {
        let d = std::mem::discriminant(r);
        let count = match self.kinds.iter_mut().find(|(k, _)| *k == d) {
            Some((_, n)) => {
                *n += 1;
                *n
            }
            None => {
                let _ = self.kinds.push((d, 1));
                1
            }
        };
        Self::pass(count).then_some(count)
    }

    /// Counts a clamped command; its count if it is to be logged.
    fn clamp(&mut self) -> Option<u64> {
        self.clamped += 1;
        Self::pass(self.clamped).then_some(self.clamped)
    }
}

pub struct Hardware {
    desc: RobotDescription,
    object: ObjectDescription,
    servos: ServoArray,
    /// Validation and the watchdog: what the servos follow each tick.
    gate: CommandGate,
    /// The simulator's "true" arm (with the deliberate model error), one chain per tool.
    true_chains: Vec<KinematicChain>,
    world: TableWorld,
    log: RejectionLog,
    camera: Option<crate::Camera>,
    frame_period_ticks: u64,
    table_size: [f64; 2],
    table_marks: sim_robot::camera::TableMarks,
    demonstrator: Option<Demonstrator>,
}

impl Hardware {
    pub fn new(config: &HardwareConfig) -> anyhow::Result<Self> {
        let mut desc = RobotDescription::load(&config.robot)?;
        if !config.kinematic_error {
            desc.sim_error.enabled = false;
        }
        let object = ObjectDescription::load(&config.object)?;
        let sim = SimConfig::load(&config.sim)?;
        let pulses_per_rad = desc.servo.pulses_per_degree * 180.0 / core::f64::consts::PI;
        let joints: Vec<JointServoParams> = desc
            .joints
            .iter()
            .map(|j| JointServoParams {
                min: j.min,
                max: j.max,
                max_velocity: j.max_velocity,
                max_acceleration: j.max_acceleration,
                time_constant_s: desc.servo.time_constant,
                pulses_per_rad,
            })
            .collect();
        let initial: Vec<f64> = desc.control.ready.clone();
        let servos = ServoArray::new(&joints, &sim.servo, &initial)
            .with_context(|| format!("servos of {} with {}", config.robot.display(), config.sim.display()))?;
        let limits = CommandLimits::from_description(&desc)
            .with_context(|| format!("{}: joint limits", config.robot.display()))?;
        // Command age and the watchdog are the contract's rules.
        let validator = CommandValidator::new(limits, TimingMode::new(config.lockstep));
        let watchdog = CommandWatchdog::contract();
        let mut true_chains = Vec::new();
        let mut pushers = Vec::new();
        for (i, tool) in desc.tools.iter().enumerate() {
            let chain = if desc.sim_error.enabled {
                KinematicChain::perturbed(&desc, i)
            } else {
                KinematicChain::nominal(&desc, i)
            }
            .with_context(|| format!("{}: tool[{i}] kinematic chain", config.robot.display()))?;
            true_chains.push(chain);
            pushers.push(PusherGeometry { radius: tool.radius, length: tool.length });
        }
        let pose = match config.object_pose {
            Some(p) => p,
            None => {
                // Default: the centre of the first tool's reachable box, heading 0.
                let t = &desc.tools[0];
                [(t.reach_min[0] + t.reach_max[0]) * 0.5, (t.reach_min[1] + t.reach_max[1]) * 0.5, 0.0]
            }
        };
        let demonstrator = match &config.demonstrator {
            Some(path) => {
                let script = DemonstratorScript::load(path)?;
                script.check_on_table(sim.table.size).with_context(|| format!("{}", path.display()))?;
                let index = pushers.len();
                pushers.push(PusherGeometry { radius: script.stick_radius, length: script.marker_height - STICK_TIP_Z });
                Some(Demonstrator {
                    schedule: DemonstratorSchedule::new(&script),
                    index,
                    view: DemonstratorView {
                        xy: [0.0; 2],
                        tip_z: STICK_TIP_Z,
                        stick_radius: script.stick_radius,
                        marker_height: script.marker_height,
                        marker_radius: script.marker_radius,
                        marker_rgb: script.marker_rgb,
                    },
                    xy: None,
                })
            }
            None => None,
        };
        let world = TableWorld::new(&sim.table, &object, &pushers, pose)
            .with_context(|| format!("object {} on the table of {}", config.object.display(), config.sim.display()))?;
        let table_size = sim.table.size;
        let camera = match &config.camera {
            Some(path) => Some(crate::Camera::load(path, config.seed, config.lockstep)?),
            None => None,
        };
        let frame_period_ticks = camera.as_ref().map(|c| c.period_ticks()).unwrap_or(0);
        // The table's marks, for the camera to draw (not needed without it).
        let mut table_marks = sim_robot::camera::TableMarks::default();
        if camera.is_some() {
            let table = poke_description::TableDescription::load(&config.table)?;
            table_marks = sim_robot::camera::TableMarks {
                n: table.marks.len().min(sim_robot::camera::MAX_TABLE_MARKS),
                radius: table.marker_radius,
                rgb: table.marker_rgb,
                ..Default::default()
            };
            for (slot, m) in table_marks.xy.iter_mut().zip(&table.marks) {
                *slot = *m;
            }
        }
        let mut hw = Hardware {
            desc,
            object,
            servos,
            gate: CommandGate::new(validator, watchdog),
            true_chains,
            world,
            log: RejectionLog::default(),
            camera,
            frame_period_ticks,
            table_size,
            table_marks,
            demonstrator,
        };
        hw.place_pushers()?;
        Ok(hw)
    }

    pub fn robot_name(&self) -> &str {
        &self.desc.name
    }
    pub fn object_name(&self) -> &str {
        self.object.name()
    }
    pub fn n_joints(&self) -> usize {
        self.desc.joints.len()
    }

    fn true_q(&self) -> JointVector {
        let q = self.servos.true_positions();
        let mut v = JointVector::zeros();
        for i in 0..self.n_joints() {
            v[i] = q[i];
        }
        v
    }

    fn place_pushers(&mut self) -> Result<(), sim_robot::world::WorldError> {
        let q = self.true_q();
        let mut poses: heapless::Vec<([f64; 3], [f64; 3]), 5> = heapless::Vec::new();
        for chain in self.true_chains.iter().take(4) {
            let tip = chain.tip(&q);
            let _ = poses.push((
                [tip.position.x, tip.position.y, tip.position.z],
                [tip.axis.x, tip.axis.y, tip.axis.z],
            ));
        }
        if let Some(d) = &self.demonstrator {
            let _ = poses.push(match d.xy {
                Some([x, y]) => ([x, y, STICK_TIP_Z], [0.0, 0.0, 1.0]),
                None => TableWorld::parked_pusher(d.index),
            });
        }
        self.world.set_pushers(&poses)
    }

    /// Checks and applies the command for `tick` (None: no command arrived).
    pub fn apply_command(&mut self, cmd: Option<&JointCommand>, tick: u64) -> CommandOutcome {
        let outcome = self.gate.apply(cmd, tick);
        if let Some(rejection) = &outcome.rejection {
            if let Some(n) = self.log.rejection(rejection) {
                log_rejection(tick, rejection, n, self.gate.rejected_total());
            }
        }
        if outcome.clamped {
            if let Some(n) = self.log.clamp() {
                eprintln!("sim_robot: tick {tick}: command clamped to the joint velocity limits ({n} clamped so far{})", later(n));
            }
        }
        outcome
    }

    /// Advances servos and physics by one tick.
    pub fn step(&mut self) {
        self.servos.step(self.gate.active(), 1e-3);
        // The demonstrator's stick where its script puts it at the end of this step.
        let t_end = (self.world.steps() + 1) as f64 * self.world.params().dt;
        if let Some(d) = &mut self.demonstrator {
            d.xy = d.schedule.stick_at(t_end);
        }
        if let Err(e) = self.place_pushers() {
            eprintln!("sim_robot: pusher placement failed: {e}");
        }
        self.world.step();
    }

    pub fn reset_object(&mut self, pose: [f64; 3]) -> Result<(), sim_robot::world::WorldError> {
        self.world.reset_object(pose)
    }

    pub fn joint_state(&self) -> JointState {
        let n = self.n_joints();
        let enc = self.servos.encoder_positions();
        let vel = self.servos.velocities();
        let mut s = JointState { n_joints: n as u32, rejected_commands: self.gate.rejected_total(), ..Default::default() };
        s.position[..n].copy_from_slice(&enc[..n]);
        s.velocity[..n].copy_from_slice(&vel[..n]);
        s.flags = self.gate.flags() | if self.servos.at_limit_mask() != 0 { joint_flags::AT_LIMIT } else { 0 };
        s
    }

    pub fn ground_truth(&self) -> GroundTruth {
        let q = self.true_q();
        let tip: Vector3<f64> = self.true_chains[0].tip(&q).position;
        GroundTruth {
            object_pose: self.world.object_pose(),
            object_velocity: self.world.object_velocity(),
            object_z: self.world.object_z(),
            pusher: [tip.x, tip.y, tip.z],
            // The robot's pushers only (not the demonstrator's stick).
            in_contact: (0..self.true_chains.len()).any(|i| self.world.pusher_in_contact(i)) as u32,
            resets: self.world.resets() as u32,
            ..Default::default()
        }
    }

    /// A one-line description of the demonstrator's script, for the log.
    pub fn demonstrator_summary(&self) -> String {
        match &self.demonstrator {
            Some(d) => format!(
                "strokes end at {:.2} s, stick radius {} m, marker {:?} at {} m",
                d.schedule.end_s(),
                d.view.stick_radius,
                d.view.marker_rgb,
                d.view.marker_height
            ),
            None => "none".into(),
        }
    }

    pub fn frame_period_ticks(&self) -> u64 {
        self.frame_period_ticks
    }

    /// Hands the camera (if any) to its own thread.
    pub fn take_camera(&mut self) -> Option<crate::frames::CameraThread> {
        self.camera.take().map(|camera| crate::frames::CameraThread {
            camera,
            table_size: self.table_size,
            object: self.object.clone(),
            chains: self.true_chains.clone(),
            tools: self.desc.tools.clone(),
            table_marks: self.table_marks,
            demonstrator: self.demonstrator.as_ref().map(|d| d.view),
        })
    }

    /// The camera's view of this tick.
    pub fn camera_snapshot(&self, tick: u64, t_ns: u64) -> crate::frames::CameraSnapshot {
        crate::frames::CameraSnapshot {
            tick,
            t_ns,
            q: self.true_q(),
            object_pose: self.world.object_pose(),
            object_z: self.world.object_z(),
            demonstrator: self.demonstrator.as_ref().and_then(|d| d.xy),
        }
    }
}

fn log_rejection(tick: u64, rejection: &CommandRejection, of_kind: u64, total: u64) {
    eprintln!("sim_robot: tick {tick}: command rejected: {rejection} ({of_kind} of this kind, {total} rejected so far{})", later(of_kind));
}

/// The note on the last message of a kind before the rate limit.
fn later(count: u64) -> &'static str {
    if count == RejectionLog::FIRST { "; from now on every 1000th of this kind" } else { "" }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_new_kind_of_rejection_is_logged_after_many_of_another() {
        let mut log = RejectionLog::default();
        let nan = CommandRejection::NotFinite { joint: 0, value: f64::NAN };
        let logged = (0..2000).filter(|_| log.rejection(&nan).is_some()).count();
        assert_eq!(logged, 5 + 2, "the first 5, then the 1000th and the 2000th");
        assert_eq!(log.rejection(&CommandRejection::UnknownMode { code: 7 }), Some(1));
        assert_eq!(log.rejection(&nan), None);
        assert_eq!(log.clamp(), Some(1), "clamps are counted apart");
    }
}
