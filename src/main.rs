//! `poke`: the launcher and the user-facing commands of the poke stack.

mod calibrate;
mod demo;
mod explore;
mod monitor;
mod pacer;
mod plots;
mod poking;
mod run;
mod set;
mod supervisor;
mod task;
mod task_metrics;
mod train;
mod truth_log;

use std::process::ExitCode;


const USAGE: &str = "\
poke: learning primitive actions through object exploration (Omrčen, Ude, Kos), on a simulated Hoap-3

usage: poke <command> [options]

commands:
  run        start the process set and move the pusher along a commanded path
             poke run [--lockstep|--realtime] [--robot hoap3|pa10] [--duration S] [--domain NAME]
  calibrate  the robot calibrates the camera with its pusher marker (paper Sec. III)
             poke calibrate [--robot hoap3] [--grid 8] [--out FILE]
  explore    poke the object at random, then where the model is least certain; record the responses (paper Sec. IV)
             poke explore --pokes N [--robot pa10] [--object square] [--out DIR] [--calibration FILE]
  demo       the whole paper in simulation: calibrate, explore, train, run the tasks, write a report
             poke demo [--out DIR] [--pokes 400] [--hoap3-pokes 100] [--skip-hoap3]
  task       push the object along a task's waypoints with a learned model, closed loop (paper Sec. V)
             poke task --task square --model FILE [--calibration FILE] [--out DIR] [--online-update]
  train      train the three networks on a poke data set and report (paper Sec. IV)
             poke train --data-set pokes.csv --object square --out DIR

Run `poke <command> --help` for a command's options.
";

fn main() -> ExitCode {
    poke_runtime::process::install_termination_handler();
    let mut argv: Vec<String> = std::env::args().skip(1).collect();
    if argv.is_empty() || argv[0] == "--help" || argv[0] == "-h" || argv[0] == "help" {
        print!("{USAGE}");
        return if argv.is_empty() { ExitCode::from(2) } else { ExitCode::SUCCESS };
    }
    let command = argv.remove(0);
    let result = match command.as_str() {
        "run" => run::main(argv),
        "train" => train::main(argv),
        "calibrate" => calibrate::main(argv),
        "explore" => explore::main(argv),
        "task" => task::main(argv),
        "demo" => demo::main(argv),
        other => Err(run::CommandError::Usage(format!("unknown command {other:?}; see poke --help"))),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(run::CommandError::Usage(e)) => {
            eprintln!("poke: error: {e}");
            ExitCode::from(2)
        }
        Err(run::CommandError::Failed(e)) => {
            eprintln!("poke: error: {e}");
            ExitCode::from(1)
        }
    }
}
