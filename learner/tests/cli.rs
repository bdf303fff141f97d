//! The learner binary refuses bad command lines with a message naming the
//! offending option and value, and exits with status 2 (no panic); `--help`
//! prints the usage. The checks are shared by every process binary.

poke_testkit::cli_tests!(env!("CARGO_BIN_EXE_learner"));
