//! `poke`: the launcher and the user-facing commands of the poke stack.
//!
//! Each subcommand parses its options (clap), calls an executive of
//! [`poke_executive`] over the supervised process set, and prints. A panic
//! in an executive is caught: the set is stopped cleanly and the command
//! fails naming what panicked.

mod bench;
mod calibrate;
mod cli;
mod demo;
mod evaluate;
mod explore;
mod ipc_set;
mod monitor;
mod plots;
mod run;
mod set;
mod supervisor;
mod task;
mod train;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// poke: learning primitive actions through object exploration (Omrčen, Ude, Kos), on a simulated Hoap-3 and PA-10
#[derive(Parser, Debug)]
#[command(name = "poke", version, arg_required_else_help = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Start the process set and move the pusher along a commanded path
    Run(run::RunArgs),
    /// The robot calibrates the camera with its pusher marker (paper Sec. III)
    Calibrate(calibrate::CalibrateArgs),
    /// Poke the object at random, then where the model is least certain; record the responses (paper Sec. IV)
    Explore(explore::ExploreArgs),
    /// Push the object along a task's waypoints with a learned model, closed loop (paper Sec. V)
    Task(task::TaskArgs),
    /// Train the three networks on a poke data set and report (paper Sec. IV)
    Train(train::TrainArgs),
    /// Score a saved model on a data set, the quasi-static baseline beside it
    Evaluate(evaluate::EvaluateArgs),
    /// The whole paper in simulation: calibrate, explore, train, run the tasks, write a report
    Demo(demo::DemoArgs),
    /// Benchmarks: `poke bench latency` (the realtime loops against a bare 1 kHz loop)
    Bench(bench::BenchArgs),
    /// Tools on a running set: status, echo, goal; replay of a recording
    #[command(flatten)]
    Tools(poke_tools::ToolCommand),
}

/// `poke train`'s options alone (the demo trains through them).
#[derive(Parser, Debug)]
#[command(name = "train")]
pub(crate) struct TrainCli {
    #[command(flatten)]
    pub(crate) args: train::TrainArgs,
}

fn main() -> ExitCode {
    poke_runtime::process::install_termination_handler();
    let cli = Cli::parse();
    let result: anyhow::Result<()> = match cli.command {
        Command::Run(a) => run::main(a),
        Command::Calibrate(a) => calibrate::main(a),
        Command::Explore(a) => explore::main(a),
        Command::Task(a) => task::main(a),
        Command::Train(a) => train::main(a),
        Command::Evaluate(a) => evaluate::main(a),
        Command::Demo(a) => demo::main(a),
        Command::Bench(a) => bench::main(a),
        Command::Tools(t) => poke_tools::run(t),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("poke: error: {e:#}");
            let usage = e.downcast_ref::<cli::UsageError>().is_some();
            ExitCode::from(if usage { 2 } else { 1 })
        }
    }
}
