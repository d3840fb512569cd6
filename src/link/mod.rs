//! MAVLink on the wire: one message type for the standard and fieldpilot's messages
//! ([`dialect`]), and a datagram codec that never panics and counts what it rejects
//! ([`frame`]), and the UDP shell of `fieldpilot sim` ([`sim_server`]) — the only module
//! of the library with sockets and a wall clock.

pub mod bridge_server;
pub mod dialect;
pub mod frame;
pub mod sim_server;

pub use dialect::Msg;
