//! `poke bench latency`: the process set in realtime mode and, in the same
//! run, a bare loop that only sleeps to the same absolute 1 kHz deadlines at
//! the same priority (the machine's floor), compared measure by measure.

use crate::run::{demo_path, drive, load_robot, RunOptions};
use crate::set::{finish, RunningSet, SetOptions};
use anyhow::Context as _;
use poke_contract::*;
use poke_runtime::realtime_setup::{self, AppliedScheduling, RealtimeSetup};
use poke_runtime::time::{LatencyHistogram, PeriodicClock};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// `poke bench`: benchmarks of the running stack.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    #[command(subcommand)]
    command: BenchCommand,
}

#[derive(clap::Subcommand, Debug)]
enum BenchCommand {
    /// Loop latency of the set in realtime mode against a bare 1 kHz loop
    Latency(LatencyArgs),
}

/// rt_control's cycle trigger (its `--clock`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Clock {
    /// Triggered by the hardware's joint_state_ready, deadline fallback
    PhaseLocked,
    /// The controller's own 1 kHz clock
    Free,
}

/// `poke bench latency`.
#[derive(clap::Args, Debug)]
struct LatencyArgs {
    /// Wall-clock seconds to run
    #[arg(long, value_name = "S", default_value_t = 30.0, value_parser = crate::cli::seconds)]
    seconds: f64,
    /// Write the figures as JSON (one line)
    #[arg(long, value_name = "FILE")]
    json: Option<String>,
    /// rt_control's cycle trigger
    #[arg(long, value_enum, default_value_t = Clock::PhaseLocked)]
    clock: Clock,
    /// SCHED_FIFO priority of the loops (the bare loop, rt_control's and
    /// sim_robot's); 0: normal scheduling
    #[arg(long, value_name = "0..=99", default_value_t = 40, value_parser = clap::value_parser!(u8).range(0..=99))]
    rt_priority: u8,
    /// iceoryx2 domain
    #[arg(long, value_name = "NAME", default_value = "bench", value_parser = crate::cli::domain)]
    domain: Domain,
    /// hoap3 or pa10, or a robot description file
    #[arg(long, value_name = "NAME", default_value = "hoap3")]
    robot: String,
    /// Directory with robots/ objects/ config/
    #[arg(long, value_name = "DIR")]
    data: Option<String>,
}

/// Runs a `poke bench` command.
pub fn main(args: BenchArgs) -> anyhow::Result<()> {
    match args.command {
        BenchCommand::Latency(a) => latency(a),
    }
}

/// What the bare loop measured.
struct Baseline {
    wake: LatencyHistogram,
    late_cycles: u64,
    overruns: u64,
    scheduling: AppliedScheduling,
}

/// The bare loop: sleeps to the absolute 1 kHz grid deadlines (those
/// rt_control's free clock uses) and records its wake-up latency, until `stop`.
fn bare_loop(priority: u8, stop: Arc<AtomicBool>) -> Baseline {
    let setup = RealtimeSetup { priority, lock_memory: priority > 0, cpu: None };
    let scheduling = realtime_setup::apply("poke bench", &setup);
    let mut b = Baseline { wake: LatencyHistogram::default(), late_cycles: 0, overruns: 0, scheduling };
    let mut clock = PeriodicClock::on_grid(TICK_NS);
    while !stop.load(Ordering::Relaxed) {
        let w = clock.wait();
        b.wake.record(w.latency_ns);
        b.late_cycles += (w.late || w.overruns > 0) as u64;
        b.overruns += w.overruns;
    }
    b
}

/// One measure's figures, µs.
#[derive(Debug, Clone, Copy, Default)]
struct Figures {
    p50: f64,
    p99: f64,
    p999: f64,
    max: f64,
}

impl Figures {
    fn of_histogram(h: &LatencyHistogram) -> Self {
        let us = |ns: u64| ns as f64 / 1e3;
        Figures { p50: us(h.quantile_ns(0.5)), p99: us(h.quantile_ns(0.99)), p999: us(h.quantile_ns(0.999)), max: us(h.max_ns()) }
    }
    fn of_statistics(t: Option<&TimingStatistics>, i: usize) -> Self {
        let Some(t) = t else { return Figures::default() };
        let us = |ns: u64| ns as f64 / 1e3;
        Figures { p50: us(t.p50_ns[i]), p99: us(t.p99_ns[i]), p999: us(t.p999_ns[i]), max: us(t.max_ns[i]) }
    }
    fn row(&self, name: &str) -> String {
        format!("{name:<34} {:>9.1} {:>9.1} {:>9.1} {:>9.1}", self.p50, self.p99, self.p999, self.max)
    }
}

fn ratio(a: f64, b: f64) -> f64 {
    if b > 0.0 { a / b } else { 0.0 }
}

/// The JSON of `poke bench latency --json` (keys of issue 18, all numbers).
#[derive(serde::Serialize)]
struct LatencyJson {
    bench: &'static str,
    clock: &'static str,
    seconds: f64,
    cycles: u64,
    overruns: u64,
    late_cycles: u64,
    sched: SchedJson,
    baseline: BaselineJson,
    controller: ControllerJson,
    hardware: HardwareJson,
    perception: PerceptionJson,
    ratios: RatiosJson,
}

#[derive(serde::Serialize)]
struct SchedJson {
    /// 1 SCHED_FIFO, 0 normal (Linux's policy numbers).
    policy: u32,
    priority: u32,
    controller_policy: u32,
    controller_priority: u32,
}

#[derive(serde::Serialize)]
struct BaselineJson {
    cycles: u64,
    wake_p50_us: f64,
    wake_p99_us: f64,
    wake_p999_us: f64,
    wake_max_us: f64,
    late_cycles: u64,
    overruns: u64,
}

#[derive(serde::Serialize)]
struct ControllerJson {
    wake_p50_us: f64,
    wake_p99_us: f64,
    wake_p999_us: f64,
    wake_max_us: f64,
    compute_p50_us: f64,
    compute_p99_us: f64,
    compute_p999_us: f64,
    compute_max_us: f64,
    state_age_p50_us: f64,
    state_age_p99_us: f64,
    state_age_p999_us: f64,
    state_age_max_us: f64,
    late_cycles: u64,
    dropped_samples: u64,
}

#[derive(serde::Serialize)]
struct HardwareJson {
    wake_p50_us: f64,
    wake_p99_us: f64,
    command_delay_p50_us: f64,
    command_delay_p99_us: f64,
}

#[derive(serde::Serialize)]
struct PerceptionJson {
    latency_p50_us: f64,
    latency_p99_us: f64,
    latency_max_us: f64,
    frames: u64,
}

#[derive(serde::Serialize)]
struct RatiosJson {
    wake_p50: f64,
    wake_p99: f64,
    wake_p999: f64,
    wake_max: f64,
    late_cycles: f64,
}

fn latency(a: LatencyArgs) -> anyhow::Result<()> {
    let clock = match a.clock {
        Clock::PhaseLocked => "phase-locked",
        Clock::Free => "free",
    };
    let priority = a.rt_priority.to_string();
    let mut set_opts = SetOptions::new(a.domain);
    set_opts.lockstep = false;
    set_opts.robot = a.robot;
    set_opts.data = a.data;
    set_opts.rt_args = vec!["--clock".into(), clock.into(), "--rt-priority".into(), priority.clone()];
    set_opts.sim_args = vec!["--rt-priority".into(), priority];
    let opts = RunOptions { set: set_opts, duration_s: a.seconds, speed: 0.05, json: None, idle: false };
    let desc = load_robot(&opts.set)?;
    let path = demo_path(&desc);

    let mut set = RunningSet::start(&opts.set, Duration::from_secs(30))?;
    println!("poke bench latency: {} s, rt_control --clock {clock}, priority {} (0: normal scheduling)", a.seconds, a.rt_priority);
    let stop = Arc::new(AtomicBool::new(false));
    let bare = {
        let (stop, p) = (stop.clone(), a.rt_priority);
        std::thread::Builder::new().name("poke.bench".into()).spawn(move || bare_loop(p, stop)).context("cannot start the bare loop")?
    };
    let result = drive(&mut set, &opts, &path);
    stop.store(true, Ordering::Relaxed);
    let baseline = bare.join().map_err(|_| anyhow::anyhow!("the bare loop panicked"))?;
    let report = set.shutdown();
    set.monitor.poll();
    let ctl = set.monitor.timing(ProcessKind::RtControl).copied();
    let hw = set.monitor.timing(ProcessKind::Hardware).copied();
    let per = set.monitor.timing(ProcessKind::Perception).copied();
    let report = finish(set, report);
    for (name, how) in &report.exits {
        println!("poke: {name} {how}");
    }
    result?;
    let ctl = ctl.context("rt_control published no timing statistics")?;

    let base = Figures::of_histogram(&baseline.wake);
    let wake = Figures::of_statistics(Some(&ctl), timing_measures::CONTROLLER_WAKE);
    let compute = Figures::of_statistics(Some(&ctl), timing_measures::CONTROLLER_COMPUTE);
    let age = Figures::of_statistics(Some(&ctl), timing_measures::CONTROLLER_STATE_AGE);
    let hw_wake = Figures::of_statistics(hw.as_ref(), timing_measures::HARDWARE_WAKE);
    let delay = Figures::of_statistics(hw.as_ref(), timing_measures::HARDWARE_COMMAND_DELAY);
    let vision = Figures::of_statistics(per.as_ref(), timing_measures::PERCEPTION_LATENCY);
    let fifo = |s: AppliedScheduling| if s.fifo { "SCHED_FIFO" } else { "normal" };
    println!(
        "scheduling: bare loop {} {}, rt_control {} {}",
        fifo(baseline.scheduling),
        baseline.scheduling.priority,
        if ctl.sched_policy == 1 { "SCHED_FIFO" } else { "normal" },
        ctl.sched_priority
    );
    println!("{:<34} {:>9} {:>9} {:>9} {:>9}", "measure (us)", "p50", "p99", "p99.9", "max");
    println!("{}", base.row("bare loop wake-up"));
    println!("{}", wake.row("controller wake-up"));
    println!("{}", compute.row("controller compute"));
    println!("{}", age.row("controller state age"));
    println!("{}", hw_wake.row("hardware servo wake-up"));
    println!("{}", delay.row("hardware command delay"));
    println!("{}", vision.row("perception exposure-to-pose"));
    println!(
        "ratios controller / bare loop: wake-up p50 {:.2}, p99 {:.2}, p99.9 {:.2}, max {:.2}",
        ratio(wake.p50, base.p50),
        ratio(wake.p99, base.p99),
        ratio(wake.p999, base.p999),
        ratio(wake.max, base.max)
    );
    println!(
        "cycles: controller {} ({} late, {} deadlines skipped), bare loop {} ({} late, {} skipped); {} samples dropped",
        ctl.cycles,
        ctl.late_cycles,
        ctl.overruns,
        baseline.wake.count(),
        baseline.late_cycles,
        baseline.overruns,
        ctl.dropped_samples
    );
    if let Some(f) = &a.json {
        let json = LatencyJson {
            bench: "poke_bench_latency",
            clock,
            seconds: a.seconds,
            cycles: ctl.cycles,
            overruns: ctl.overruns,
            late_cycles: ctl.late_cycles,
            sched: SchedJson {
                policy: baseline.scheduling.fifo as u32,
                priority: baseline.scheduling.fifo_priority(),
                controller_policy: ctl.sched_policy,
                controller_priority: ctl.sched_priority,
            },
            baseline: BaselineJson {
                cycles: baseline.wake.count(),
                wake_p50_us: base.p50,
                wake_p99_us: base.p99,
                wake_p999_us: base.p999,
                wake_max_us: base.max,
                late_cycles: baseline.late_cycles,
                overruns: baseline.overruns,
            },
            controller: ControllerJson {
                wake_p50_us: wake.p50,
                wake_p99_us: wake.p99,
                wake_p999_us: wake.p999,
                wake_max_us: wake.max,
                compute_p50_us: compute.p50,
                compute_p99_us: compute.p99,
                compute_p999_us: compute.p999,
                compute_max_us: compute.max,
                state_age_p50_us: age.p50,
                state_age_p99_us: age.p99,
                state_age_p999_us: age.p999,
                state_age_max_us: age.max,
                late_cycles: ctl.late_cycles,
                dropped_samples: ctl.dropped_samples,
            },
            hardware: HardwareJson {
                wake_p50_us: hw_wake.p50,
                wake_p99_us: hw_wake.p99,
                command_delay_p50_us: delay.p50,
                command_delay_p99_us: delay.p99,
            },
            perception: PerceptionJson {
                latency_p50_us: vision.p50,
                latency_p99_us: vision.p99,
                latency_max_us: vision.max,
                frames: per.map(|p| p.count[0]).unwrap_or(0),
            },
            ratios: RatiosJson {
                wake_p50: ratio(wake.p50, base.p50),
                wake_p99: ratio(wake.p99, base.p99),
                wake_p999: ratio(wake.p999, base.p999),
                wake_max: ratio(wake.max, base.max),
                late_cycles: ratio(ctl.late_cycles as f64, baseline.late_cycles as f64),
            },
        };
        std::fs::write(f, serde_json::to_string(&json)? + "\n").with_context(|| format!("cannot write {f}"))?;
    }
    Ok(())
}
