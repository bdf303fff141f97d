poke_testkit::cli_tests!(env!("CARGO_BIN_EXE_template_bridge"));
