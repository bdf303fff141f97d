//! The sim_robot binary refuses bad command lines with a message naming the
//! offending option and value, and exits with status 2 (no panic); `--help`
//! prints the usage. The checks are shared by every process binary.

use std::process::Command;

poke_testkit::cli_tests!(env!("CARGO_BIN_EXE_sim_robot"));

fn run(args: &[&str]) -> (Option<i32>, String) {
    poke_testkit::cli::run(env!("CARGO_BIN_EXE_sim_robot"), args)
}

#[test]
fn help_lists_the_flags() {
    let out = Command::new(env!("CARGO_BIN_EXE_sim_robot")).arg("--help").output().unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    for flag in ["--lockstep", "--realtime", "--park", "--object-pose", "--demonstrator", "--seed"] {
        assert!(help.contains(flag), "{flag} missing from --help:\n{help}");
    }
}

#[test]
fn excluding_flags_and_bad_values_are_refused() {
    let cases: [(&[&str], &[&str]); 4] = [
        (&["--lockstep", "--realtime"], &["--lockstep", "--realtime"]),
        (&["--park", "--realtime"], &["--park"]),
        (&["--object-pose", "0.1,nan,0"], &["--object-pose", "three finite numbers"]),
        (&["--seed", "-1"], &["--seed"]),
    ];
    for (args, named) in cases {
        let (code, err) = run(args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(named.iter().all(|n| err.contains(n)), "{args:?}: {err}");
    }
}
