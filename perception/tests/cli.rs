//! The perception binary refuses bad command lines with a message naming the
//! offending option and value, and exits with status 2 (no panic).

use std::process::Command;

fn run(args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_perception")).args(args).output().unwrap();
    (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn unknown_option_is_named() {
    let (code, err) = run(&["--bogus-option", "1"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--bogus-option"), "{err}");
}

#[test]
fn bad_domain_names_the_character() {
    let (code, err) = run(&["--domain", "a/b"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("'/'") && err.contains("--domain"), "{err}");
}

#[test]
fn help_succeeds() {
    let out = Command::new(env!("CARGO_BIN_EXE_perception")).arg("--help").output().unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("Usage: perception"));
}
