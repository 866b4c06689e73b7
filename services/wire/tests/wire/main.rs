//! Integration tests of `auv-wire`: check vectors, generic decoder behaviour and properties for
//! every protocol, and protocol-specific values.

mod common;
mod protocols;
mod values;
mod vectors;
