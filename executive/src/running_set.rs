//! What an executive needs of the running process set.

use crate::pacer::PaceError;
use crate::step_control::StepControl;
use poke_contract::*;
use poke_runtime::client::ClientError;

/// Why an operation on the running set failed.
#[derive(Debug, thiserror::Error)]
pub enum SetError {
    /// A process of the set exited (the text names it and how).
    #[error("{0}")]
    Exited(String),
    /// A process of the set sent no heartbeat for longer than the limit
    /// (the text names it, for how long, and whether it is stopped).
    #[error("{0}")]
    Unresponsive(String),
    /// A stop was requested (Ctrl-C, SIGTERM).
    #[error("interrupted")]
    Interrupted,
    /// A request got no reply, or a port failed.
    #[error("{0}")]
    Ipc(String),
    /// A controller request failed.
    #[error("{what}: {source}")]
    Client {
        /// What was asked for.
        what: &'static str,
        /// Why it failed.
        source: ClientError,
    },
    /// The simulator did not reach a permitted tick.
    #[error(transparent)]
    Pace(#[from] PaceError),
    /// A wait ran out of wall time (processes stuck).
    #[error("{what} within {seconds} s of wall time")]
    WallTimeout {
        /// What did not happen.
        what: String,
        /// The limit, s.
        seconds: u64,
    },
    /// The simulator refused an object reset.
    #[error("the simulator refused the object reset to {pose:?}")]
    ResetRefused {
        /// The pose asked for.
        pose: [f64; 3],
    },
}

/// The running process set as an executive sees it: the simulator's clock
/// (the [`StepControl`] supertrait), the controller's goals and pokes, the
/// object poses perception reports, and the simulation-only object reset.
///
/// The `poke` binary implements it over the set's iceoryx2 ports; a unit
/// test implements it with a script.
pub trait RunningSet: StepControl {
    /// Fails, naming the process, if one of the set has exited, or if a
    /// stop was requested.
    fn check(&mut self) -> Result<(), SetError>;
    /// The next object pose estimate perception published, if any.
    fn receive_pose(&mut self) -> Option<ObjectPoseEstimate>;
    /// The next status of any poke, if any.
    fn receive_poke_status(&mut self) -> Option<PokeStatus>;
    /// Sends a poke request and waits for the controller's reply.
    fn send_poke(&mut self, req: PokeRequest) -> Result<PokeReply, SetError>;
    /// Asks the controller to end poke `poke_id`'s push now; true if the
    /// request was delivered.
    fn cut_poke(&mut self, poke_id: u64) -> bool;
    /// Simulation only: puts the object at a pose (a person doing it).
    fn reset_object(&mut self, req: SimReset) -> Result<SimResetReply, SetError>;
    /// The controller's latest status (after draining the topic).
    fn controller_status(&mut self) -> Option<ControllerStatus>;
    /// A fresh pusher goal id.
    fn new_goal_id(&mut self) -> u64;
    /// Sends a pusher goal and waits for the controller's acceptance.
    fn send_goal(&mut self, goal: &PusherGoal) -> Result<(), ClientError>;
    /// The outcome of goal `goal_id`, once a status reported it done or aborted.
    fn poll_goal(&mut self, goal_id: u64) -> Option<Result<(), ClientError>>;
}
