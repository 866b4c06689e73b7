//! The flight recorder of the AUV stack.
//!
//! - [`tap`]: subscribers on every topic of a domain that drain into a time-ordered batch;
//! - [`writer`]: MCAP files, one JSON channel per topic with the message type's JSON Schema
//!   (Foxglove and PlotJuggler open them as they are), LZ4 chunks, rotation, crash safety;
//! - [`reader`]: reading a recording back, also one cut short by a SIGKILL (`auv replay`).
//!
//! The process shell is `src/bin/auv-recorder.rs`.

pub mod reader;
pub mod tap;
pub mod writer;

pub use reader::{Contents, ReadError, RecordedMessage, Recording};
pub use writer::{ChannelSpec, LogOptions, McapLog, WriteError};
