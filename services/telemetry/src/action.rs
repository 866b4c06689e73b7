//! What the link's pure logic ([`crate::inbound`], [`crate::params`]) asks of the process
//! shell: a leaf module both use.

use ipc_types::{Abort, Command, MissionPlan};
use mavlink::dialects::common::MavMessage;

/// What a received message asks of the shell.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Send this to the ground station.
    Reply(MavMessage),
    Command(Command),
    Abort(Abort),
    /// A whole uploaded mission (or an empty one: cleared).
    Plan(Box<MissionPlan>),
    /// Not obeyed: not from the ground station, or not for this vehicle; counted and logged.
    Refused(String),
    /// Something the operator should know (logged, and sent as a STATUSTEXT).
    Notice(String),
    /// A parameter change for its owner (PARAM_SET).
    ParamSet(ipc_types::ParamSet),
}
