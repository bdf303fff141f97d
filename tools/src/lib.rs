//! Tools on a running poke set, in the habit of the ros2 command line:
//! `status` (processes, heartbeats, topic rates), `echo` (a topic's
//! messages), `goal` (a pusher goal, waited for), the MCAP recorder
//! (`poke_recorder`, for Foxglove) and `replay` (a recording in place of the
//! hardware).
//!
//! Each command is a clap `Args` type and a `run(args) -> anyhow::Result<()>`
//! function; [`ToolCommand`] gathers them as a clap `Subcommand` for the
//! `poke` launcher. The JSON form of the contract's messages
//! ([`JsonMessage`]) is defined here, above the contract.

#![deny(missing_docs)]

pub mod echo;
pub mod field_visitor;
pub mod goal;
pub mod json_message;
pub mod mcap_log;
pub mod raw_image;
pub mod recorder;
pub mod replay;
pub mod status;
pub mod topic;

pub use json_message::{JsonDecodeError, JsonMessage};
pub use mcap_log::{McapLog, McapLogError};
pub use recorder::RecordArgs;
pub use topic::Topic;

/// Parses a `--domain` value (clap value parser).
pub fn parse_domain(s: &str) -> Result<poke_contract::Domain, String> {
    poke_contract::Domain::new(s).map_err(|e| e.to_string())
}

/// The tools as subcommands of the `poke` command line.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum ToolCommand {
    /// The processes of a domain, their heartbeats and the topic rates.
    Status(status::StatusArgs),
    /// The decoded messages of a topic, one per line.
    Echo(echo::EchoArgs),
    /// Send a pusher goal and wait until it is done or aborted.
    Goal(goal::GoalArgs),
    /// Publish a recording's joint states and camera frames in place of the hardware.
    Replay(replay::ReplayArgs),
}

/// Runs a tool command (install the termination handler first:
/// `poke_runtime::process::install_termination_handler`).
pub fn run(command: ToolCommand) -> anyhow::Result<()> {
    match command {
        ToolCommand::Status(a) => status::run(a),
        ToolCommand::Echo(a) => echo::run(a),
        ToolCommand::Goal(a) => goal::run(a),
        ToolCommand::Replay(a) => replay::run(a),
    }
}
