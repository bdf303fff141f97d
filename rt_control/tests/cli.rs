//! The rt_control binary refuses bad command lines with a message naming the
//! offending option and value, and exits with status 2 (no panic); `--help`
//! prints the usage. The checks are shared by every process binary.

poke_testkit::cli_tests!(env!("CARGO_BIN_EXE_rt_control"));

fn run(args: &[&str]) -> (Option<i32>, String) {
    poke_testkit::cli::run(env!("CARGO_BIN_EXE_rt_control"), args)
}

#[test]
fn lockstep_and_realtime_exclude_each_other() {
    let (code, err) = run(&["--lockstep", "--realtime"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--lockstep") && err.contains("--realtime"), "{err}");
}

#[test]
fn missing_robot_file_is_named() {
    let (code, err) = run(&["--robot", "/nonexistent/robot.toml"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("/nonexistent/robot.toml"), "{err}");
}
