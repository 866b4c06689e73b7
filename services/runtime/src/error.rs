//! Errors of the runtime.

use thiserror::Error;

/// What can go wrong talking to the bus.
#[derive(Debug, Error)]
pub enum BusError {
    #[error(
        "invalid domain name {0:?}: use 1-32 characters of a-z, 0-9 and '-' (it becomes the iceoryx2 prefix)"
    )]
    InvalidDomain(String),
    #[error("cannot create the iceoryx2 node {node:?} in domain {domain:?}: {reason}")]
    Node {
        node: String,
        domain: String,
        reason: String,
    },
    #[error(
        "topic `{topic}`: the bus already carries it with a different message layout than this build's \
         `{type_name}` ({size} bytes); the processes were built from different versions of ipc-types. \
         Rebuild them together and restart the stack"
    )]
    SchemaMismatch {
        topic: &'static str,
        type_name: &'static str,
        size: usize,
    },
    #[error("topic `{topic}`: cannot open {what}: {reason}")]
    Open {
        topic: &'static str,
        what: &'static str,
        reason: String,
    },
    #[error("topic `{topic}`: {operation} failed: {reason}")]
    Io {
        topic: &'static str,
        operation: &'static str,
        reason: String,
    },
    #[error("cleaning dead nodes failed: {0}")]
    Cleanup(String),
}

/// What can go wrong starting or running a service process.
#[derive(Debug, Error)]
pub enum RuntimeError {
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error("cannot install the SIGTERM/SIGINT handlers: {0}")]
    Signals(std::io::Error),
    #[error("waiting for input failed: {0}")]
    Wait(std::io::Error),
}
