//! Missions, shared by the simulator (which stores and flies them), the bridge (which
//! downloads and flies them with avoidance) and the tools: mission items as the MAVLink
//! mission protocol carries them (MISSION_ITEM_INT), checked the way an autopilot checks an
//! upload; geodesy between a local frame and latitude/longitude ([`geo`]); and the two file
//! formats ground stations use, QGC `.plan` (JSON) and QGC WPL 110 ([`files`]). Commands and
//! frames are their MAVLink numbers.

pub mod files;
pub mod geo;

use crate::wire::dialect::std_msgs as m;
pub use files::{Plan, PlanError, parse_plan, parse_wpl, write_plan, write_wpl};
pub use geo::{Geo, PX4_SITL_HOME};

/// MAV_CMD numbers this simulator flies.
pub mod cmd {
    /// MAV_CMD_NAV_WAYPOINT: p1 hold (s), p2 acceptance radius (m), p4 yaw (deg), x/y/z.
    pub const NAV_WAYPOINT: u16 = 16;
    /// MAV_CMD_NAV_RETURN_TO_LAUNCH.
    pub const NAV_RETURN_TO_LAUNCH: u16 = 20;
    /// MAV_CMD_NAV_LAND: x/y where to land (0/NaN = here).
    pub const NAV_LAND: u16 = 21;
    /// MAV_CMD_NAV_TAKEOFF: z = altitude.
    pub const NAV_TAKEOFF: u16 = 22;
    /// MAV_CMD_DO_CHANGE_SPEED: p2 = speed (m/s; −1 = no change).
    pub const DO_CHANGE_SPEED: u16 = 178;
}

/// MAV_FRAME numbers accepted in missions.
pub mod frame {
    /// MAV_FRAME_GLOBAL: altitude above mean sea level.
    pub const GLOBAL: u8 = 0;
    /// MAV_FRAME_MISSION: for commands without a position (DO_*).
    pub const MISSION: u8 = 2;
    /// MAV_FRAME_GLOBAL_RELATIVE_ALT: altitude above home.
    pub const GLOBAL_RELATIVE_ALT: u8 = 3;
    /// MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (superseded, still sent by MAVSDK).
    pub const GLOBAL_RELATIVE_ALT_INT: u8 = 6;
}

/// Most items accepted in one mission (a MISSION_COUNT above it gets MAV_MISSION_NO_SPACE).
pub const MAX_ITEMS: u16 = 1000;

/// One mission item, MISSION_ITEM_INT's fields.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionItem {
    /// MAV_CMD.
    pub command: u16,
    /// MAV_FRAME.
    pub frame: u8,
    /// param1..param4.
    pub params: [f32; 4],
    /// Latitude (degE7) or local x.
    pub x: i32,
    /// Longitude (degE7) or local y.
    pub y: i32,
    /// Altitude (m), per `frame`.
    pub z: f32,
    /// Continue automatically to the next item.
    pub autocontinue: bool,
}

/// Why an item was refused, as MAV_MISSION_RESULT values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ItemError {
    /// MAV_MISSION_UNSUPPORTED_FRAME (2).
    UnsupportedFrame,
    /// MAV_MISSION_UNSUPPORTED (3): a command this vehicle does not fly.
    Unsupported,
    /// MAV_MISSION_INVALID_PARAM1 (6)…4 (9) by index 0–3.
    InvalidParam(u8),
    /// MAV_MISSION_INVALID_PARAM5_X (10).
    InvalidX,
    /// MAV_MISSION_INVALID_PARAM6_Y (11).
    InvalidY,
    /// MAV_MISSION_INVALID_PARAM7 (12).
    InvalidZ,
}

impl ItemError {
    /// The MAV_MISSION_RESULT number.
    pub fn code(&self) -> u8 {
        match self {
            Self::UnsupportedFrame => 2,
            Self::Unsupported => 3,
            Self::InvalidParam(k) => 6 + k,
            Self::InvalidX => 10,
            Self::InvalidY => 11,
            Self::InvalidZ => 12,
        }
    }
}

impl std::fmt::Display for ItemError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::UnsupportedFrame => write!(f, "unsupported frame"),
            Self::Unsupported => write!(f, "unsupported command"),
            Self::InvalidParam(k) => write!(f, "invalid param{}", k + 1),
            Self::InvalidX => write!(f, "invalid latitude"),
            Self::InvalidY => write!(f, "invalid longitude"),
            Self::InvalidZ => write!(f, "invalid altitude"),
        }
    }
}

fn has_position(command: u16) -> bool {
    matches!(command, cmd::NAV_WAYPOINT | cmd::NAV_LAND | cmd::NAV_TAKEOFF)
}

impl MissionItem {
    /// Checks the item as an upload is checked: a command this vehicle flies, a frame it
    /// understands, finite parameters where they matter, latitude/longitude in range.
    ///
    /// # Errors
    /// The [`ItemError`] the MISSION_ACK carries.
    pub fn validate(&self) -> Result<(), ItemError> {
        let known = matches!(
            self.command,
            cmd::NAV_WAYPOINT | cmd::NAV_RETURN_TO_LAUNCH | cmd::NAV_LAND | cmd::NAV_TAKEOFF | cmd::DO_CHANGE_SPEED
        );
        if !known {
            return Err(ItemError::Unsupported);
        }
        let global = matches!(self.frame, frame::GLOBAL | frame::GLOBAL_RELATIVE_ALT | frame::GLOBAL_RELATIVE_ALT_INT);
        if has_position(self.command) && !global {
            return Err(ItemError::UnsupportedFrame);
        }
        if !(has_position(self.command) || global || self.frame == frame::MISSION) {
            return Err(ItemError::UnsupportedFrame);
        }
        // NaN means "unset" for param3/param4 in MAVLink; hold time and radius must be
        // numbers where a waypoint uses them.
        if self.command == cmd::NAV_WAYPOINT {
            for k in 0..2u8 {
                let p = self.params[usize::from(k)];
                if !(p.is_nan() || p.is_finite() && p >= 0.0) {
                    return Err(ItemError::InvalidParam(k));
                }
            }
        }
        if self.command == cmd::DO_CHANGE_SPEED && !(self.params[1].is_finite()) {
            return Err(ItemError::InvalidParam(1));
        }
        if self.params.iter().any(|p| p.is_infinite()) {
            let k = self.params.iter().position(|p| p.is_infinite()).unwrap_or(0);
            return Err(ItemError::InvalidParam(k as u8));
        }
        if has_position(self.command) {
            let land_here = self.command == cmd::NAV_LAND && self.x == 0 && self.y == 0;
            if !land_here && !(-900_000_000..=900_000_000).contains(&self.x) {
                return Err(ItemError::InvalidX);
            }
            if !land_here && !(-1_800_000_000..=1_800_000_000).contains(&self.y) {
                return Err(ItemError::InvalidY);
            }
            if !self.z.is_finite() {
                return Err(ItemError::InvalidZ);
            }
        }
        Ok(())
    }
}

impl From<&m::MISSION_ITEM_INT_DATA> for MissionItem {
    fn from(d: &m::MISSION_ITEM_INT_DATA) -> Self {
        Self {
            command: d.command as u16,
            frame: d.frame as u8,
            params: [d.param1, d.param2, d.param3, d.param4],
            x: d.x,
            y: d.y,
            z: d.z,
            autocontinue: d.autocontinue != 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wp(lat: f64, lon: f64, alt: f32) -> MissionItem {
        MissionItem {
            command: cmd::NAV_WAYPOINT,
            frame: frame::GLOBAL_RELATIVE_ALT,
            params: [0.0, 0.3, 0.0, f32::NAN],
            x: (lat * 1e7).round() as i32,
            y: (lon * 1e7).round() as i32,
            z: alt,
            autocontinue: true,
        }
    }

    #[test]
    fn item_checks_give_the_mission_ack_codes() {
        let ok = wp(47.0, 8.0, 2.0);
        assert_eq!(ok.validate(), Ok(()));
        assert_eq!(MissionItem { frame: 1, ..ok }.validate().unwrap_err().code(), 2);
        assert_eq!(MissionItem { command: 31000, ..ok }.validate().unwrap_err().code(), 3);
        assert_eq!(MissionItem { x: 950_000_000, ..ok }.validate().unwrap_err().code(), 10);
        assert_eq!(MissionItem { y: -1_900_000_000, ..ok }.validate().unwrap_err().code(), 11);
        assert_eq!(MissionItem { z: f32::NAN, ..ok }.validate().unwrap_err().code(), 12);
        assert_eq!(MissionItem { params: [-1.0, 0.0, 0.0, 0.0], ..ok }.validate().unwrap_err().code(), 6);
        let speed = MissionItem {
            command: cmd::DO_CHANGE_SPEED,
            frame: frame::MISSION,
            params: [1.0, 2.0, -1.0, 0.0],
            x: 0,
            y: 0,
            z: 0.0,
            autocontinue: true,
        };
        assert_eq!(speed.validate(), Ok(()));
    }
}
