//! The publish-subscribe topics of the contract that the tools read, and a
//! dispatch from a topic to its message type.

use crate::json_message::JsonMessage;
use iceoryx2::node::Node;
use iceoryx2::prelude::ZeroCopySend;
use poke_contract::services::{self, Ipc, ServiceOpenError};

/// A publish-subscribe topic of the contract.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    /// `poke/hw/joint_state`
    JointState,
    /// `poke/ctl/joint_command`
    JointCommand,
    /// `poke/ctl/status`
    ControllerStatus,
    /// `poke/ctl/poke_status`
    PokeStatus,
    /// `poke/ctl/poke_cut`
    PokeCut,
    /// `poke/perception/object_pose`
    ObjectPose,
    /// `poke/perception/pusher`
    PusherEstimate,
    /// `poke/perception/demonstrator`
    Demonstrator,
    /// `poke/perception/frame_done`
    FrameDone,
    /// `poke/health/heartbeat`
    Heartbeat,
    /// `poke/sim/ground_truth`
    GroundTruth,
    /// `poke/sim/step_permit`
    StepPermit,
    /// `poke/camera/image`
    CameraImage,
}

/// A topic name that is not one of [`Topic::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown topic {name:?}; allowed: {allowed}")]
pub struct UnknownTopic {
    /// The name given.
    pub name: String,
    /// The names allowed.
    pub allowed: String,
}

impl Topic {
    /// Every topic.
    pub const ALL: [Topic; 13] = [
        Topic::JointState,
        Topic::JointCommand,
        Topic::ControllerStatus,
        Topic::PokeStatus,
        Topic::PokeCut,
        Topic::ObjectPose,
        Topic::PusherEstimate,
        Topic::Demonstrator,
        Topic::FrameDone,
        Topic::Heartbeat,
        Topic::GroundTruth,
        Topic::StepPermit,
        Topic::CameraImage,
    ];

    /// The service name.
    pub fn name(self) -> &'static str {
        use poke_contract::services as s;
        match self {
            Topic::JointState => s::JOINT_STATE,
            Topic::JointCommand => s::JOINT_COMMAND,
            Topic::ControllerStatus => s::CONTROLLER_STATUS,
            Topic::PokeStatus => s::POKE_STATUS,
            Topic::PokeCut => s::POKE_CUT,
            Topic::ObjectPose => s::OBJECT_POSE,
            Topic::PusherEstimate => s::PUSHER_ESTIMATE,
            Topic::Demonstrator => s::DEMONSTRATOR_ESTIMATE,
            Topic::FrameDone => s::FRAME_DONE,
            Topic::Heartbeat => s::HEARTBEAT,
            Topic::GroundTruth => s::GROUND_TRUTH,
            Topic::StepPermit => s::SIM_STEP_PERMIT,
            Topic::CameraImage => s::CAMERA_IMAGE,
        }
    }

    /// The topic of a service name (`poke/hw/joint_state`) or of its last
    /// part (`joint_state`).
    pub fn parse(name: &str) -> Result<Topic, UnknownTopic> {
        Topic::ALL
            .iter()
            .copied()
            .find(|t| t.name() == name || t.name().rsplit('/').next() == Some(name))
            .ok_or_else(|| UnknownTopic {
                name: name.into(),
                allowed: Topic::ALL.iter().map(|t| t.name()).collect::<Vec<_>>().join(", "),
            })
    }
}

/// Opens a topic's service on a node (a function of `poke_contract::services`).
pub type Opener<M> = fn(&Node<Ipc>) -> Result<services::Topic<M>, ServiceOpenError>;

/// What to do with a topic, generic over its message type.
pub trait TopicHandler {
    /// The result.
    type Output;
    /// A topic of fixed-size messages `M`.
    fn message<M>(&mut self, topic: Topic, open: Opener<M>) -> Self::Output
    where
        M: JsonMessage + core::fmt::Debug + ZeroCopySend + 'static;
    /// The camera topic (`[u8]` with a `FrameHeader`).
    fn image(&mut self, topic: Topic) -> Self::Output;
}

/// Calls `handler` with the message type of `topic`.
pub fn dispatch<H: TopicHandler>(topic: Topic, handler: &mut H) -> H::Output {
    use poke_contract::services as s;
    match topic {
        Topic::JointState => handler.message(topic, s::joint_state),
        Topic::JointCommand => handler.message(topic, s::joint_command),
        Topic::ControllerStatus => handler.message(topic, s::controller_status),
        Topic::PokeStatus => handler.message(topic, s::poke_status),
        Topic::PokeCut => handler.message(topic, s::poke_cut),
        Topic::ObjectPose => handler.message(topic, s::object_pose),
        Topic::PusherEstimate => handler.message(topic, s::pusher_estimate),
        Topic::Demonstrator => handler.message(topic, s::demonstrator_estimate),
        Topic::FrameDone => handler.message(topic, s::frame_done),
        Topic::Heartbeat => handler.message(topic, s::heartbeat),
        Topic::GroundTruth => handler.message(topic, s::ground_truth),
        Topic::StepPermit => handler.message(topic, s::sim_step_permit),
        Topic::CameraImage => handler.image(topic),
    }
}

/// True if the publish-subscribe service `name` exists in the node's domain
/// (a tool opens only services that exist: opening creates a missing one).
pub fn exists(node: &Node<Ipc>, name: &str) -> bool {
    use iceoryx2::prelude::ServiceName;
    use iceoryx2::service::Service as _;
    let Ok(n) = ServiceName::new(name) else { return false };
    Ipc::does_exist(&n, node.config(), iceoryx2::service::messaging_pattern::MessagingPattern::PublishSubscribe)
        .unwrap_or(false)
}
