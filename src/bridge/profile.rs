//! The conventions of the autopilot on the other end of the link, in one place: how its
//! flight modes are numbered, which mode the bridge asks for to take over, hold or hand back,
//! and which streams it requests. The rest of the bridge reasons in [`FlightMode`]s.
//!
//! PX4: HEARTBEAT.custom_mode is the `px4_custom_mode` union (main mode in byte 2, sub mode
//! in byte 3; [`crate::wire::px4_mode`]); DO_SET_MODE takes base mode 1 (CUSTOM_MODE_ENABLED)
//! with main and sub mode as param2/param3 (PX4 `Commander.cpp`).

use super::config::ObstacleSource;
use crate::wire::dialect::std_msgs as m;
use crate::wire::ids;
use crate::wire::messages::{command_long, set_message_interval};
use crate::wire::{Msg, Px4CustomMode, Px4Mode};

/// The modes the bridge reasons about, whatever the autopilot calls them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlightMode {
    /// The external-control mode the bridge flies in (PX4 OFFBOARD).
    Offboard,
    /// Hold position (PX4 AUTO.LOITER, "Hold").
    Hold,
    /// The autopilot's own mission (PX4 AUTO.MISSION).
    Mission,
    /// The autopilot's own take-off (PX4 AUTO.TAKEOFF).
    Takeoff,
    /// Landing (PX4 AUTO.LAND).
    Land,
    /// Return to launch (PX4 AUTO.RTL).
    ReturnToLaunch,
    /// Anything else (manual modes, orbit, follow-me, …).
    Other,
}

/// The autopilot's mode as the last HEARTBEAT showed it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ModeSeen {
    /// What it means to the bridge.
    pub kind: FlightMode,
    /// HEARTBEAT.custom_mode as sent.
    pub custom_mode: u32,
}

impl ModeSeen {
    /// Nothing seen yet.
    pub const UNKNOWN: Self = Self { kind: FlightMode::Other, custom_mode: 0 };
}

/// Which autopilot conventions apply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Profile {
    /// PX4 (HEARTBEAT.autopilot = MAV_AUTOPILOT_PX4).
    #[default]
    Px4,
}

impl Profile {
    /// The mode a HEARTBEAT's custom_mode stands for.
    pub fn mode_of(self, custom_mode: u32) -> ModeSeen {
        let kind = match Px4CustomMode::from_custom_mode(custom_mode).named() {
            Some(Px4Mode::Offboard) => FlightMode::Offboard,
            Some(Px4Mode::Loiter) => FlightMode::Hold,
            Some(Px4Mode::Mission) => FlightMode::Mission,
            Some(Px4Mode::Takeoff) => FlightMode::Takeoff,
            Some(Px4Mode::Land) => FlightMode::Land,
            Some(Px4Mode::Rtl) => FlightMode::ReturnToLaunch,
            _ => FlightMode::Other,
        };
        ModeSeen { kind, custom_mode }
    }

    /// The mode's name as the autopilot's ground station shows it (PX4: QGC's names, or
    /// "main.sub" for a mode without one here).
    pub fn mode_name(self, mode: ModeSeen) -> String {
        Px4CustomMode::from_custom_mode(mode.custom_mode).to_string()
    }

    /// DO_SET_MODE's seven parameters for `mode`, or `None` when this autopilot has no such
    /// mode to ask for.
    pub fn set_mode_params(self, mode: FlightMode) -> Option<[f32; 7]> {
        let px4 = match mode {
            FlightMode::Offboard => Px4Mode::Offboard,
            FlightMode::Hold => Px4Mode::Loiter,
            FlightMode::Mission => Px4Mode::Mission,
            FlightMode::Takeoff => Px4Mode::Takeoff,
            FlightMode::Land => Px4Mode::Land,
            FlightMode::ReturnToLaunch => Px4Mode::Rtl,
            FlightMode::Other => return None,
        };
        let (main, sub) = px4.px4();
        let base = m::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits();
        Some([f32::from(base), f32::from(main), f32::from(sub), 0.0, 0.0, 0.0, 0.0])
    }

    /// The streams the bridge asks for at the control rate, in order: the state message that
    /// closes a control tick, then the proximity message of `source`.
    pub fn streams(self, source: ObstacleSource) -> Vec<u32> {
        let obstacles = match source {
            ObstacleSource::Closest3d => ids::OBSTACLE_DISTANCE_3D,
            ObstacleSource::Scan => ids::OBSTACLE_DISTANCE,
        };
        vec![ids::ODOMETRY, obstacles]
    }
}

/// Builds what the bridge sends to its autopilot: commands addressed to its system and
/// component 1, in the profile's conventions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Commander {
    /// The autopilot's system id.
    pub target_system: u8,
    /// Its conventions.
    pub profile: Profile,
}

impl Commander {
    /// COMMAND_LONG `command` with params `p`.
    pub fn command(&self, command: m::MavCmd, p: [f32; 7]) -> Msg {
        command_long((self.target_system, 1), command, p)
    }

    /// DO_SET_MODE to `mode` (`None` when the autopilot has no such mode).
    pub fn set_mode(&self, mode: FlightMode) -> Option<Msg> {
        self.profile.set_mode_params(mode).map(|p| self.command(m::MavCmd::MAV_CMD_DO_SET_MODE, p))
    }

    /// SET_MESSAGE_INTERVAL: message `id` at `hz`.
    pub fn set_interval(&self, id: u32, hz: f32) -> Msg {
        set_message_interval((self.target_system, 1), id, 1e6 / hz)
    }

    /// REQUEST_MESSAGE `id`.
    pub fn request_message(&self, id: u32) -> Msg {
        self.command(m::MavCmd::MAV_CMD_REQUEST_MESSAGE, [id as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn px4_modes_read_and_ask_as_px4_numbers_them() {
        let p = Profile::Px4;
        assert_eq!(p.mode_of(Px4Mode::Offboard.custom_mode()).kind, FlightMode::Offboard);
        assert_eq!(p.mode_of(Px4Mode::Loiter.custom_mode()).kind, FlightMode::Hold);
        assert_eq!(p.mode_of(4 << 16).kind, FlightMode::Mission, "AUTO with sub mode 0");
        assert_eq!(p.mode_of((3 << 16) | (1 << 24)).kind, FlightMode::Other, "POSCTL ORBIT");
        assert_eq!(p.set_mode_params(FlightMode::Offboard), Some([1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
        assert_eq!(p.set_mode_params(FlightMode::Hold), Some([1.0, 4.0, 3.0, 0.0, 0.0, 0.0, 0.0]));
        assert_eq!(p.mode_name(p.mode_of(Px4Mode::Loiter.custom_mode())), "Hold");
        assert_eq!(p.streams(ObstacleSource::Scan), vec![331, 330]);
    }
}
