//! Service names and quality-of-service settings of every topic and service.
//!
//! A process never builds a service by hand: it calls the function here, so
//! that every participant opens a service with the same settings (iceoryx2
//! refuses to open a service whose settings differ from its creator's).

use crate::messages::*;
use crate::qos::{self, TopicQos};
use core::fmt;
use iceoryx2::node::{Node, NodeView};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe, request_response};

/// The iceoryx2 service flavour the set uses: inter-process, shared memory.
pub type Ipc = ipc::Service;
/// A publish-subscribe service of the contract.
pub type Topic<T> = publish_subscribe::PortFactory<Ipc, T, ()>;
/// An event service of the contract.
pub type Event = event::PortFactory<Ipc>;
/// A request-response service of the contract.
pub type RequestResponse<Req, Resp> = request_response::PortFactory<Ipc, Req, (), Resp, ()>;
/// The camera image topic: `[u8]` pixels with a [`FrameHeader`] user header.
pub type ImageTopic = publish_subscribe::PortFactory<Ipc, [u8], FrameHeader>;

/// `JointState`, hardware → all, every tick.
pub const JOINT_STATE: &str = "poke/hw/joint_state";
/// Event: the hardware published a new `JointState`.
pub const JOINT_STATE_READY: &str = "poke/hw/joint_state_ready";
/// `JointCommand`, rt_control → hardware, every tick.
pub const JOINT_COMMAND: &str = "poke/ctl/joint_command";
/// Event: rt_control published a new `JointCommand`.
pub const JOINT_COMMAND_READY: &str = "poke/ctl/joint_command_ready";
/// Request-response `PusherGoal` → `GoalReply`, clients → rt_control.
pub const PUSHER_GOAL: &str = "poke/ctl/pusher_goal";
/// Request-response `PokeRequest` → `PokeReply`, learner → rt_control.
pub const POKE: &str = "poke/ctl/poke";
/// `PokeStatus`, rt_control → learner, on every phase change.
pub const POKE_STATUS: &str = "poke/ctl/poke_status";
/// `PokeCut`, learner → rt_control: end the running poke's push now.
pub const POKE_CUT: &str = "poke/ctl/poke_cut";
/// `ControllerStatus`, rt_control → all, every `STATUS_PERIOD_TICKS` and on change.
pub const CONTROLLER_STATUS: &str = "poke/ctl/status";
/// Event: rt_control published a `ControllerStatus`.
pub const CONTROLLER_STATUS_READY: &str = "poke/ctl/status_ready";
/// `GroundTruth`, simulator only, every tick. Evaluation code only.
pub const GROUND_TRUTH: &str = "poke/sim/ground_truth";
/// Request-response `SimReset` → `SimResetReply`, simulator only.
pub const SIM_RESET: &str = "poke/sim/reset";
/// `StepPermit`, a client → simulator, lockstep only.
pub const SIM_STEP_PERMIT: &str = "poke/sim/step_permit";
/// Event: a new `StepPermit` was published.
pub const SIM_STEP_PERMIT_READY: &str = "poke/sim/step_permit_ready";
/// `Heartbeat`, every process → launcher, every `HEARTBEAT_PERIOD_NS`.
pub const HEARTBEAT: &str = "poke/health/heartbeat";
/// `TimingStatistics`, each realtime loop's process → tools, 1 Hz.
pub const TIMING_STATISTICS: &str = "poke/health/timing";
/// Camera frames, `[u8]` with `FrameHeader`, camera → perception, camera rate.
pub const CAMERA_IMAGE: &str = "poke/camera/image";
/// Event: a camera frame was published.
pub const CAMERA_IMAGE_READY: &str = "poke/camera/image_ready";
/// `ObjectPoseEstimate`, perception → all, camera rate.
pub const OBJECT_POSE: &str = "poke/perception/object_pose";
/// `PusherEstimate`, perception → all, camera rate.
pub const PUSHER_ESTIMATE: &str = "poke/perception/pusher";
/// `PusherEstimate` of the demonstrator's stick (someone else's pusher, not
/// the robot's), perception → learner, camera rate; published only when
/// perception is configured with a `[demonstrator]` marker.
pub const DEMONSTRATOR_ESTIMATE: &str = "poke/perception/demonstrator";
/// `FrameDone`, perception → simulator (lockstep), recorders: a frame's
/// outputs are all published.
pub const FRAME_DONE: &str = "poke/perception/frame_done";
/// Event: perception published a `FrameDone`.
pub const FRAME_DONE_READY: &str = "poke/perception/frame_done_ready";

/// Every service name of the contract, for tools that list or clean up.
pub const ALL_SERVICES: &[&str] = &[
    JOINT_STATE,
    JOINT_STATE_READY,
    JOINT_COMMAND,
    JOINT_COMMAND_READY,
    PUSHER_GOAL,
    POKE,
    POKE_STATUS,
    POKE_CUT,
    CONTROLLER_STATUS,
    CONTROLLER_STATUS_READY,
    GROUND_TRUTH,
    SIM_RESET,
    SIM_STEP_PERMIT,
    SIM_STEP_PERMIT_READY,
    HEARTBEAT,
    TIMING_STATISTICS,
    CAMERA_IMAGE,
    CAMERA_IMAGE_READY,
    OBJECT_POSE,
    PUSHER_ESTIMATE,
    DEMONSTRATOR_ESTIMATE,
    FRAME_DONE,
    FRAME_DONE_READY,
];

/// A service of the contract could not be opened or created.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceOpenError {
    /// The service name.
    pub service: &'static str,
    /// iceoryx2's error, as text.
    pub reason: String,
}

impl fmt::Display for ServiceOpenError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "cannot open service {:?}: {}", self.service, self.reason)
    }
}

impl std::error::Error for ServiceOpenError {}

fn name(service: &'static str) -> Result<ServiceName, ServiceOpenError> {
    ServiceName::new(service).map_err(|e| ServiceOpenError { service, reason: format!("{e:?}") })
}

/// Retries `open` for up to [`SERVICE_OPEN_RETRY_NS`](crate::timing::SERVICE_OPEN_RETRY_NS):
/// two processes creating the same service at once can see it "hanging in
/// creation" or "being created" for a moment.
fn retry<R, E: fmt::Debug>(service: &'static str, mut open: impl FnMut() -> Result<R, E>) -> Result<R, ServiceOpenError> {
    let start = std::time::Instant::now();
    let limit = std::time::Duration::from_nanos(crate::timing::SERVICE_OPEN_RETRY_NS);
    loop {
        match open() {
            Ok(r) => return Ok(r),
            Err(e) if start.elapsed() < limit => {
                let _ = e;
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            Err(e) => return Err(ServiceOpenError { service, reason: format!("{e:?}") }),
        }
    }
}

fn topic<T: core::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    service: &'static str,
    q: TopicQos,
) -> Result<Topic<T>, ServiceOpenError> {
    let n = name(service)?;
    retry(service, || {
        node.service_builder(&n)
            .publish_subscribe::<T>()
            .max_publishers(q.max_publishers)
            .max_subscribers(q.max_subscribers)
            .max_nodes(q.max_nodes)
            .subscriber_max_buffer_size(q.buffer)
            .subscriber_max_borrowed_samples(q.max_borrowed_samples)
            .history_size(q.history)
            .enable_safe_overflow(q.safe_overflow)
            .open_or_create()
    })
}

fn event_service(node: &Node<Ipc>, service: &'static str) -> Result<Event, ServiceOpenError> {
    let n = name(service)?;
    let q = qos::EVENT;
    retry(service, || {
        node.service_builder(&n)
            .event()
            .max_nodes(q.max_nodes)
            .max_listeners(q.max_listeners)
            .max_notifiers(q.max_notifiers)
            .event_id_max_value(q.event_id_max_value)
            .disable_deadline()
            .disable_notifier_created_event()
            .disable_notifier_dropped_event()
            .disable_notifier_dead_event()
            .open_or_create()
    })
}

fn req_resp<Req, Resp>(
    node: &Node<Ipc>,
    service: &'static str,
) -> Result<RequestResponse<Req, Resp>, ServiceOpenError>
where
    Req: core::fmt::Debug + ZeroCopySend + 'static,
    Resp: core::fmt::Debug + ZeroCopySend + 'static,
{
    let n = name(service)?;
    let q = qos::REQUEST_RESPONSE;
    retry(service, || {
        node.service_builder(&n)
            .request_response::<Req, Resp>()
            .max_nodes(q.max_nodes)
            .max_clients(q.max_clients)
            .max_servers(q.max_servers)
            .max_active_requests_per_client(q.max_active_requests_per_client)
            .max_response_buffer_size(q.max_response_buffer_size)
            .max_loaned_requests(q.max_loaned_requests)
            .max_borrowed_responses_per_pending_response(q.max_borrowed_responses_per_pending_response)
            .enable_safe_overflow_for_requests(q.safe_overflow_requests)
            .enable_safe_overflow_for_responses(q.safe_overflow_responses)
            .enable_fire_and_forget_requests(q.fire_and_forget)
            .open_or_create()
    })
}

/// [`JOINT_STATE`], settings [`qos::JOINT_STATE`].
pub fn joint_state(node: &Node<Ipc>) -> Result<Topic<JointState>, ServiceOpenError> {
    topic(node, JOINT_STATE, qos::JOINT_STATE)
}
/// [`JOINT_STATE_READY`], settings [`qos::EVENT`].
pub fn joint_state_ready(node: &Node<Ipc>) -> Result<Event, ServiceOpenError> {
    event_service(node, JOINT_STATE_READY)
}
/// [`JOINT_COMMAND`], settings [`qos::JOINT_COMMAND`].
pub fn joint_command(node: &Node<Ipc>) -> Result<Topic<JointCommand>, ServiceOpenError> {
    topic(node, JOINT_COMMAND, qos::JOINT_COMMAND)
}
/// [`JOINT_COMMAND_READY`], settings [`qos::EVENT`].
pub fn joint_command_ready(node: &Node<Ipc>) -> Result<Event, ServiceOpenError> {
    event_service(node, JOINT_COMMAND_READY)
}
/// [`PUSHER_GOAL`], settings [`qos::REQUEST_RESPONSE`].
pub fn pusher_goal(node: &Node<Ipc>) -> Result<RequestResponse<PusherGoal, GoalReply>, ServiceOpenError> {
    req_resp(node, PUSHER_GOAL)
}
/// [`POKE`], settings [`qos::REQUEST_RESPONSE`].
pub fn poke(node: &Node<Ipc>) -> Result<RequestResponse<PokeRequest, PokeReply>, ServiceOpenError> {
    req_resp(node, POKE)
}
/// [`POKE_STATUS`], settings [`qos::POKE_STATUS`].
pub fn poke_status(node: &Node<Ipc>) -> Result<Topic<PokeStatus>, ServiceOpenError> {
    topic(node, POKE_STATUS, qos::POKE_STATUS)
}
/// [`POKE_CUT`], settings [`qos::POKE_CUT`].
pub fn poke_cut(node: &Node<Ipc>) -> Result<Topic<PokeCut>, ServiceOpenError> {
    topic(node, POKE_CUT, qos::POKE_CUT)
}
/// [`CONTROLLER_STATUS`], settings [`qos::CONTROLLER_STATUS`].
pub fn controller_status(node: &Node<Ipc>) -> Result<Topic<ControllerStatus>, ServiceOpenError> {
    topic(node, CONTROLLER_STATUS, qos::CONTROLLER_STATUS)
}
/// [`CONTROLLER_STATUS_READY`], settings [`qos::EVENT`].
pub fn controller_status_ready(node: &Node<Ipc>) -> Result<Event, ServiceOpenError> {
    event_service(node, CONTROLLER_STATUS_READY)
}
/// [`GROUND_TRUTH`], settings [`qos::GROUND_TRUTH`].
pub fn ground_truth(node: &Node<Ipc>) -> Result<Topic<GroundTruth>, ServiceOpenError> {
    topic(node, GROUND_TRUTH, qos::GROUND_TRUTH)
}
/// [`SIM_RESET`], settings [`qos::REQUEST_RESPONSE`].
pub fn sim_reset(node: &Node<Ipc>) -> Result<RequestResponse<SimReset, SimResetReply>, ServiceOpenError> {
    req_resp(node, SIM_RESET)
}
/// [`SIM_STEP_PERMIT`], settings [`qos::SIM_STEP_PERMIT`].
pub fn sim_step_permit(node: &Node<Ipc>) -> Result<Topic<StepPermit>, ServiceOpenError> {
    topic(node, SIM_STEP_PERMIT, qos::SIM_STEP_PERMIT)
}
/// [`SIM_STEP_PERMIT_READY`], settings [`qos::EVENT`].
pub fn sim_step_permit_ready(node: &Node<Ipc>) -> Result<Event, ServiceOpenError> {
    event_service(node, SIM_STEP_PERMIT_READY)
}
/// [`HEARTBEAT`], settings [`qos::HEARTBEAT`].
pub fn heartbeat(node: &Node<Ipc>) -> Result<Topic<Heartbeat>, ServiceOpenError> {
    topic(node, HEARTBEAT, qos::HEARTBEAT)
}
/// [`TIMING_STATISTICS`], settings [`qos::TIMING_STATISTICS`].
pub fn timing_statistics(node: &Node<Ipc>) -> Result<Topic<TimingStatistics>, ServiceOpenError> {
    topic(node, TIMING_STATISTICS, qos::TIMING_STATISTICS)
}
/// [`CAMERA_IMAGE`], settings [`qos::CAMERA_IMAGE`]: pixels as a `[u8]`
/// slice with a [`FrameHeader`] user header.
pub fn camera_image(node: &Node<Ipc>) -> Result<ImageTopic, ServiceOpenError> {
    let n = name(CAMERA_IMAGE)?;
    let q = qos::CAMERA_IMAGE;
    retry(CAMERA_IMAGE, || {
        node.service_builder(&n)
            .publish_subscribe::<[u8]>()
            .user_header::<FrameHeader>()
            .max_publishers(q.max_publishers)
            .max_subscribers(q.max_subscribers)
            .max_nodes(q.max_nodes)
            .subscriber_max_buffer_size(q.buffer)
            .subscriber_max_borrowed_samples(q.max_borrowed_samples)
            .history_size(q.history)
            .enable_safe_overflow(q.safe_overflow)
            .open_or_create()
    })
}
/// [`CAMERA_IMAGE_READY`], settings [`qos::EVENT`].
pub fn camera_image_ready(node: &Node<Ipc>) -> Result<Event, ServiceOpenError> {
    event_service(node, CAMERA_IMAGE_READY)
}
/// [`OBJECT_POSE`], settings [`qos::OBJECT_POSE`].
pub fn object_pose(node: &Node<Ipc>) -> Result<Topic<ObjectPoseEstimate>, ServiceOpenError> {
    topic(node, OBJECT_POSE, qos::OBJECT_POSE)
}
/// [`PUSHER_ESTIMATE`], settings [`qos::PUSHER_ESTIMATE`].
pub fn pusher_estimate(node: &Node<Ipc>) -> Result<Topic<PusherEstimate>, ServiceOpenError> {
    topic(node, PUSHER_ESTIMATE, qos::PUSHER_ESTIMATE)
}
/// [`DEMONSTRATOR_ESTIMATE`], settings [`qos::DEMONSTRATOR_ESTIMATE`].
pub fn demonstrator_estimate(node: &Node<Ipc>) -> Result<Topic<PusherEstimate>, ServiceOpenError> {
    topic(node, DEMONSTRATOR_ESTIMATE, qos::DEMONSTRATOR_ESTIMATE)
}
/// [`FRAME_DONE`], settings [`qos::FRAME_DONE`].
pub fn frame_done(node: &Node<Ipc>) -> Result<Topic<FrameDone>, ServiceOpenError> {
    topic(node, FRAME_DONE, qos::FRAME_DONE)
}
/// [`FRAME_DONE_READY`], settings [`qos::EVENT`].
pub fn frame_done_ready(node: &Node<Ipc>) -> Result<Event, ServiceOpenError> {
    event_service(node, FRAME_DONE_READY)
}

/// Creates a node in `domain` with a name like `rt_control` or `rt_control.io`.
///
/// The node does not install iceoryx2's own SIGINT/SIGTERM handler: each
/// process handles termination itself, so that shutdown is orderly.
pub fn create_node(domain: &crate::Domain, node_name: &str) -> Result<Node<Ipc>, ServiceOpenError> {
    let config = domain.config();
    let node_name_v = NodeName::new(node_name)
        .map_err(|e| ServiceOpenError { service: "node", reason: format!("{node_name:?}: {e:?}") })?;
    NodeBuilder::new()
        .name(&node_name_v)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| ServiceOpenError { service: "node", reason: format!("{e:?}") })
}

/// The node names of the set's processes (and of a launcher) that mark a
/// domain as in use by a running set: see [`running_set_nodes`].
pub const SET_NODE_NAMES: &[&str] = &["poke", "rt_control", "rt_control.io", "sim_robot", "sim_robot.camera", "hardware", "perception", "learner"];

/// The live nodes of `domain` that belong to a running set (named as in
/// [`SET_NODE_NAMES`]) of a process other than this one, as
/// `(node name, pid)`: a launcher refuses to start a second set there.
/// Nodes of tools and tests (other names) do not count.
pub fn running_set_nodes(domain: &crate::Domain) -> Vec<(String, i32)> {
    let config = domain.config();
    let own = std::process::id() as i32;
    let mut found = Vec::new();
    let _ = Node::<Ipc>::list(&config, |state| {
        if let NodeState::Alive(view) = state {
            if let Some(d) = view.details() {
                let pid = d.process_id().value();
                if pid != own && SET_NODE_NAMES.contains(&d.name().as_str()) {
                    found.push((d.name().as_str().to_string(), pid));
                }
            }
        }
        CallbackProgression::Continue
    });
    found
}

/// Removes the resources of dead nodes of `domain` (left by a crashed run).
/// Returns (cleaned, failed) node counts.
pub fn cleanup_dead_nodes(domain: &crate::Domain) -> (usize, usize) {
    let config = domain.config();
    let mut cleaned = 0;
    let mut failed = 0;
    let _ = Node::<Ipc>::list(&config, |state| {
        if let NodeState::Dead(view) = state {
            match view.try_remove_stale_resources() {
                Ok(_) => cleaned += 1,
                Err(_) => failed += 1,
            }
        }
        CallbackProgression::Continue
    });
    (cleaned, failed)
}

/// Cleans the dead nodes of `domain`, then removes its global segment if no
/// node is left ([`cleanup_dead_nodes`], [`remove_domain_if_unused`]): what
/// is left to do once every process of the domain has exited. Returns the
/// number of dead nodes cleaned.
pub fn release_domain(domain: &crate::Domain) -> usize {
    let (cleaned, _) = cleanup_dead_nodes(domain);
    remove_domain_if_unused(domain);
    cleaned
}

/// Removes the domain's last persistent resource, iceoryx2's global node
/// counter segment, if no node of any state is left in `domain`. Returns
/// true if the domain is now empty. Call it after every process of the
/// domain has exited (the launcher does, after reaping its children).
pub fn remove_domain_if_unused(domain: &crate::Domain) -> bool {
    let config = domain.config();
    let mut nodes = 0usize;
    let _ = Node::<Ipc>::list(&config, |_| {
        nodes += 1;
        CallbackProgression::Continue
    });
    if nodes > 0 {
        return false;
    }
    // SAFETY: no node exists in this domain, so no process uses the segment.
    let _ = unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Ipc>(&config) };
    true
}
