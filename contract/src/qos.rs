//! The quality-of-service settings of every service, each defined once.
//!
//! [`services`](crate::services) creates every service with these values and
//! sets every setting iceoryx2 keeps in a service's static configuration
//! explicitly, so a service is the same whichever participant (a Rust
//! process, a Python or C++ bridge) creates it, and a participant that
//! opens a service created with less fails instead of running with it.
//! CONTRACT.md ("Quality of service") lists the same values; a test
//! (`contract/tests/layout.rs`) opens every service and checks both.

/// Settings of a publish-subscribe service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicQos {
    /// Samples a subscriber's queue holds (`subscriber_max_buffer_size`).
    pub buffer: usize,
    /// Samples a new subscriber receives from before it connected (`history_size`).
    pub history: usize,
    /// Publishers the service admits.
    pub max_publishers: usize,
    /// Subscribers the service admits.
    pub max_subscribers: usize,
    /// Nodes that may hold the service open at once.
    pub max_nodes: usize,
    /// Samples one subscriber may hold borrowed at once.
    pub max_borrowed_samples: usize,
    /// A full subscriber queue drops its oldest sample; the publisher never blocks.
    pub safe_overflow: bool,
}

/// Settings of an event service. No deadline, and no notifier-created,
/// -dropped or -dead events.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EventQos {
    /// Listeners the service admits.
    pub max_listeners: usize,
    /// Notifiers the service admits.
    pub max_notifiers: usize,
    /// Nodes that may hold the service open at once.
    pub max_nodes: usize,
    /// Largest event id; the contract notifies the default id 0 only.
    pub event_id_max_value: usize,
}

/// Settings of a request-response service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RequestResponseQos {
    /// Servers the service admits.
    pub max_servers: usize,
    /// Clients the service admits.
    pub max_clients: usize,
    /// Nodes that may hold the service open at once.
    pub max_nodes: usize,
    /// Requests one client may have in flight at once.
    pub max_active_requests_per_client: usize,
    /// Responses queued per pending request.
    pub max_response_buffer_size: usize,
    /// Requests one client may have loaned (not yet sent) at once.
    pub max_loaned_requests: usize,
    /// Responses of one pending request a client may hold borrowed at once.
    pub max_borrowed_responses_per_pending_response: usize,
    /// A full server queue drops its oldest request.
    pub safe_overflow_requests: bool,
    /// A full response queue drops its oldest response.
    pub safe_overflow_responses: bool,
    /// A client may send a request and drop it without awaiting a response.
    pub fire_and_forget: bool,
}

/// Nodes on any service: every process has at most two nodes, and tests
/// and tools add their own.
pub const MAX_NODES: usize = 32;
/// Subscribers of every topic but the camera image.
pub const MAX_SUBSCRIBERS: usize = 16;
/// Samples a subscriber may hold borrowed at once, on every topic.
pub const MAX_BORROWED_SAMPLES: usize = 2;

const fn topic(buffer: usize, history: usize, max_publishers: usize) -> TopicQos {
    TopicQos {
        buffer,
        history,
        max_publishers,
        max_subscribers: MAX_SUBSCRIBERS,
        max_nodes: MAX_NODES,
        max_borrowed_samples: MAX_BORROWED_SAMPLES,
        safe_overflow: true,
    }
}

/// Every event service.
pub const EVENT: EventQos = EventQos { max_listeners: 16, max_notifiers: 16, max_nodes: MAX_NODES, event_id_max_value: 255 };

/// Every request-response service.
pub const REQUEST_RESPONSE: RequestResponseQos = RequestResponseQos {
    max_servers: 1,
    max_clients: 16,
    max_nodes: MAX_NODES,
    max_active_requests_per_client: 4,
    max_response_buffer_size: 4,
    max_loaned_requests: 2,
    max_borrowed_responses_per_pending_response: 2,
    safe_overflow_requests: true,
    safe_overflow_responses: true,
    fire_and_forget: true,
};

/// `poke/hw/joint_state`: 128 states (128 ms): perception pairs a frame with
/// the arm at its exposure, and a frame arrives up to a frame period after
/// it (cameras down to 8 Hz); history 1 (a late subscriber gets the last state).
pub const JOINT_STATE: TopicQos = topic(128, 1, 1);
/// `poke/ctl/joint_command`: no history (a stale command must not be
/// replayed); two publishers (the controller and a test or tool).
pub const JOINT_COMMAND: TopicQos = topic(4, 0, 2);
/// `poke/ctl/poke_status`.
pub const POKE_STATUS: TopicQos = topic(64, 1, 1);
/// `poke/ctl/poke_cut`: no history (a cut is for the push running now).
pub const POKE_CUT: TopicQos = topic(8, 0, 4);
/// `poke/ctl/status`.
pub const CONTROLLER_STATUS: TopicQos = topic(64, 1, 1);
/// `poke/sim/ground_truth`: 2 s of ticks, so that an evaluation thread
/// starved for a while loses no sample.
pub const GROUND_TRUTH: TopicQos = topic(2048, 1, 1);
/// `poke/sim/step_permit`: history 1 (a simulator that starts later still
/// gets the permit).
pub const SIM_STEP_PERMIT: TopicQos = topic(8, 1, 4);
/// `poke/health/heartbeat`: one publisher per process.
pub const HEARTBEAT: TopicQos = topic(64, 0, 16);
/// `poke/health/timing`: one publisher per process; history 1, so a tool
/// that connects gets each process's latest statistics.
pub const TIMING_STATISTICS: TopicQos = topic(16, 1, 16);
/// `poke/camera/image`: two frames, no history, one camera, 8 subscribers.
pub const CAMERA_IMAGE: TopicQos = TopicQos { max_subscribers: 8, ..topic(2, 0, 1) };
/// `poke/perception/object_pose`.
pub const OBJECT_POSE: TopicQos = topic(64, 1, 1);
/// `poke/perception/pusher`.
pub const PUSHER_ESTIMATE: TopicQos = topic(64, 1, 1);
/// `poke/perception/demonstrator`.
pub const DEMONSTRATOR_ESTIMATE: TopicQos = topic(64, 1, 1);
/// `poke/perception/frame_done`: no history (a late subscriber must not
/// take an old frame's completion for a new one's).
pub const FRAME_DONE: TopicQos = topic(64, 0, 1);
