//! The quadrotor: parameters from a vehicle file, the motor model (Eq. 4), the mixer
//! (Eq. 5) and the rigid-body dynamics (Eq. 3), stepped one vehicle at a time or four per
//! call ([`lanes`]).

mod dynamics;
pub mod lanes;
mod mixer;
mod motor;
mod params;

pub use dynamics::{AirLoad, Quadrotor, RigidBodyState};
pub use mixer::{Mixer, Wrench};
pub use motor::{MotorCommand, NonFiniteCommand, rotor_acceleration};
pub use params::{AeroParams, BodyParams, CF2X_TOML, MotorParams, MotorPlacement, RotorParams, VehicleParams};

#[cfg(test)]
mod tests;
