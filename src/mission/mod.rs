//! Missions, shared by the simulator (which stores and flies them), the bridge (which
//! downloads and flies them with avoidance) and the tools: mission items as the MAVLink
//! mission protocol carries them (MISSION_ITEM_INT), checked the way an autopilot checks an
//! upload; geodesy between a local frame and latitude/longitude ([`geo`]); and the two file
//! formats ground stations use, QGC `.plan` (JSON) and QGC WPL 110 ([`files`]). Commands and
//! frames are their MAVLink numbers.

pub mod feasibility;
pub mod files;
pub mod geo;
pub mod geofence;

use crate::wire::MavId;
use crate::wire::dialect::std_msgs as m;
pub use files::{Plan, PlanError, parse_plan, parse_wpl, write_plan, write_wpl};
pub use geo::{Geo, PX4_SITL_HOME};

/// MAV_CMD numbers of mission items (MAVLink's common.xml numbers).
pub mod cmd {
    /// MAV_CMD_NAV_WAYPOINT: p1 hold (s), p2 acceptance radius (m), p4 yaw (deg), x/y/z.
    pub const NAV_WAYPOINT: u16 = 16;
    /// MAV_CMD_NAV_LOITER_UNLIM: hold at x/y/z until the mission is moved on; p4 yaw (deg).
    pub const NAV_LOITER_UNLIM: u16 = 17;
    /// MAV_CMD_NAV_LOITER_TURNS (PX4 refuses it in missions).
    pub const NAV_LOITER_TURNS: u16 = 18;
    /// MAV_CMD_NAV_LOITER_TIME: p1 time (s) at x/y/z.
    pub const NAV_LOITER_TIME: u16 = 19;
    /// MAV_CMD_NAV_RETURN_TO_LAUNCH.
    pub const NAV_RETURN_TO_LAUNCH: u16 = 20;
    /// MAV_CMD_NAV_LAND: x/y where to land (0/0 = here), p4 yaw (deg).
    pub const NAV_LAND: u16 = 21;
    /// MAV_CMD_NAV_TAKEOFF: z = altitude, p4 yaw (deg).
    pub const NAV_TAKEOFF: u16 = 22;
    /// MAV_CMD_NAV_LOITER_TO_ALT: climb or descend to z at x/y.
    pub const NAV_LOITER_TO_ALT: u16 = 31;
    /// MAV_CMD_NAV_ROI (superseded by DO_SET_ROI_*): p1 ROI mode.
    pub const NAV_ROI: u16 = 80;
    /// MAV_CMD_NAV_VTOL_TAKEOFF.
    pub const NAV_VTOL_TAKEOFF: u16 = 84;
    /// MAV_CMD_NAV_VTOL_LAND.
    pub const NAV_VTOL_LAND: u16 = 85;
    /// MAV_CMD_NAV_DELAY: p1 delay (s; −1: until the time of day in p5..p7).
    pub const NAV_DELAY: u16 = 93;
    /// MAV_CMD_CONDITION_DELAY: p1 delay (s).
    pub const CONDITION_DELAY: u16 = 112;
    /// MAV_CMD_CONDITION_DISTANCE.
    pub const CONDITION_DISTANCE: u16 = 114;
    /// MAV_CMD_CONDITION_YAW (PX4 refuses it in missions).
    pub const CONDITION_YAW: u16 = 115;
    /// MAV_CMD_DO_JUMP: p1 item to jump to, p2 repeat count.
    pub const DO_JUMP: u16 = 177;
    /// MAV_CMD_DO_CHANGE_SPEED: p1 speed type, p2 speed (m/s; −1 = default).
    pub const DO_CHANGE_SPEED: u16 = 178;
    /// MAV_CMD_DO_SET_HOME: p1 1 = here, else x/y/z.
    pub const DO_SET_HOME: u16 = 179;
    /// MAV_CMD_DO_SET_SERVO.
    pub const DO_SET_SERVO: u16 = 183;
    /// MAV_CMD_DO_SET_ACTUATOR.
    pub const DO_SET_ACTUATOR: u16 = 187;
    /// MAV_CMD_DO_LAND_START.
    pub const DO_LAND_START: u16 = 189;
    /// MAV_CMD_DO_SET_ROI_LOCATION: x/y/z the region of interest.
    pub const DO_SET_ROI_LOCATION: u16 = 195;
    /// MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET.
    pub const DO_SET_ROI_WPNEXT_OFFSET: u16 = 196;
    /// MAV_CMD_DO_SET_ROI_NONE.
    pub const DO_SET_ROI_NONE: u16 = 197;
    /// MAV_CMD_DO_CONTROL_VIDEO.
    pub const DO_CONTROL_VIDEO: u16 = 200;
    /// MAV_CMD_DO_SET_ROI (superseded): p1 ROI mode.
    pub const DO_SET_ROI: u16 = 201;
    /// MAV_CMD_DO_DIGICAM_CONTROL.
    pub const DO_DIGICAM_CONTROL: u16 = 203;
    /// MAV_CMD_DO_MOUNT_CONFIGURE.
    pub const DO_MOUNT_CONFIGURE: u16 = 204;
    /// MAV_CMD_DO_MOUNT_CONTROL.
    pub const DO_MOUNT_CONTROL: u16 = 205;
    /// MAV_CMD_DO_SET_CAM_TRIGG_DIST.
    pub const DO_SET_CAM_TRIGG_DIST: u16 = 206;
    /// MAV_CMD_DO_GRIPPER.
    pub const DO_GRIPPER: u16 = 211;
    /// MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL.
    pub const DO_SET_CAM_TRIGG_INTERVAL: u16 = 214;
    /// MAV_CMD_OBLIQUE_SURVEY.
    pub const OBLIQUE_SURVEY: u16 = 260;
    /// MAV_CMD_SET_CAMERA_MODE.
    pub const SET_CAMERA_MODE: u16 = 530;
    /// MAV_CMD_SET_CAMERA_ZOOM.
    pub const SET_CAMERA_ZOOM: u16 = 531;
    /// MAV_CMD_SET_CAMERA_FOCUS.
    pub const SET_CAMERA_FOCUS: u16 = 532;
    /// MAV_CMD_SET_CAMERA_SOURCE.
    pub const SET_CAMERA_SOURCE: u16 = 534;
    /// MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW.
    pub const DO_GIMBAL_MANAGER_PITCHYAW: u16 = 1000;
    /// MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE.
    pub const DO_GIMBAL_MANAGER_CONFIGURE: u16 = 1001;
    /// MAV_CMD_IMAGE_START_CAPTURE.
    pub const IMAGE_START_CAPTURE: u16 = 2000;
    /// MAV_CMD_IMAGE_STOP_CAPTURE.
    pub const IMAGE_STOP_CAPTURE: u16 = 2001;
    /// MAV_CMD_DO_TRIGGER_CONTROL.
    pub const DO_TRIGGER_CONTROL: u16 = 2003;
    /// MAV_CMD_VIDEO_START_CAPTURE.
    pub const VIDEO_START_CAPTURE: u16 = 2500;
    /// MAV_CMD_VIDEO_STOP_CAPTURE.
    pub const VIDEO_STOP_CAPTURE: u16 = 2501;
    /// MAV_CMD_DO_VTOL_TRANSITION.
    pub const DO_VTOL_TRANSITION: u16 = 3000;
    /// MAV_CMD_CONDITION_GATE.
    pub const CONDITION_GATE: u16 = 4501;
    /// MAV_CMD_NAV_FENCE_RETURN_POINT.
    pub const NAV_FENCE_RETURN_POINT: u16 = 5000;
    /// MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: p1 vertex count.
    pub const NAV_FENCE_POLYGON_VERTEX_INCLUSION: u16 = 5001;
    /// MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: p1 vertex count.
    pub const NAV_FENCE_POLYGON_VERTEX_EXCLUSION: u16 = 5002;
    /// MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: p1 radius (m).
    pub const NAV_FENCE_CIRCLE_INCLUSION: u16 = 5003;
    /// MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: p1 radius (m).
    pub const NAV_FENCE_CIRCLE_EXCLUSION: u16 = 5004;
    /// MAV_CMD_NAV_RALLY_POINT.
    pub const NAV_RALLY_POINT: u16 = 5100;
    /// MAV_CMD_DO_WINCH.
    pub const DO_WINCH: u16 = 42600;
}

/// MAV_FRAME numbers accepted in missions.
pub mod frame {
    /// MAV_FRAME_GLOBAL: altitude above mean sea level.
    pub const GLOBAL: u8 = 0;
    /// MAV_FRAME_MISSION: for commands without a position (DO_*).
    pub const MISSION: u8 = 2;
    /// MAV_FRAME_GLOBAL_RELATIVE_ALT: altitude above home.
    pub const GLOBAL_RELATIVE_ALT: u8 = 3;
    /// MAV_FRAME_GLOBAL_INT (superseded, still sent): as GLOBAL.
    pub const GLOBAL_INT: u8 = 5;
    /// MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (superseded, still sent by MAVSDK).
    pub const GLOBAL_RELATIVE_ALT_INT: u8 = 6;

    /// A frame with latitude, longitude and altitude (PX4 reads these four alike).
    pub fn is_global(f: u8) -> bool {
        matches!(f, GLOBAL | GLOBAL_RELATIVE_ALT | GLOBAL_INT | GLOBAL_RELATIVE_ALT_INT)
    }

    /// A global frame whose altitude is above home rather than above sea level.
    pub fn is_relative(f: u8) -> bool {
        matches!(f, GLOBAL_RELATIVE_ALT | GLOBAL_RELATIVE_ALT_INT)
    }
}

/// MAV_MISSION_TYPE: the three lists an autopilot keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MissionType {
    /// MAV_MISSION_TYPE_MISSION (0).
    Mission,
    /// MAV_MISSION_TYPE_FENCE (1).
    Fence,
    /// MAV_MISSION_TYPE_RALLY (2).
    Rally,
}

impl MissionType {
    /// From MAVLink's enum (MAV_MISSION_TYPE_ALL and others: `None`).
    pub fn from_mavlink(t: m::MavMissionType) -> Option<Self> {
        match t {
            m::MavMissionType::MAV_MISSION_TYPE_MISSION => Some(Self::Mission),
            m::MavMissionType::MAV_MISSION_TYPE_FENCE => Some(Self::Fence),
            m::MavMissionType::MAV_MISSION_TYPE_RALLY => Some(Self::Rally),
            _ => None,
        }
    }

    /// To MAVLink's enum.
    pub fn to_mavlink(self) -> m::MavMissionType {
        match self {
            Self::Mission => m::MavMissionType::MAV_MISSION_TYPE_MISSION,
            Self::Fence => m::MavMissionType::MAV_MISSION_TYPE_FENCE,
            Self::Rally => m::MavMissionType::MAV_MISSION_TYPE_RALLY,
        }
    }
}

/// Most items accepted in one list (a MISSION_COUNT above it gets MAV_MISSION_NO_SPACE).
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
    /// MAV_MISSION_ERROR (1), with the reason.
    Error(&'static str),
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
}

impl ItemError {
    /// The MAV_MISSION_RESULT number.
    pub fn code(&self) -> u8 {
        match self {
            Self::Error(_) => 1,
            Self::UnsupportedFrame => 2,
            Self::Unsupported => 3,
            Self::InvalidParam(k) => 6 + k,
            Self::InvalidX => 10,
            Self::InvalidY => 11,
        }
    }
}

impl std::fmt::Display for ItemError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Error(why) => write!(f, "{why}"),
            Self::UnsupportedFrame => write!(f, "unsupported frame"),
            Self::Unsupported => write!(f, "unsupported command"),
            Self::InvalidParam(k) => write!(f, "invalid param{}", k + 1),
            Self::InvalidX => write!(f, "invalid latitude"),
            Self::InvalidY => write!(f, "invalid longitude"),
        }
    }
}

/// Commands PX4 accepts with a global frame (PX4 `src/modules/mavlink/mavlink_mission.cpp`,
/// `parse_mavlink_mission_item`): these carry a position.
const GLOBAL_COMMANDS: [u16; 17] = [
    cmd::NAV_WAYPOINT,
    cmd::NAV_LOITER_UNLIM,
    cmd::NAV_LOITER_TIME,
    cmd::NAV_LAND,
    cmd::NAV_TAKEOFF,
    cmd::NAV_LOITER_TO_ALT,
    cmd::NAV_ROI,
    cmd::DO_SET_ROI,
    cmd::DO_SET_ROI_LOCATION,
    cmd::NAV_VTOL_TAKEOFF,
    cmd::NAV_VTOL_LAND,
    cmd::CONDITION_GATE,
    cmd::NAV_FENCE_RETURN_POINT,
    cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    cmd::NAV_FENCE_CIRCLE_INCLUSION,
    cmd::NAV_FENCE_CIRCLE_EXCLUSION,
];

/// Commands PX4 accepts in MAV_FRAME_MISSION (same file): no position.
const MISSION_FRAME_COMMANDS: [u16; 33] = [
    cmd::DO_JUMP,
    cmd::NAV_ROI,
    cmd::DO_SET_ROI,
    cmd::DO_WINCH,
    cmd::DO_GRIPPER,
    cmd::DO_CHANGE_SPEED,
    cmd::DO_SET_HOME,
    cmd::DO_LAND_START,
    cmd::DO_TRIGGER_CONTROL,
    cmd::DO_DIGICAM_CONTROL,
    cmd::DO_MOUNT_CONFIGURE,
    cmd::DO_MOUNT_CONTROL,
    cmd::DO_GIMBAL_MANAGER_PITCHYAW,
    cmd::SET_CAMERA_FOCUS,
    cmd::DO_GIMBAL_MANAGER_CONFIGURE,
    cmd::IMAGE_START_CAPTURE,
    cmd::IMAGE_STOP_CAPTURE,
    cmd::VIDEO_START_CAPTURE,
    cmd::VIDEO_STOP_CAPTURE,
    cmd::DO_CONTROL_VIDEO,
    cmd::DO_SET_CAM_TRIGG_DIST,
    cmd::OBLIQUE_SURVEY,
    cmd::DO_SET_CAM_TRIGG_INTERVAL,
    cmd::SET_CAMERA_MODE,
    cmd::SET_CAMERA_SOURCE,
    cmd::DO_VTOL_TRANSITION,
    cmd::NAV_DELAY,
    cmd::NAV_RETURN_TO_LAUNCH,
    cmd::DO_SET_ROI_WPNEXT_OFFSET,
    cmd::DO_SET_ROI_NONE,
    cmd::CONDITION_DELAY,
    cmd::CONDITION_DISTANCE,
    cmd::DO_SET_ACTUATOR,
];

/// MAV_ROI values.
const ROI_NONE: f32 = 0.0;
const ROI_WPNEXT: f32 = 1.0;
const ROI_WPINDEX: f32 = 2.0;
const ROI_LOCATION: f32 = 3.0;

fn is_fence(command: u16) -> bool {
    matches!(
        command,
        cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION
            | cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION
            | cmd::NAV_FENCE_CIRCLE_INCLUSION
            | cmd::NAV_FENCE_CIRCLE_EXCLUSION
            | cmd::NAV_FENCE_RETURN_POINT
    )
}

impl MissionItem {
    /// True for items with latitude, longitude and altitude (PX4's `item_contains_position`).
    pub fn has_position(&self) -> bool {
        frame::is_global(self.frame)
            && matches!(
                self.command,
                cmd::NAV_WAYPOINT
                    | cmd::NAV_LOITER_UNLIM
                    | cmd::NAV_LOITER_TIME
                    | cmd::NAV_LAND
                    | cmd::NAV_TAKEOFF
                    | cmd::NAV_LOITER_TO_ALT
                    | cmd::NAV_VTOL_TAKEOFF
                    | cmd::NAV_VTOL_LAND
                    | cmd::CONDITION_GATE
            )
    }

    /// Checks the item as PX4 checks an upload (`mavlink_mission.cpp`): the command and frame
    /// pairs it parses, the ROI modes, items of the list being uploaded (a fence vertex in a
    /// mission, a waypoint in a fence: MAV_MISSION_ERROR; a polygon of fewer than 3 vertices:
    /// MAV_MISSION_ERROR), plus what no autopilot should take: infinite parameters and
    /// latitudes/longitudes outside the globe. A NaN altitude passes, as in PX4 (the vehicle
    /// then flies the item at its current altitude).
    ///
    /// # Errors
    /// The [`ItemError`] the MISSION_ACK carries.
    pub fn validate(&self, list: MissionType) -> Result<(), ItemError> {
        let roi = matches!(self.command, cmd::NAV_ROI | cmd::DO_SET_ROI);
        if frame::is_global(self.frame) {
            if !GLOBAL_COMMANDS.contains(&self.command) && self.command != cmd::NAV_RALLY_POINT {
                return Err(ItemError::Unsupported);
            }
            if roi && self.params[0] != ROI_LOCATION && self.params[0] != ROI_NONE {
                return Err(ItemError::InvalidParam(0));
            }
        } else if self.frame == frame::MISSION {
            if !MISSION_FRAME_COMMANDS.contains(&self.command) {
                return Err(ItemError::Unsupported);
            }
            if roi && ![ROI_NONE, ROI_WPNEXT, ROI_WPINDEX].contains(&self.params[0]) {
                return Err(ItemError::InvalidParam(0));
            }
        } else {
            return Err(ItemError::UnsupportedFrame);
        }
        match list {
            MissionType::Mission if is_fence(self.command) || self.command == cmd::NAV_RALLY_POINT => {
                return Err(ItemError::Error("a fence or rally item in a mission"));
            }
            MissionType::Fence if !is_fence(self.command) => return Err(ItemError::Error("not a fence item")),
            MissionType::Fence
                if matches!(
                    self.command,
                    cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION | cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION
                ) && (self.params[0] + 0.5).floor() < 3.0 =>
            {
                return Err(ItemError::Error("a fence polygon needs 3 vertices"));
            }
            MissionType::Fence
                if matches!(self.command, cmd::NAV_FENCE_CIRCLE_INCLUSION | cmd::NAV_FENCE_CIRCLE_EXCLUSION)
                    && !(self.params[0].is_finite() && self.params[0] > 0.0) =>
            {
                return Err(ItemError::InvalidParam(0));
            }
            MissionType::Rally if self.command != cmd::NAV_RALLY_POINT => {
                return Err(ItemError::Error("not a rally point"));
            }
            _ => {}
        }
        if let Some(k) = self.params.iter().position(|p| p.is_infinite()) {
            return Err(ItemError::InvalidParam(k as u8));
        }
        if frame::is_global(self.frame) {
            let here = self.x == 0 && self.y == 0;
            if !here && !(-900_000_000..=900_000_000).contains(&self.x) {
                return Err(ItemError::InvalidX);
            }
            if !here && !(-1_800_000_000..=1_800_000_000).contains(&self.y) {
                return Err(ItemError::InvalidY);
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

impl MissionItem {
    /// This item as MISSION_ITEM_INT number `seq` of list `mission_type`, addressed to
    /// `target` (system, component). A command or frame id the dialect cannot name is sent as
    /// NAV_WAYPOINT / GLOBAL_RELATIVE_ALT (a parsed item never holds one).
    pub fn to_item_int(
        &self,
        seq: u16,
        target: MavId,
        current: bool,
        mission_type: m::MavMissionType,
    ) -> m::MISSION_ITEM_INT_DATA {
        use num_traits::FromPrimitive;
        m::MISSION_ITEM_INT_DATA {
            param1: self.params[0],
            param2: self.params[1],
            param3: self.params[2],
            param4: self.params[3],
            x: self.x,
            y: self.y,
            z: self.z,
            seq,
            command: m::MavCmd::from_u16(self.command).unwrap_or(m::MavCmd::MAV_CMD_NAV_WAYPOINT),
            target_system: target.system,
            target_component: target.component,
            frame: m::MavFrame::from_u8(self.frame).unwrap_or(m::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT),
            current: u8::from(current),
            autocontinue: u8::from(self.autocontinue),
            mission_type,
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

    fn code(it: MissionItem, list: MissionType) -> u8 {
        it.validate(list).map_or_else(|e| e.code(), |()| 0)
    }

    #[test]
    fn item_checks_follow_px4s_parser_and_give_the_mission_ack_codes() {
        use MissionType::*;
        let ok = wp(47.0, 8.0, 2.0);
        assert_eq!(code(ok, Mission), 0);
        assert_eq!(code(MissionItem { frame: 1, ..ok }, Mission), 2, "LOCAL_NED");
        assert_eq!(code(MissionItem { command: 31000, ..ok }, Mission), 3);
        assert_eq!(code(MissionItem { x: 950_000_000, ..ok }, Mission), 10);
        assert_eq!(code(MissionItem { y: -1_900_000_000, ..ok }, Mission), 11);
        assert_eq!(code(MissionItem { z: f32::NAN, ..ok }, Mission), 0, "PX4 takes a NaN altitude");
        assert_eq!(code(MissionItem { params: [f32::INFINITY, 0.0, 0.0, 0.0], ..ok }, Mission), 6);
        // What QGC's plans hold: LOITER_TIME, ROI_LOCATION (global), MOUNT_CONTROL (mission frame).
        assert_eq!(code(MissionItem { command: cmd::NAV_LOITER_TIME, ..ok }, Mission), 0);
        assert_eq!(code(MissionItem { command: cmd::DO_SET_ROI_LOCATION, ..ok }, Mission), 0);
        let mount = MissionItem { command: cmd::DO_MOUNT_CONTROL, frame: frame::MISSION, x: 0, y: 0, ..ok };
        assert_eq!(code(mount, Mission), 0);
        // PX4's parser has neither LOITER_TURNS nor CONDITION_YAW; RTL only without a position.
        assert_eq!(code(MissionItem { command: cmd::NAV_LOITER_TURNS, ..ok }, Mission), 3);
        assert_eq!(code(MissionItem { command: cmd::CONDITION_YAW, ..mount }, Mission), 3);
        assert_eq!(code(MissionItem { command: cmd::NAV_RETURN_TO_LAUNCH, ..ok }, Mission), 3);
        assert_eq!(code(MissionItem { command: cmd::NAV_RETURN_TO_LAUNCH, ..mount }, Mission), 0);
        // ROI modes.
        let roi = MissionItem { command: cmd::DO_SET_ROI, params: [3.0, 0.0, 0.0, 0.0], ..ok };
        assert_eq!(code(roi, Mission), 0);
        assert_eq!(code(MissionItem { params: [1.0, 0.0, 0.0, 0.0], ..roi }, Mission), 6);
        // Lists: fences and rally points in their own.
        let vertex =
            MissionItem { command: cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION, params: [4.0, 0.0, 0.0, 0.0], ..ok };
        assert_eq!(code(vertex, Fence), 0);
        assert_eq!(code(vertex, Mission), 1);
        assert_eq!(code(MissionItem { params: [2.0, 0.0, 0.0, 0.0], ..vertex }, Fence), 1, "two vertices");
        assert_eq!(code(ok, Fence), 1);
        let circle = MissionItem { command: cmd::NAV_FENCE_CIRCLE_EXCLUSION, params: [-5.0, 0.0, 0.0, 0.0], ..ok };
        assert_eq!(code(circle, Fence), 6);
        assert_eq!(code(MissionItem { command: cmd::NAV_RALLY_POINT, ..ok }, Rally), 0);
        assert_eq!(code(ok, Rally), 1);
        let speed = MissionItem {
            command: cmd::DO_CHANGE_SPEED,
            frame: frame::MISSION,
            params: [1.0, 2.0, -1.0, 0.0],
            x: 0,
            y: 0,
            z: 0.0,
            autocontinue: true,
        };
        assert_eq!(code(speed, Mission), 0);
        assert!(ok.has_position() && !speed.has_position());
    }
}
