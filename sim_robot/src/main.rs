//! `sim_robot`: the simulated Hoap-3 / PA-10 hardware process.
//!
//! Wiring only: it loads the robot and object descriptions, creates the
//! contract's ports and runs the servo loop, either in lockstep (one 1 ms tick
//! per controller command) or in realtime (wall-clock 1 kHz). Command
//! checking, the command watchdog and the joint ports are the hardware
//! interface's (`poke_hardware`); the servos, physics and camera are in the
//! library.

mod frames;
mod hardware;

pub use frames::Camera;

use anyhow::Context as _;
use clap::Parser;
use hardware::{Hardware, HardwareConfig};
use iceoryx2::port::update_connections::UpdateConnections;
use poke_contract::*;
use poke_hardware::HardwarePorts;
use poke_runtime::process;
use poke_runtime::realtime_setup::{self, RealtimeSetup};
use poke_runtime::time::{monotonic_ns, TickClock};
use poke_runtime::timing_statistics::{SampleQueue, TimingSample, TimingThread};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// sim_robot: the simulated Hoap-3 / PA-10 hardware process.
///
/// It publishes the joint state every 1 ms tick and follows the controller's
/// joint commands, in lockstep (one tick per controller command, the
/// default) or in realtime (wall-clock 1 kHz).
#[derive(Debug, Parser)]
#[command(name = "sim_robot")]
struct Cli {
    /// iceoryx2 domain
    #[arg(long, value_name = "NAME", default_value = "default", value_parser = Domain::new)]
    domain: Domain,
    /// robot description: robots/NAME.toml or a path
    #[arg(long, value_name = "NAME|FILE", default_value = "hoap3")]
    robot: String,
    /// object description: objects/NAME.toml or a path
    #[arg(long, value_name = "NAME|FILE", default_value = "square")]
    object: String,
    /// simulator settings [default: DATA/config/sim.toml]
    #[arg(long, value_name = "FILE")]
    sim_config: Option<PathBuf>,
    /// camera settings [default: DATA/config/camera.toml]
    #[arg(long, value_name = "FILE")]
    camera_config: Option<PathBuf>,
    /// the table's reference marks the camera sees [default: DATA/config/table.toml]
    #[arg(long, value_name = "FILE")]
    table: Option<PathBuf>,
    /// do not render camera frames
    #[arg(long)]
    no_camera: bool,
    /// use the nominal arm (turns off the deliberate model error)
    #[arg(long)]
    no_kinematic_error: bool,
    /// seed of the camera noise and lighting
    #[arg(long, value_name = "N", default_value_t = 1, allow_hyphen_values = true)]
    seed: u64,
    /// initial object pose in the table frame (m, m, rad)
    /// [default: centre of the first tool's reachable box]
    #[arg(long, value_name = "X,Y,H", allow_hyphen_values = true, value_parser = parse_pose)]
    object_pose: Option<ObjectPose>,
    /// directory with robots/ objects/ config/ [default: the checkout]
    #[arg(long, value_name = "DIR")]
    data: Option<String>,
    /// advance one tick per controller command (the default)
    #[arg(long, conflicts_with = "realtime")]
    lockstep: bool,
    /// lockstep: start parked at tick 0 until a step permit arrives
    /// (step permits exist only in simulated time)
    #[arg(long, conflicts_with = "realtime")]
    park: bool,
    /// run at wall-clock 1 kHz
    #[arg(long)]
    realtime: bool,
    /// a scripted external pusher (a stand-in for a human demonstrator):
    /// see config/demonstrator.toml
    #[arg(long, value_name = "FILE")]
    demonstrator: Option<PathBuf>,
    /// realtime: SCHED_FIFO priority of the servo thread, with its memory
    /// locked (mlockall) and stack pre-faulted; 0 keeps normal scheduling.
    /// Without the permission a warning names it and the run goes on
    #[arg(long, value_name = "0..=99", default_value_t = 40, value_parser = clap::value_parser!(u8).range(0..=99))]
    rt_priority: u8,
    /// realtime: pin the servo thread to CPU N
    #[arg(long, value_name = "N")]
    cpu: Option<usize>,
}

/// `--object-pose X,Y,H`: three finite numbers.
#[derive(Debug, Clone, Copy)]
struct ObjectPose([f64; 3]);

fn parse_pose(v: &str) -> Result<ObjectPose, String> {
    let parts: Vec<f64> = v.split(',').filter_map(|x| x.trim().parse().ok()).collect();
    if parts.len() != 3 || parts.iter().any(|x| !x.is_finite()) {
        return Err(format!("{v:?}: allowed x,y,heading (m, m, rad), three finite numbers"));
    }
    Ok(ObjectPose([parts[0], parts[1], parts[2]]))
}

fn main() -> ExitCode {
    process::install_termination_handler();
    let cli = Cli::parse();
    if let Err(e) = RealtimeSetup::check_cpu(cli.cpu) {
        eprintln!("sim_robot: error: {e}");
        return ExitCode::from(2);
    }
    let config = Config::from(cli);
    match run(config) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sim_robot: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

struct Config {
    domain: Domain,
    lockstep: bool,
    park: bool,
    hardware: HardwareConfig,
    /// Realtime: scheduling, memory locking and CPU of the servo thread.
    realtime: RealtimeSetup,
}

impl From<Cli> for Config {
    fn from(cli: Cli) -> Self {
        let data = process::data_root(cli.data);
        let lockstep = !cli.realtime;
        // Lockstep runs as fast as the CPUs allow: its scheduling stays normal.
        let priority = if lockstep { 0 } else { cli.rt_priority };
        let realtime = RealtimeSetup { priority, lock_memory: priority > 0, cpu: if lockstep { None } else { cli.cpu } };
        Config {
            realtime,
            domain: cli.domain,
            lockstep,
            park: cli.park,
            hardware: HardwareConfig {
                robot: process::data_file(&data, "robots", &cli.robot),
                object: process::data_file(&data, "objects", &cli.object),
                sim: cli.sim_config.unwrap_or_else(|| data.join("config/sim.toml")),
                camera: if cli.no_camera {
                    None
                } else {
                    Some(cli.camera_config.unwrap_or_else(|| data.join("config/camera.toml")))
                },
                table: cli.table.unwrap_or_else(|| data.join("config/table.toml")),
                kinematic_error: !cli.no_kinematic_error,
                seed: cli.seed,
                lockstep,
                object_pose: cli.object_pose.map(|p| p.0),
                demonstrator: cli.demonstrator,
            },
        }
    }
}

/// Counters published in the heartbeat, in the order CONTRACT.md lists them.
#[derive(Default)]
struct Counters {
    ticks: u64,
    commands_applied: u64,
    commands_rejected: u64,
    commands_clamped: u64,
    commands_stale: u64,
    command_timeouts: u64,
    resets: u64,
    frames: u64,
}

impl Counters {
    fn as_array(&self) -> [u64; 8] {
        [
            self.ticks,
            self.commands_applied,
            self.commands_rejected,
            self.commands_clamped,
            self.commands_stale,
            self.command_timeouts,
            self.resets,
            self.frames,
        ]
    }
}

fn run(config: Config) -> anyhow::Result<()> {
    let (cleaned, _) = cleanup_dead_nodes(&config.domain);
    if cleaned > 0 {
        eprintln!("sim_robot: removed the resources of {cleaned} dead node(s) in domain {}", config.domain);
    }
    let node = create_node(&config.domain, "sim_robot")?;
    // Every port is created before the loop: iceoryx2 connects lazily, and
    // the loop must not pay for that.
    let mut ports = HardwarePorts::create(&node)?;
    ports.heartbeat().set_state(ProcessState::Starting, "loading descriptions");

    let mut hw = match Hardware::new(&config.hardware) {
        Ok(hw) => hw,
        Err(e) => {
            ports.heartbeat().set_state(ProcessState::Fault, &format!("{e:#}"));
            return Err(e);
        }
    };

    let truth_pub = ground_truth(&node)?
        .publisher_builder()
        .create()
        .with_context(|| format!("cannot create port {GROUND_TRUTH}"))?;
    let reset_server =
        sim_reset(&node)?.server_builder().create().with_context(|| format!("cannot create port {SIM_RESET}"))?;
    let permit_sub = sim_step_permit(&node)?
        .subscriber_builder()
        .create()
        .with_context(|| format!("cannot create port {SIM_STEP_PERMIT}"))?;
    let permit_ready = sim_step_permit_ready(&node)?
        .listener_builder()
        .create()
        .with_context(|| format!("cannot create port {SIM_STEP_PERMIT_READY}"))?;
    // The camera runs in its own thread (it is its own device): the servo
    // loop hands it a snapshot every frame period through a bounded queue.
    let frame_period_ticks = hw.frame_period_ticks();
    let camera_queue = std::sync::Arc::new(crossbeam::queue::ArrayQueue::<frames::CameraSnapshot>::new(2));
    let camera_counters = std::sync::Arc::new(frames::CameraCounters::default());
    let camera_stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let delivery = std::sync::Arc::new(frames::Delivery::new(config.lockstep));
    let camera_thread = match hw.take_camera() {
        Some(cam) => {
            let (q, c, stop, domain, d) =
                (camera_queue.clone(), camera_counters.clone(), camera_stop.clone(), config.domain.clone(), delivery.clone());
            let servo = std::thread::current();
            Some(
                std::thread::Builder::new()
                    .name("sim_robot.camera".into())
                    .spawn(move || cam.run(&domain, &q, &c, &d, &servo, &stop))
                    .context("cannot start the camera thread")?,
            )
        }
        None => None,
    };
    // Lockstep: perception's "frame done", awaited before robot time passes
    // a frame's delivery tick.
    let done_service = frame_done(&node)?;
    let done_sub = done_service.subscriber_builder().create().with_context(|| format!("cannot create port {FRAME_DONE}"))?;
    let done_ready = frame_done_ready(&node)?
        .listener_builder()
        .create()
        .with_context(|| format!("cannot create port {FRAME_DONE_READY}"))?;
    // Started parked, a client paces the run for reproducibility: wait for
    // perception as long as a stuck process plausibly recovers.
    let mut vision = VisionBarrier::new(Duration::from_millis(if config.park { 10_000 } else { 500 }));
    let mut frames_dropped = 0u64;

    let mut counters = Counters::default();
    let mut truth_seq = 0u64;
    let mut tick: u64 = 0;
    // Robot time of the state of `tick`: simulated time in lockstep; in
    // realtime the CLOCK_MONOTONIC time the state is sampled (read now,
    // right after the servos stepped), not the tick's scheduled time.
    let lockstep = config.lockstep;
    let sample_time = |tick: u64| if lockstep { tick * TICK_NS } else { monotonic_ns() };

    let publish = |ports: &mut HardwarePorts, hw: &Hardware, tick: u64, t: u64, truth_seq: &mut u64| {
        ports.send_state(hw.joint_state(), tick, t);
        let mut truth = hw.ground_truth();
        truth.stamp = Stamp { t_ns: t, seq: *truth_seq };
        truth.tick = tick;
        *truth_seq += 1;
        let _ = truth_pub.send_copy(truth);
        ports.notify_state_ready();
    };

    // The servo loop runs on this thread, set up before the first state
    // (mlockall takes a while); the camera thread, started above, keeps
    // normal scheduling.
    // Realtime: each tick's timing goes to a thread of its own that
    // aggregates and publishes it.
    let timing_queue = std::sync::Arc::new(SampleQueue::default());
    let fifo_priority = std::sync::Arc::new(std::sync::atomic::AtomicU32::new(0));
    let timing_thread = if config.lockstep {
        None
    } else {
        let t = TimingThread::spawn(&config.domain, "sim_robot.timing", ProcessKind::Hardware, 2, timing_queue.clone(), fifo_priority.clone())?;
        let granted = realtime_setup::apply("sim_robot", &config.realtime);
        fifo_priority.store(granted.fifo_priority(), std::sync::atomic::Ordering::Relaxed);
        Some(t)
    };
    ports.heartbeat().set_state(
        ProcessState::Ready,
        &format!("{} {} {}", hw.robot_name(), if config.lockstep { "lockstep" } else { "realtime" }, hw.object_name()),
    );
    eprintln!(
        "sim_robot: ready: robot {} ({} joints), object {}, {} mode, domain {}",
        hw.robot_name(),
        hw.n_joints(),
        hw.object_name(),
        if config.lockstep { "lockstep" } else { "realtime" },
        config.domain
    );
    if let Some(path) = &config.hardware.demonstrator {
        eprintln!("sim_robot: demonstrator script {} ({})", path.display(), hw.demonstrator_summary());
    }
    let mut state_ns = sample_time(tick);
    publish(&mut ports, &hw, tick, state_ns, &mut truth_seq);

    // Realtime ticks count milliseconds: periods a late loop missed are
    // made up at once (TickClock), not skipped.
    let mut clock = TickClock::new(TICK_NS);
    let mut pending: Option<JointCommand> = None;
    // --park: hold at tick 0 until a client's step permit arrives.
    let mut permit = if config.park { 0 } else { u64::MAX };

    while !process::termination_requested() {
        // 1. Get the command for this tick.
        if config.lockstep {
            // Wait until the controller answers the state of `tick`. Re-announce
            // the state every 100 ms, for a controller that connected late.
            let mut answered = false;
            while !answered && !process::termination_requested() {
                ports.drain_commands(|cmd| {
                    if cmd.tick == tick {
                        pending = Some(cmd);
                        answered = true;
                    } else if cmd.tick < tick {
                        counters.commands_stale += 1;
                    } else {
                        // A command for a future tick is a protocol error.
                        counters.commands_rejected += 1;
                    }
                });
                if answered {
                    break;
                }
                match ports.wait_for_command(Duration::from_millis(100)) {
                    Ok(0) => {
                        // A subscriber that connected after our last send gets
                        // the history (this tick's state) only when we update
                        // connections; then announce it again.
                        ports.update_connections();
                        let _ = truth_pub.update_connections();
                        ports.notify_state_ready();
                        ports.heartbeat().set_counters(state_ns, &counters.as_array());
                        ports.heartbeat().tick();
                    }
                    Ok(_) => ports.heartbeat().tick(),
                    // SIGINT/SIGTERM interrupt the wait: the normal way to stop.
                    Err(_) if process::termination_requested() => break,
                    Err(e) => return Err(e).context("waiting for joint commands"),
                }
            }
            // Lockstep clients may park simulated time at a tick (StepPermit).
            loop {
                while let Ok(Some(p)) = permit_sub.receive() {
                    permit = p.payload().until_tick;
                }
                if tick < permit || process::termination_requested() {
                    break;
                }
                // Parked: a reset sent now applies before the next tick,
                // the first one that shows it.
                serve_resets(&reset_server, &mut hw, &mut counters, tick + 1);
                let _ = permit_ready.timed_wait(|_| {}, Duration::from_millis(2));
                ports.heartbeat().set_counters(state_ns, &counters.as_array());
                ports.heartbeat().tick();
            }
            if process::termination_requested() {
                break;
            }
        } else {
            let mut sample = match clock.next_tick() {
                Some(wake) => {
                    let mut s = TimingSample { late: wake.late || wake.overruns > 0, overruns: wake.overruns, valid: 1, ..TimingSample::default() };
                    s.values_ns[timing_measures::HARDWARE_WAKE] = wake.latency_ns;
                    s
                }
                // A missed period made up without sleeping: a late tick, no wake-up.
                None => TimingSample { late: true, ..TimingSample::default() },
            };
            // The latest command wins; the validator rejects a stale one.
            if let Some(cmd) = ports.take_newest_command() {
                sample.values_ns[timing_measures::HARDWARE_COMMAND_DELAY] = monotonic_ns().saturating_sub(cmd.stamp.t_ns);
                sample.valid |= 1 << timing_measures::HARDWARE_COMMAND_DELAY;
                pending = Some(cmd);
            }
            timing_queue.push(sample);
        }

        // 2. Apply it (checked), or time out to a hold.
        let outcome = hw.apply_command(pending.take().as_ref(), tick);
        counters.commands_applied += outcome.applied as u64;
        // A stale command (realtime) is counted apart from a bad one.
        counters.commands_stale += outcome.is_stale() as u64;
        counters.commands_rejected += outcome.is_rejected_not_stale() as u64;
        counters.commands_clamped += outcome.clamped as u64;
        counters.command_timeouts += outcome.timed_out as u64;

        // 3. Advance one tick of servos and physics.
        hw.step();
        tick += 1;
        counters.ticks = tick;
        state_ns = sample_time(tick);

        // 4. Serve resets (sim-only) between ticks.
        serve_resets(&reset_server, &mut hw, &mut counters, tick);

        // 5. Camera frame at its rate: hand the snapshot to the camera thread.
        if let Some(thread) = &camera_thread {
            if frame_period_ticks > 0 && tick % frame_period_ticks == 0 {
                let mut snap = hw.camera_snapshot(tick, state_ns);
                if config.lockstep {
                    // Simulated time waits for the camera: no frame is lost,
                    // so a lockstep run sees the same frames every time.
                    while let Err(back) = camera_queue.push(snap) {
                        snap = back;
                        thread.thread().unpark();
                        std::thread::sleep(Duration::from_micros(200));
                        ports.heartbeat().tick();
                        if process::termination_requested() {
                            break;
                        }
                    }
                } else if camera_queue.push(snap).is_err() {
                    frames_dropped += 1;
                }
                thread.thread().unpark();
            }
        }
        counters.frames = camera_counters.frames.load(std::sync::atomic::Ordering::Relaxed);

        // 5b. Lockstep: the frame exposed one period ago is delivered now,
        //     and perception's results of it are published before this
        //     tick's state (CONTRACT.md, "Timing modes").
        if config.lockstep && camera_thread.is_some() && frame_period_ticks > 0 && tick % frame_period_ticks == 0 && tick >= 2 * frame_period_ticks {
            if let Some(thread) = &camera_thread {
                // The heartbeat goes on while robot time waits for
                // perception: a client blames the process that is stuck.
                let beat = &mut || ports.heartbeat().tick();
                vision.deliver(tick - frame_period_ticks, &delivery, thread, &done_service, &done_sub, &done_ready, beat);
            }
        }

        // 6. Publish the new state.
        publish(&mut ports, &hw, tick, state_ns, &mut truth_seq);
        // Every tick (it publishes once per heartbeat period of wall time):
        // under load 100 ticks of contact physics can outlast the
        // launcher's heartbeat limit.
        ports.heartbeat().set_counters(state_ns, &counters.as_array());
        ports.heartbeat().tick();
    }

    camera_stop.store(true, std::sync::atomic::Ordering::SeqCst);
    if let Some(t) = timing_thread {
        t.stop();
    }
    if vision.timeouts > 0 {
        eprintln!(
            "sim_robot: {} frame(s) delivered without perception's \"frame done\" within {} ms",
            vision.timeouts,
            vision.timeout.as_millis()
        );
    }
    if let Some(t) = camera_thread {
        t.thread().unpark();
        match t.join() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => eprintln!("sim_robot: camera thread failed: {e}"),
            Err(_) => eprintln!("sim_robot: camera thread panicked"),
        }
    }
    let render_ns = camera_counters.render_ns.load(std::sync::atomic::Ordering::Relaxed);
    ports.heartbeat().set_state(ProcessState::Stopping, "terminated");
    eprintln!(
        "sim_robot: stopped at tick {tick}: {} commands applied, {} rejected, {} clamped, {} stale, {} timeouts; {} camera frames ({} dropped), {:.2} ms mean render time",
        counters.commands_applied,
        counters.commands_rejected,
        counters.commands_clamped,
        counters.commands_stale,
        counters.command_timeouts,
        counters.frames,
        frames_dropped,
        if counters.frames > 0 { render_ns as f64 / counters.frames as f64 / 1e6 } else { 0.0 }
    );
    Ok(())
}

/// Serves the sim-only object resets waiting; `tick`, the first tick whose
/// state shows them, goes into the replies.
fn serve_resets(
    server: &iceoryx2::port::server::Server<Ipc, SimReset, (), SimResetReply, ()>,
    hw: &mut Hardware,
    counters: &mut Counters,
    tick: u64,
) {
    while let Ok(Some(request)) = server.receive() {
        let req = *request.payload();
        let accepted = hw.reset_object(req.object_pose).is_ok();
        counters.resets += accepted as u64;
        let _ = request.send_copy(SimResetReply { request_id: req.request_id, accepted: accepted as u32, reserved: 0, tick });
    }
}

/// Lockstep: delivers each frame at its delivery tick and holds robot time
/// until perception has published its results.
struct VisionBarrier {
    /// Wall time to wait for perception's "frame done" of one frame.
    timeout: Duration,
    /// Newest `FrameDone::frame_seq` + 1 seen (0: none).
    done_through: u64,
    /// Deliveries that timed out waiting for perception.
    timeouts: u64,
    /// Timeouts in a row: after [`Self::GIVE_UP`] the barrier stops waiting
    /// (perception gone or stuck) ...
    in_a_row: u32,
    /// ... until perception has caught up with the frame it last skipped.
    skipped: Option<u64>,
}

impl VisionBarrier {
    const GIVE_UP: u32 = 3;

    /// A barrier that waits `timeout` per frame.
    fn new(timeout: Duration) -> Self {
        VisionBarrier { timeout, done_through: 0, timeouts: 0, in_a_row: 0, skipped: None }
    }

    /// Releases the frame exposed at `exposed` to the camera thread, waits
    /// until it is sent (or the camera thread is gone), then until perception
    /// says it is done with it (if a perception reached it and is there to
    /// answer).
    fn deliver(
        &mut self,
        exposed: u64,
        delivery: &frames::Delivery,
        camera: &std::thread::JoinHandle<anyhow::Result<()>>,
        done_service: &poke_contract::Topic<FrameDone>,
        done_sub: &iceoryx2::port::subscriber::Subscriber<Ipc, FrameDone, ()>,
        done_ready: &iceoryx2::port::listener::Listener<Ipc>,
        beat: &mut dyn FnMut(),
    ) {
        use std::sync::atomic::Ordering::SeqCst;
        delivery.release_exposed_by.store(exposed, SeqCst);
        camera.thread().unpark();
        while delivery.done_through.load(SeqCst) <= exposed && !process::termination_requested() {
            if camera.is_finished() {
                return;
            }
            std::thread::park_timeout(Duration::from_millis(50));
            beat();
        }
        let seq = delivery.delivered_seq.load(SeqCst);
        let drain = |through: &mut u64| {
            while let Ok(Some(d)) = done_sub.receive() {
                *through = (*through).max(d.payload().frame_seq + 1);
            }
        };
        drain(&mut self.done_through);
        use iceoryx2::service::port_factory::PortFactory as _;
        let answering = done_service.dynamic_config().number_of_publishers() > 0;
        if seq == u64::MAX || !answering {
            return;
        }
        if self.in_a_row >= Self::GIVE_UP {
            // Given up: wait again once perception has done the last frame skipped.
            if self.skipped.is_some_and(|k| self.done_through > k) {
                eprintln!("sim_robot: perception answers again; robot time waits for its results again");
                self.in_a_row = 0;
            } else {
                self.skipped = Some(seq);
                return;
            }
        }
        let start = std::time::Instant::now();
        while self.done_through <= seq {
            if start.elapsed() > self.timeout || process::termination_requested() {
                self.timeouts += 1;
                self.in_a_row += 1;
                self.skipped = Some(seq);
                eprintln!(
                    "sim_robot: tick {}: perception did not finish frame {seq} within {} ms; robot time goes on without its results{}",
                    exposed,
                    self.timeout.as_millis(),
                    if self.in_a_row >= Self::GIVE_UP { " (and stops waiting until perception catches up)" } else { "" }
                );
                return;
            }
            let _ = done_ready.timed_wait(|_| {}, Duration::from_millis(20));
            drain(&mut self.done_through);
            beat();
        }
        self.in_a_row = 0;
    }
}
