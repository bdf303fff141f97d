//! `template_bridge`: a hardware bridge built from the template, running
//! against the loopback stand-in. Wiring only: options, ports, the 1 kHz
//! loop. The robot plugs in at `LoopbackRobot::new` below (see README.md).

use anyhow::Context as _;
use clap::Parser;
use poke_contract::{cleanup_dead_nodes, create_node, Domain, ProcessState, TICK_NS};
use poke_description::RobotDescription;
use poke_hardware::{CommandLimits, CommandRejection, HardwarePorts};
use poke_runtime::process;
use poke_runtime::time::{monotonic_ns, TickClock};
use poke_template_bridge::{Bridge, LoopbackRobot};
use std::process::ExitCode;

/// template_bridge: a hardware bridge (realtime, 1 kHz) to a loopback
/// stand-in for the robot; the template for bridges to real robots.
#[derive(Debug, Parser)]
#[command(name = "template_bridge")]
struct Cli {
    /// iceoryx2 domain
    #[arg(long, value_name = "NAME", default_value = "default", value_parser = Domain::new)]
    domain: Domain,
    /// robot description: robots/NAME.toml or a path
    #[arg(long, value_name = "NAME|FILE", default_value = "hoap3")]
    robot: String,
    /// directory with robots/ [default: $POKE_DATA, else the checkout]
    #[arg(long, value_name = "DIR")]
    data: Option<String>,
}

fn main() -> ExitCode {
    process::install_termination_handler();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("template_bridge: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    let data = process::data_root(cli.data);
    let robot_path = process::data_file(&data, "robots", &cli.robot);
    let desc = RobotDescription::load(&robot_path).with_context(|| format!("--robot {}", cli.robot))?;
    let limits = CommandLimits::from_description(&desc).with_context(|| format!("{}: joint limits", robot_path.display()))?;

    // The robot. A real bridge opens its robot API here instead.
    let robot = LoopbackRobot::new(limits, &desc.control.ready, TICK_NS as f64 * 1e-9);
    let mut bridge = Bridge::new(robot, limits)?;

    let (cleaned, _) = cleanup_dead_nodes(&cli.domain);
    if cleaned > 0 {
        eprintln!("template_bridge: removed the resources of {cleaned} dead node(s) in domain {}", cli.domain);
    }
    let node = create_node(&cli.domain, "hardware")?;
    // Every port before the loop: iceoryx2 connects lazily.
    let mut ports = HardwarePorts::create(&node)?;

    let mut tick = 0u64;
    let first = bridge.read().context("first reading of the robot")?;
    let mut state_ns = monotonic_ns();
    ports.publish_state(first, tick, state_ns);
    ports.heartbeat().set_state(ProcessState::Ready, &format!("{} realtime loopback", desc.name));
    eprintln!("template_bridge: ready: robot {} ({} joints), realtime, domain {}", desc.name, limits.n_joints(), cli.domain);

    // The loop does not print: it hands each rejection to a logging thread
    // through a bounded queue (dropped, and counted, when full).
    let (log_tx, log_rx) = std::sync::mpsc::sync_channel::<(u64, CommandRejection)>(64);
    let logger = std::thread::Builder::new().name("template_bridge.log".into()).spawn(move || {
        for (tick, rejection) in log_rx {
            eprintln!("template_bridge: tick {tick}: command rejected: {rejection}");
        }
    })?;
    let mut unlogged = 0u64;

    // Realtime ticks count milliseconds: periods a late loop missed are
    // made up at once (TickClock), not skipped.
    let mut clock = TickClock::new(TICK_NS);
    while !process::termination_requested() {
        clock.next_tick();
        // 1. The newest command, checked against the tick published last;
        //    the robot follows it (or holds).
        let cmd = ports.take_newest_command();
        let outcome = bridge.command(cmd.as_ref(), tick);
        if let Some(rejection) = outcome.rejection {
            unlogged += log_tx.try_send((tick, rejection)).is_err() as u64;
        }
        // 2. Read the encoders and publish them as the next tick, stamped
        //    with the time of the reading.
        if let Ok(state) = bridge.read() {
            state_ns = monotonic_ns();
            tick += 1;
            ports.publish_state(state, tick, state_ns);
        }
        // 3. Heartbeat at its own period (the publisher rate-limits).
        //    Checked every tick, so it goes out at least every
        //    HEARTBEAT_PERIOD_NS; the error text is made every 100 ticks only.
        let c = bridge.counters();
        ports.heartbeat().set_counters(state_ns, &c.as_array());
        if tick % 100 == 0 {
            if let Some(e) = bridge.last_error() {
                let detail = format!("{} realtime loopback; {} robot API error(s), last: {e}", desc.name, c.api_errors);
                ports.heartbeat().set_state(ProcessState::Ready, &detail);
            }
        }
        ports.heartbeat().tick();
    }
    ports.heartbeat().set_state(ProcessState::Stopping, "terminated");
    drop(log_tx);
    let _ = logger.join();
    let c = bridge.counters();
    eprintln!(
        "template_bridge: stopped at tick {tick}: {} commands applied, {} rejected ({} stale), {} clamped, {} timeouts, {} robot API errors; {unlogged} rejection(s) not logged",
        c.commands_applied, c.commands_rejected, c.commands_stale, c.commands_clamped, c.command_timeouts, c.api_errors
    );
    Ok(())
}
