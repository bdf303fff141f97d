//! The command-line checks every process binary must pass: a bad command
//! line is refused with a message naming the offending option and value and
//! exit status 2 (no panic); `--help` succeeds and prints the usage.
//!
//! A crate's `tests/cli.rs` is one line per binary:
//!
//! ```ignore
//! poke_testkit::cli_tests!(env!("CARGO_BIN_EXE_learner"));
//! ```

use std::process::Command;

/// Runs `exe` with `args`; returns its exit code and its stderr.
pub fn run(exe: &str, args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(exe).args(args).output().unwrap_or_else(|e| panic!("cannot run {exe}: {e}"));
    (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// An unknown option is refused with status 2 and named in the message.
pub fn unknown_option_is_named(exe: &str) {
    let (code, err) = run(exe, &["--bogus-option", "1"]);
    assert_eq!(code, Some(2), "{exe}: {err}");
    assert!(err.contains("--bogus-option"), "{exe}: {err}");
}

/// A domain name with a character iceoryx2 does not allow is refused with
/// status 2, the message naming the character and the option.
pub fn bad_domain_names_the_character(exe: &str) {
    let (code, err) = run(exe, &["--domain", "a/b"]);
    assert_eq!(code, Some(2), "{exe}: {err}");
    assert!(err.contains("'/'") && err.contains("--domain"), "{exe}: {err}");
}

/// `--help` exits with success and prints the usage on stdout.
pub fn help_succeeds(exe: &str) {
    let out = Command::new(exe).arg("--help").output().unwrap_or_else(|e| panic!("cannot run {exe}: {e}"));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{exe} --help: {:?}\n{text}", out.status);
    assert!(text.to_lowercase().contains("usage"), "{exe} --help prints no usage:\n{text}");
}

/// Defines the tests `unknown_option_is_named`, `bad_domain_names_the_character`
/// and `help_succeeds` for the binary at `$exe` (give it
/// `env!("CARGO_BIN_EXE_<name>")`).
#[macro_export]
macro_rules! cli_tests {
    ($exe:expr) => {
        #[test]
        fn unknown_option_is_named() {
            $crate::cli::unknown_option_is_named($exe);
        }

        #[test]
        fn bad_domain_names_the_character() {
            $crate::cli::bad_domain_names_the_character($exe);
        }

        #[test]
        fn help_succeeds() {
            $crate::cli::help_succeeds($exe);
        }
    };
}
