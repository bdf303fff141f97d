//! `poke run`: start the set and move the pusher along a commanded path.

use crate::set::{finish, RunningSet, SetOptions};
use nalgebra::Vector3;
use poke_executive::StepControl as _;
use poke_runtime::client::{ClientError, ControllerClient};
use anyhow::Context as _;
use poke_runtime::process;
use std::path::PathBuf;
use poke_contract::*;
use poke_description::RobotDescription;
use std::time::{Duration, Instant};

/// `poke run`: start the process set and move the pusher along a commanded path.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// Simulated time, one tick per controller command, as fast as the CPUs allow (the default)
    #[arg(long, conflicts_with = "realtime")]
    lockstep: bool,
    /// Wall-clock 1 kHz
    #[arg(long)]
    realtime: bool,
    /// hoap3 or pa10, or a robot description file
    #[arg(long, value_name = "NAME", default_value = "hoap3")]
    robot: String,
    /// Object on the table
    #[arg(long, value_name = "NAME", default_value = "square")]
    object: String,
    /// Stop after S seconds of robot time (0 = until Ctrl-C)
    #[arg(long, value_name = "S", default_value_t = 10.0, value_parser = crate::cli::seconds)]
    duration: f64,
    /// iceoryx2 domain
    #[arg(long, value_name = "NAME", default_value = "default", value_parser = crate::cli::domain)]
    domain: Domain,
    /// Pusher speed along the path, m/s, in (0, 0.5]
    #[arg(long, value_name = "V", default_value_t = 0.05, value_parser = crate::cli::speed)]
    speed: f64,
    /// Write the run's summary (lockstep speed, tracking) as JSON
    #[arg(long, value_name = "FILE")]
    json: Option<String>,
    /// Realtime: rt_control writes its wake-up latency histogram summary (JSON) to FILE
    #[arg(long, value_name = "FILE", requires = "realtime")]
    latency: Option<PathBuf>,
    /// Do not render camera frames
    #[arg(long)]
    no_camera: bool,
    /// Directory with robots/ objects/ config/
    #[arg(long, value_name = "DIR")]
    data: Option<String>,
    #[command(flatten)]
    record: crate::cli::RecordFlags,
    /// Start CMD in sim_robot's place (a bridge to the robot; realtime): split at whitespace, no shell; `{domain}` in it becomes the domain's name
    #[arg(long, value_name = "CMD")]
    hardware: Option<String>,
    /// Camera calibration perception maps with (from `poke calibrate`), for executives that attach to this set
    #[arg(long, value_name = "FILE")]
    calibration: Option<PathBuf>,
    /// Command no path: keep the set running for executives that attach to it (`--attach DOMAIN`), until --duration or Ctrl-C
    #[arg(long)]
    idle: bool,
}

pub(crate) struct RunOptions {
    pub(crate) set: SetOptions,
    pub(crate) duration_s: f64,
    pub(crate) speed: f64,
    pub(crate) json: Option<String>,
    pub(crate) idle: bool,
}

fn options(a: RunArgs) -> RunOptions {
    let mut set = SetOptions::new(a.domain);
    set.lockstep = !a.realtime && a.hardware.is_none();
    set.hardware = a.hardware;
    if let Some(c) = a.calibration {
        set.perception_args = vec!["--calibration".into(), c.display().to_string()];
    }
    set.robot = a.robot;
    set.object = a.object;
    set.data = a.data;
    set.camera = !a.no_camera;
    set.latency_report = a.latency;
    set.record = a.record.recording();
    RunOptions { set, duration_s: a.duration, speed: a.speed, json: a.json, idle: a.idle }
}

/// Loads the robot description named like the processes do.
pub fn load_robot(set: &SetOptions) -> anyhow::Result<RobotDescription> {
    let data = process::data_root(set.data.clone());
    let path = process::data_file(&data, "robots", &set.robot);
    Ok(RobotDescription::load(&path)?)
}

/// The path `poke run` commands: a rectangle at pushing height inside the
/// first tool's reachable box, traversed counter-clockwise.
pub fn demo_path(desc: &RobotDescription) -> Vec<Vector3<f64>> {
    let tool = &desc.tools[0];
    let lo = Vector3::from(tool.reach_min);
    let hi = Vector3::from(tool.reach_max);
    let z = desc.control.pushing_height;
    let c = (lo + hi) * 0.5;
    let hx = ((hi.x - lo.x) * 0.35).min(0.05);
    let hy = ((hi.y - lo.y) * 0.35).min(0.05);
    vec![
        Vector3::new(c.x - hx, c.y - hy, z),
        Vector3::new(c.x + hx, c.y - hy, z),
        Vector3::new(c.x + hx, c.y + hy, z),
        Vector3::new(c.x - hx, c.y + hy, z),
        Vector3::new(c.x - hx, c.y - hy, z),
    ]
}

pub fn main(args: RunArgs) -> anyhow::Result<()> {
    let opts = options(args);
    let desc = load_robot(&opts.set)?;
    let path = demo_path(&desc);

    let wall_start = Instant::now();
    let mut set = RunningSet::start(&opts.set, Duration::from_secs(30))?;
    println!(
        "poke: {} processes ready in {:.2} s (domain {}, {} mode, robot {})",
        set.kinds.len(),
        wall_start.elapsed().as_secs_f64(),
        set.domain,
        if opts.set.lockstep { "lockstep" } else { "realtime" },
        desc.name
    );
    if opts.idle {
        println!("poke: idle: executives attach with --attach {} (Ctrl-C stops the set)", set.domain);
    }
    let result = drive(&mut set, &opts, &path);
    let report = set.shutdown();
    let report = finish(set, report);
    for (name, how) in &report.exits {
        println!("poke: {name} {how}");
    }
    if report.leftovers.is_empty() {
        println!("poke: stopped; no shared-memory leftovers in domain {}", opts.set.domain);
    } else {
        println!("poke: stopped; leftovers of domain {}:", opts.set.domain);
        for l in &report.leftovers {
            println!("  {}", l.display());
        }
    }
    let summary = result?;
    println!("{}", summary.text());
    if let Some(f) = &opts.json {
        std::fs::write(f, serde_json::to_string(&SummaryJson::new(&summary))? + "\n").with_context(|| format!("cannot write {f}"))?;
    }
    Ok(())
}

pub(crate) struct Summary {
    lockstep: bool,
    robot_s: f64,
    wall_s: f64,
    goals_done: u64,
    rms_error_m: f64,
    max_error_m: f64,
    max_axis_error_rad: f64,
    commands_rejected: u64,
}

impl Summary {
    fn ratio(&self) -> f64 {
        if self.wall_s > 0.0 { self.robot_s / self.wall_s } else { 0.0 }
    }
    fn text(&self) -> String {
        format!(
            "poke: {:.2} s of robot time in {:.2} s wall ({:.2} simulated s per wall s, {}); {} path segments done; tracking error (nominal model) RMS {:.3} mm, max {:.3} mm; axis error max {:.2} deg; {} commands rejected by the hardware",
            self.robot_s,
            self.wall_s,
            self.ratio(),
            if self.lockstep { "lockstep" } else { "realtime" },
            self.goals_done,
            self.rms_error_m * 1e3,
            self.max_error_m * 1e3,
            self.max_axis_error_rad.to_degrees(),
            self.commands_rejected
        )
    }
}

/// The JSON summary of `poke run --json` (one line).
#[derive(serde::Serialize)]
struct SummaryJson {
    bench: &'static str,
    mode: &'static str,
    robot_s: f64,
    wall_s: f64,
    sim_s_per_wall_s: f64,
    goals_done: u64,
    rms_tracking_error_m: f64,
    max_tracking_error_m: f64,
    max_axis_error_rad: f64,
    commands_rejected: u64,
}

impl SummaryJson {
    fn new(s: &Summary) -> Self {
        SummaryJson {
            bench: "poke_run",
            mode: if s.lockstep { "lockstep" } else { "realtime" },
            robot_s: s.robot_s,
            wall_s: s.wall_s,
            sim_s_per_wall_s: s.ratio(),
            goals_done: s.goals_done,
            rms_tracking_error_m: s.rms_error_m,
            max_tracking_error_m: s.max_error_m,
            max_axis_error_rad: s.max_axis_error_rad,
            commands_rejected: s.commands_rejected,
        }
    }
}

pub(crate) fn drive(set: &mut RunningSet, opts: &RunOptions, path: &[Vector3<f64>]) -> anyhow::Result<Summary> {
    let mut client = ControllerClient::new(&set.node)?;
    // Robot time from the joint-state stream (tick × 1 ms, both modes). In
    // lockstep the run ends exactly at --duration: a step permit parks the
    // simulator there.
    // Realtime: the hardware's clock, no step permits.
    let mut gate = crate::ipc_set::Clock::open(&set.node, set.realtime)?;
    let start_tick = gate.latest_state().map(|s| s.tick).unwrap_or(0);
    let end_tick = start_tick + (opts.duration_s * 1000.0).round() as u64;
    let bounded = opts.duration_s > 0.0;
    if opts.set.lockstep && bounded {
        gate.hold_at(end_tick);
    }
    let wall_start = Instant::now();
    let mut last_print = Instant::now();
    let mut segment = 0usize;
    let mut active_goal: Option<u64> = None;
    let mut goals_done = 0u64;
    let (mut sum_sq, mut samples, mut max_err, mut max_axis) = (0.0f64, 0u64, 0.0f64, 0.0f64);
    let mut last_status: Option<ControllerStatus> = None;
    let mut tick = start_tick;
    loop {
        set.check()?;
        set.monitor.poll();
        if process::termination_requested() {
            println!("poke: interrupted; stopping the set");
            break;
        }
        if let Some(s) = gate.latest_state() {
            tick = s.tick;
        }
        if bounded && tick >= end_tick {
            break;
        }
        // Command the next segment of the path when the last one is done.
        if active_goal.is_none() && !opts.idle {
            let to = path[segment % (path.len() - 1) + 1];
            let mut goal = PusherGoal {
                goal_id: client.new_goal_id(),
                kind: GoalKind::Polyline.code(),
                n_points: 1,
                speed: opts.speed,
                ..PusherGoal::default()
            };
            goal.points[0] = [to.x, to.y, to.z];
            match client.send_goal(&goal, Duration::from_secs(5)) {
                Ok(_) => {}
                // A stop signal during the wait for the reply: stop as above.
                Err(ClientError::Terminated) => {
                    println!("poke: interrupted; stopping the set");
                    break;
                }
                // A dead child explains a missing reply best: name it.
                Err(e) => {
                    set.check()?;
                    return Err(e).context("pusher goal");
                }
            }
            active_goal = Some(goal.goal_id);
        }
        client.poll_status(|s| {
            if Some(s.goal_id) == active_goal && s.goal_state == GoalState::Active.code() {
                sum_sq += s.position_error * s.position_error;
                samples += 1;
                max_err = max_err.max(s.position_error);
                max_axis = max_axis.max(s.axis_error);
            }
            if Some(s.goal_id) == active_goal && s.goal_state == GoalState::Done.code() {
                active_goal = None;
                goals_done += 1;
                segment += 1;
            }
            if Some(s.goal_id) == active_goal && s.goal_state == GoalState::Aborted.code() {
                active_goal = None;
                segment += 1;
            }
            last_status = Some(*s);
        });
        let robot_s = (tick - start_tick) as f64 * 1e-3;
        if last_print.elapsed() >= Duration::from_secs(1) {
            last_print = Instant::now();
            print_status(set, &last_status, robot_s, wall_start.elapsed().as_secs_f64());
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let wall_s = wall_start.elapsed().as_secs_f64();
    if let Some(s) = gate.latest_state() {
        tick = s.tick;
    }
    Ok(Summary {
        lockstep: opts.set.lockstep,
        robot_s: (tick - start_tick) as f64 * 1e-3,
        wall_s,
        goals_done,
        rms_error_m: if samples > 0 { (sum_sq / samples as f64).sqrt() } else { 0.0 },
        max_error_m: max_err,
        max_axis_error_rad: max_axis,
        commands_rejected: set.monitor.counter(ProcessKind::Hardware, 2),
    })
}

fn print_status(set: &RunningSet, status: &Option<ControllerStatus>, robot_s: f64, wall_s: f64) {
    let m = &set.monitor;
    let ctl = match status {
        Some(s) => format!(
            "ctl {} goal {} err {:.3} mm axis {:.2} deg",
            ControllerMode::from_code(s.mode).map(|m| format!("{m:?}")).unwrap_or_else(|| "?".to_string()),
            s.goal_id & 0xffff_ffff,
            s.position_error * 1e3,
            s.axis_error.to_degrees()
        ),
        None => "ctl -".into(),
    };
    let timing = match m.timing(ProcessKind::RtControl) {
        Some(t) => {
            let us = |v: u64| v as f64 / 1e3;
            format!(
                " | p99 wake {:.0} compute {:.0} age {:.0} us, late {}",
                us(t.p99_ns[timing_measures::CONTROLLER_WAKE]),
                us(t.p99_ns[timing_measures::CONTROLLER_COMPUTE]),
                us(t.p99_ns[timing_measures::CONTROLLER_STATE_AGE]),
                t.late_cycles
            )
        }
        None => String::new(),
    };
    println!(
        "[{robot_s:7.2} s robot | x{:5.2} | {ctl}{timing} | hw ticks {} rejected {} | camera frames {} | perception {} | learner {}]",
        if wall_s > 0.0 { robot_s / wall_s } else { 0.0 },
        m.counter(ProcessKind::Hardware, 0),
        m.counter(ProcessKind::Hardware, 2),
        m.counter(ProcessKind::Hardware, 7),
        m.counter(ProcessKind::Perception, 0),
        m.counter(ProcessKind::Learner, 0),
    );
}
