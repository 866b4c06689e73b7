//! The ground link of the AUV stack: MAVLink 2 (common dialect) so that a stock ground station
//! (QGroundControl, MAVProxy, a pymavlink script) sees the vehicle and can command it.
//!
//! - [`config`]: ids, links, rates, the navigation origin (`configs/telemetry.toml`);
//! - [`outbound`]: bus state → HEARTBEAT (MAV_TYPE_SUBMARINE), SYS_STATUS, ATTITUDE,
//!   LOCAL_POSITION_NED, GLOBAL_POSITION_INT, VFR_HUD, NAMED_VALUE_FLOAT, MISSION_CURRENT,
//!   STATUSTEXT;
//! - [`inbound`]: COMMAND_LONG, SET_MODE and the mission protocol → bus commands and plans;
//! - [`params`]: the PARAM protocol over the services' parameter tables;
//! - [`frames`]: MAVLink frames in and out of datagrams, signed (MAVLink 2 message signing);
//! - [`link`]: the UDP transport;
//! - [`stage`]: all of it as one periodic [`auv_runtime::stage::Stage`], which
//!   `src/bin/auv-telemetry.rs` runs on the runtime's host.

pub mod action;
pub mod config;
pub mod frames;
pub mod inbound;
pub mod link;
pub mod outbound;
pub mod params;
pub mod signing;
pub mod stage;
