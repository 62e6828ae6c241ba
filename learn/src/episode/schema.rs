//! vril's own messages in an episode file. Each is encoded as protobuf with its
//! descriptor by foxglove's `Encode` derive (field numbers in declaration order), so any
//! MCAP reader with a protobuf decoder opens it; vril decodes them with prost, whose
//! tags below repeat that order (a round-trip test holds the two together).

/// `p_{t-4:t}` and the gripper state at a tick (topic `/vril/gripper_points`).
#[derive(Clone, PartialEq, foxglove::Encode, prost::Message)]
pub struct GripperHistory {
    /// 10 Hz tick.
    #[prost(uint32, tag = "1")]
    pub tick: u32,
    /// 45 numbers: five ticks of three gripper points (x, y, z, base frame), newest first.
    #[prost(double, repeated, tag = "2")]
    pub history: Vec<f64>,
    /// Whether the gripper is closed.
    #[prost(bool, tag = "3")]
    pub closed: bool,
}

/// The control `u_t = (omega, v, g)` of a tick (topic `/vril/control`).
#[derive(Clone, PartialEq, foxglove::Encode, prost::Message)]
pub struct ControlStep {
    /// 10 Hz tick.
    #[prost(uint32, tag = "1")]
    pub tick: u32,
    /// Angular velocity of the target (rad/s, base frame), 3 numbers.
    #[prost(double, repeated, tag = "2")]
    pub omega: Vec<f64>,
    /// Linear velocity of the target (m/s, base frame), 3 numbers.
    #[prost(double, repeated, tag = "3")]
    pub v: Vec<f64>,
    /// Gripper command: 1 closed, 0 open.
    #[prost(double, tag = "4")]
    pub g: f64,
}

/// Auxiliary labels of a tick (topic `/vril/labels`, paper appendix B). Empty fields do
/// not apply to the task.
#[derive(Clone, PartialEq, foxglove::Encode, prost::Message)]
pub struct AuxLabels {
    /// 10 Hz tick.
    #[prost(uint32, tag = "1")]
    pub tick: u32,
    /// The right gripper's current points `p_t` (9 numbers).
    #[prost(double, repeated, tag = "2")]
    pub gripper_points: Vec<f64>,
    /// The left gripper's current points (9 numbers; plane and cube only).
    #[prost(double, repeated, tag = "3")]
    pub left_gripper_points: Vec<f64>,
}

/// What the safety governor did up to a tick (topic `/vril/governor`), counts since the
/// episode began.
#[derive(Clone, PartialEq, foxglove::Encode, prost::Message)]
pub struct GovernorCounts {
    /// 10 Hz tick.
    #[prost(uint32, tag = "1")]
    pub tick: u32,
    /// Targets rejected as not finite.
    #[prost(uint64, tag = "2")]
    pub rejected_non_finite: u64,
    /// Targets moved onto the reachable workspace.
    #[prost(uint64, tag = "3")]
    pub clamped_to_workspace: u64,
    /// Targets whose translation step was limited.
    #[prost(uint64, tag = "4")]
    pub limited_translation: u64,
    /// Targets whose rotation step was limited.
    #[prost(uint64, tag = "5")]
    pub limited_rotation: u64,
}

/// Who commanded a tick (topic `/vril/control_source`): `scripted`, `person` or
/// `policy`.
#[derive(Clone, PartialEq, foxglove::Encode, prost::Message)]
pub struct ControlSource {
    /// 10 Hz tick.
    #[prost(uint32, tag = "1")]
    pub tick: u32,
    /// `scripted`, `person` or `policy`.
    #[prost(string, tag = "2")]
    pub source: String,
}

/// Labels known once the episode has ended (topic `/vril/final`, one message): the
/// final gripper points `p_T`, never guessed while recording.
#[derive(Clone, PartialEq, foxglove::Encode, prost::Message)]
pub struct FinalLabels {
    /// The episode's last tick `T`.
    #[prost(uint32, tag = "1")]
    pub tick: u32,
    /// `p_T` (9 numbers).
    #[prost(double, repeated, tag = "2")]
    pub gripper_points: Vec<f64>,
}

/// The object's position inferred from the gripper's history (topic
/// `/vril/object_position`, one message a tick, written when the episode ends: pushing,
/// grasp-and-place and grasp-drop-push only). Empty before anything tells where it is.
#[derive(Clone, PartialEq, foxglove::Encode, prost::Message)]
pub struct ObjectPosition {
    /// 10 Hz tick.
    #[prost(uint32, tag = "1")]
    pub tick: u32,
    /// `[x, y, z]` in the base frame, or empty.
    #[prost(double, repeated, tag = "2")]
    pub position: Vec<f64>,
}
