//! MAVLink as fieldpilot speaks it, with no sockets: one message type for the standard and
//! fieldpilot's own messages ([`dialect`]), a datagram codec that never panics and counts
//! what it rejects ([`frame`]) with the checksum of [`crc`], message ids taken from the
//! generated types ([`ids`]), who sends and is addressed ([`MavId`]), PX4's flight modes as one named type used by the simulator
//! and the bridge ([`px4_mode`]), and the builders of the messages several parts send ([`messages`]).
//!
//! Everything above it (`sitl`, `bridge`, `link`) speaks MAVLink through this module;
//! nothing here knows about vehicles, missions or sockets.

pub mod address;
pub mod crc;
pub mod dialect;
pub mod frame;
pub mod ids;
pub mod messages;
pub mod px4_mode;
pub mod tlog;

pub use address::MavId;
pub use dialect::Msg;
pub use px4_mode::{Px4CustomMode, Px4Mode};
