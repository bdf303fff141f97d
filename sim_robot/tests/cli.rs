//! The sim_robot binary refuses bad command lines with a message naming the
//! offending option and value, and exits with status 2 (no panic).

use std::process::Command;

fn run(args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_sim_robot")).args(args).output().unwrap();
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
    let out = Command::new(env!("CARGO_BIN_EXE_sim_robot")).arg("--help").output().unwrap();
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout);
    assert!(help.contains("Usage: sim_robot"), "{help}");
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
