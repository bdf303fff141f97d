//! `rt_control`: the 1 kHz velocity task controller process.
//!
//! Two threads:
//! - the real-time thread ([`rt_thread`]) owns its node and ports, its clock
//!   (absolute `clock_nanosleep` in realtime mode; the hardware's tick in
//!   lockstep) and the [`rt_control::ControlCycle`]; per cycle it reads the
//!   ports, steps the cycle and writes one joint command;
//! - the I/O thread ([`io_thread`]) serves pusher goals and pokes, publishes
//!   the heartbeat and prints the real-time thread's events.
//!
//! They talk through bounded lock-free queues ([`shared::Shared`]): the
//! real-time thread only ever `push`es with a drop counter and `pop`s.

mod io_thread;
mod rt_thread;
mod shared;

use anyhow::{anyhow, Context, Result};
use clap::Parser;
use poke_contract::Domain;
use poke_description::RobotDescription;
use poke_runtime::process;
use poke_runtime::realtime_setup::RealtimeSetup;
use rt_thread::ClockMode;
use shared::Shared;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::sync::Arc;

/// rt_control: the 1 kHz velocity task controller (usage below).
#[derive(Parser, Debug)]
#[command(name = "rt_control", version, about = "rt_control: the 1 kHz velocity task controller (lockstep by default, or --realtime)")]
struct Cli {
    /// iceoryx2 domain
    #[arg(long, value_name = "NAME", default_value = "default", value_parser = parse_domain)]
    domain: Domain,
    /// Robot description: robots/NAME.toml or a path
    #[arg(long, value_name = "NAME|FILE", default_value = "hoap3")]
    robot: String,
    /// Directory with robots/ (default: $POKE_DATA, else the checkout)
    #[arg(long, value_name = "DIR")]
    data: Option<String>,
    /// One cycle per joint state from the hardware (the default)
    #[arg(long, conflicts_with = "realtime")]
    lockstep: bool,
    /// Own 1 kHz clock (absolute clock_nanosleep)
    #[arg(long)]
    realtime: bool,
    /// Realtime mode: write the wake-up latency histogram summary (JSON) to F on exit
    #[arg(long, value_name = "F")]
    latency_report: Option<PathBuf>,
    /// Ignore perception's pusher estimate (kinematics only)
    #[arg(long)]
    no_visual_servoing: bool,
    /// Add to the marker's offset what it misses at the tip, from the arm's
    /// kinematic error identified from the vision samples: for a camera
    /// calibrated in the true frame (e.g. while the arm matched its model)
    /// and an arm that drifted since. A robot-driven calibration absorbs the
    /// error into its frame; the estimate then fits what is left of it and
    /// does not help
    #[arg(long)]
    joint_error_estimate: bool,
    /// Realtime mode: SCHED_FIFO priority of the real-time thread, with its
    /// memory locked (mlockall) and stack pre-faulted; 0 keeps normal
    /// scheduling. Without the permission a warning names it and the run goes on
    #[arg(long, value_name = "0..=99", default_value_t = 40, value_parser = clap::value_parser!(u8).range(0..=99))]
    rt_priority: u8,
    /// Pin the real-time thread to CPU N
    #[arg(long, value_name = "N")]
    cpu: Option<usize>,
    /// Realtime: what triggers a cycle: the hardware's joint_state_ready
    /// with a deadline fallback (phase-locked), or the controller's own
    /// 1 kHz clock (free)
    #[arg(long, value_enum, default_value_t = ClockMode::PhaseLocked)]
    clock: ClockMode,
}

fn parse_domain(s: &str) -> Result<Domain, poke_contract::DomainError> {
    Domain::new(s)
}

/// What both threads are configured with.
#[derive(Clone)]
pub struct RtConfig {
    /// iceoryx2 domain.
    pub domain: Domain,
    /// Lockstep (true) or realtime mode.
    pub lockstep: bool,
    /// The robot.
    pub description: RobotDescription,
    /// Realtime: where to write the latency report.
    pub latency_report: Option<PathBuf>,
    /// Use perception's pusher estimate in the position task.
    pub visual_servoing: bool,
    /// Add what the marker offset misses at the tip
    /// ([`rt_control::JointErrorEstimate`]); for a calibration in the true frame.
    pub joint_error_estimate: bool,
    /// Scheduling, memory locking and CPU of the real-time thread.
    pub realtime: RealtimeSetup,
    /// Realtime: what triggers a cycle.
    pub clock: ClockMode,
}

impl RtConfig {
    fn from_cli(cli: Cli) -> Result<Self> {
        RealtimeSetup::check_cpu(cli.cpu)?;
        // Lockstep runs on the hardware's tick: its scheduling stays normal.
        let priority = if cli.realtime { cli.rt_priority } else { 0 };
        let realtime = RealtimeSetup { priority, lock_memory: priority > 0, cpu: cli.cpu };
        let data = process::data_root(cli.data);
        let robot_path = process::data_file(&data, "robots", &cli.robot);
        let description = RobotDescription::load(&robot_path)
            .with_context(|| format!("--robot {}: loading {}", cli.robot, robot_path.display()))?;
        Ok(RtConfig {
            domain: cli.domain,
            lockstep: !cli.realtime,
            description,
            latency_report: cli.latency_report,
            visual_servoing: !cli.no_visual_servoing,
            joint_error_estimate: cli.joint_error_estimate,
            realtime,
            clock: cli.clock,
        })
    }
}

fn main() -> ExitCode {
    process::install_termination_handler();
    let config = match RtConfig::from_cli(Cli::parse()) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("rt_control: error: {e:#}");
            return ExitCode::from(2);
        }
    };
    match run(config) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rt_control: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn run(config: RtConfig) -> Result<()> {
    let shared = Arc::new(Shared::default());
    let rt = {
        let (config, shared) = (config.clone(), shared.clone());
        std::thread::Builder::new()
            .name("rt_control.rt".into())
            .spawn(move || {
                let result = rt_thread::run(&config, &shared);
                shared.stopped.store(true, Ordering::SeqCst);
                result
            })
            .context("cannot start the real-time thread")?
    };
    let io_result = io_thread::run(&config, &shared);
    if io_result.is_err() {
        process::request_termination();
    }
    let rt_result = rt.join().map_err(|_| anyhow!("the real-time thread panicked"))?;
    shared.drain_events();
    rt_result.context("real-time thread")?;
    io_result.context("I/O thread")
}
