//! `poke_recorder`: records the topics of a poke set to an MCAP file.

fn main() -> std::process::ExitCode {
    poke_tools::recorder::main()
}
