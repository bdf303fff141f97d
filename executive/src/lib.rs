//! The executives of the poke stack: what decides, pose by pose, where the
//! robot pokes next. The exploration [`Campaign`] (paper Sec. IV), the
//! [`TaskRun`] that pushes an object along waypoints (paper Sec. V), and the
//! poking [`Session`] they share: waits for a settled pose, parking the
//! pusher out of the camera's view, following a poke and measuring its
//! response, pacing a lockstep simulator.
//!
//! They talk to the process set only through the [`RunningSet`] trait: the
//! `poke` binary implements it over iceoryx2 ports, unit tests with a
//! scripted set.

pub mod campaign;
pub mod ctx;
pub mod pacer;
pub mod pose_stream;
pub mod realtime_clock;
pub mod region;
pub mod running_set;
pub mod session;
pub mod step_control;
pub mod task_metrics;
pub mod task_result;
pub mod task_run;
pub mod tool_setups;
pub mod truth_log;
pub mod truth_recorder;

pub use campaign::{Campaign, CampaignError, CampaignOptions, ExploreSummary};
pub use ctx::{Ctx, MAX_STALE_RETRIES};
pub use pacer::{Pacer, DEFAULT_FRAME_TICKS};
pub use pose_stream::PoseStream;
pub use region::Region;
pub use running_set::{RunningSet, SetError};
pub use realtime_clock::RealtimeClock;
pub use session::{ByHand, Outcome, Session, PLACED_LINE, PLACE_REQUEST};
pub use step_control::StepControl;
pub use task_metrics::{TaskMetrics, TruthSample};
pub use task_result::{TaskPoke, TaskResult};
pub use task_run::{Evaluation, TaskError, TaskRunOptions, TaskRun};
pub use tool_setups::{tool_setups, SetupError};
pub use truth_log::TruthLog;
pub use truth_recorder::TruthRecorder;
