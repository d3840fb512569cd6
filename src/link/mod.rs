//! The socket shells: `fieldpilot sim`'s UDP server ([`sim_server`]) and `fieldpilot
//! bridge`'s autopilot link ([`bridge_server`]) — the only modules of the library with sockets
//! and a wall clock. They move bytes and keep time; what the bytes mean is `wire`, what is
//! done with them is `sitl` and `bridge`.

pub mod bridge_server;
pub mod fly;
pub mod loopback;
pub mod sim_server;
