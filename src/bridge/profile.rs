//! The conventions of the autopilot on the other end of the link, in one place — chosen from
//! the HEARTBEAT's `autopilot` field (or forced): how its flight modes are numbered and which
//! ones the bridge asks for, which streams to request, how its missions are numbered, how it
//! takes off, what its hover thrust parameter is and what it needs before attitude setpoints
//! mean thrust, and what a clean stop sends. The rest of the bridge reasons in [`FlightMode`]s.
//!
//! | convention | PX4 | ArduCopter |
//! |---|---|---|
//! | custom_mode | main mode in byte 2, sub mode in byte 3 ([`crate::wire::px4_mode`]) | the mode number (`ArduCopter/mode.h`) |
//! | DO_SET_MODE | param1 1, param2 main, param3 sub (`Commander.cpp`) | param1 1, param2 the number |
//! | external control | OFFBOARD (6) | GUIDED (4) |
//! | hold | AUTO.LOITER "Hold" (4.3) | BRAKE (17): no pilot input needed, unlike LOITER |
//! | mission / land / return | AUTO.MISSION (4.4) / AUTO.LAND (4.6) / AUTO.RTL (4.5) | AUTO (3) / LAND (9) / RTL (6) |
//! | state streams | ODOMETRY 50 Hz (one message: position, attitude, velocity, rates) | LOCAL_POSITION_NED + ATTITUDE_QUATERNION 50 Hz (no ODOMETRY stream); EXTENDED_SYS_STATE, MISSION_CURRENT, HOME_POSITION asked for too (SRx_* are 0 by default) |
//! | mission item 0 | the first item | home, not flown |
//! | take-off | NAV_TAKEOFF, NaN params: AUTO.TAKEOFF to MIS_TAKEOFF_ALT | GUIDED, then NAV_TAKEOFF with param7 = metres above home |
//! | hover thrust | MPC_THR_HOVER | MOT_THST_HOVER |
//! | attitude setpoint thrust | thrust | a climb rate unless GUID_OPTIONS bit 3 (8) is set: checked, refused otherwise |
//! | clean stop | Hold | a level setpoint at hover thrust, then BRAKE |
//! | lost setpoints | COM_OF_LOSS_T (1 s), then the failsafe's Hold | GUID_TIMEOUT (3 s), then level and no climb |

use crate::wire::MavId;

use crate::wire::dialect::std_msgs as m;
use crate::wire::ids;
use crate::wire::messages::{command_long, set_message_interval};
use crate::wire::{Msg, Px4CustomMode, Px4Mode};

/// The modes the bridge reasons about, whatever the autopilot calls them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlightMode {
    /// The external-control mode the bridge flies in (PX4 OFFBOARD, ArduCopter GUIDED).
    Offboard,
    /// Hold position (PX4 AUTO.LOITER "Hold", ArduCopter BRAKE or LOITER).
    Hold,
    /// The autopilot's own mission (PX4 AUTO.MISSION, ArduCopter AUTO).
    Mission,
    /// The autopilot's own take-off (PX4 AUTO.TAKEOFF; ArduCopter takes off in GUIDED).
    Takeoff,
    /// Landing (PX4 AUTO.LAND, ArduCopter LAND).
    Land,
    /// Return to launch (PX4 AUTO.RTL, ArduCopter RTL or SMART_RTL).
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
    /// PX4 (HEARTBEAT.autopilot = MAV_AUTOPILOT_PX4; also `fieldpilot sim`).
    #[default]
    Px4,
    /// ArduPilot's ArduCopter (HEARTBEAT.autopilot = MAV_AUTOPILOT_ARDUPILOTMEGA).
    ArduPilot,
}

/// ArduCopter's mode numbers (`ArduCopter/mode.h`, `Mode::Number`).
mod copter {
    pub(super) const AUTO: u32 = 3;
    pub(super) const GUIDED: u32 = 4;
    pub(super) const LOITER: u32 = 5;
    pub(super) const RTL: u32 = 6;
    pub(super) const LAND: u32 = 9;
    pub(super) const BRAKE: u32 = 17;
    pub(super) const SMART_RTL: u32 = 21;
    /// Every mode's name, by number.
    pub(super) const NAMES: [(u32, &str); 24] = [
        (0, "STABILIZE"),
        (1, "ACRO"),
        (2, "ALT_HOLD"),
        (3, "AUTO"),
        (4, "GUIDED"),
        (5, "LOITER"),
        (6, "RTL"),
        (7, "CIRCLE"),
        (9, "LAND"),
        (11, "DRIFT"),
        (13, "SPORT"),
        (14, "FLIP"),
        (15, "AUTOTUNE"),
        (16, "POSHOLD"),
        (17, "BRAKE"),
        (18, "THROW"),
        (19, "AVOID_ADSB"),
        (20, "GUIDED_NOGPS"),
        (21, "SMART_RTL"),
        (22, "FLOWHOLD"),
        (23, "FOLLOW"),
        (24, "ZIGZAG"),
        (25, "SYSTEMID"),
        (27, "AUTO_RTL"),
    ];
}

/// ArduCopter's GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET's thrust is thrust, not a climb rate.
pub const GUID_OPTIONS_THRUST: u32 = 1 << 3;

impl Profile {
    /// The profile of a HEARTBEAT's `autopilot` field (`None`: a conventions the bridge does
    /// not know).
    pub fn of_autopilot(a: m::MavAutopilot) -> Option<Self> {
        match a {
            m::MavAutopilot::MAV_AUTOPILOT_PX4 => Some(Self::Px4),
            m::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA => Some(Self::ArduPilot),
            _ => None,
        }
    }

    /// The name users know.
    pub fn name(self) -> &'static str {
        match self {
            Self::Px4 => "PX4",
            Self::ArduPilot => "ArduPilot",
        }
    }

    /// The mode a HEARTBEAT's custom_mode stands for.
    pub fn mode_of(self, custom_mode: u32) -> ModeSeen {
        let kind = match self {
            Self::Px4 => match Px4CustomMode::from_custom_mode(custom_mode).named() {
                Some(Px4Mode::Offboard) => FlightMode::Offboard,
                Some(Px4Mode::Loiter) => FlightMode::Hold,
                Some(Px4Mode::Mission) => FlightMode::Mission,
                Some(Px4Mode::Takeoff) => FlightMode::Takeoff,
                Some(Px4Mode::Land) => FlightMode::Land,
                Some(Px4Mode::Rtl) => FlightMode::ReturnToLaunch,
                _ => FlightMode::Other,
            },
            Self::ArduPilot => match custom_mode {
                copter::GUIDED => FlightMode::Offboard,
                copter::BRAKE | copter::LOITER => FlightMode::Hold,
                copter::AUTO => FlightMode::Mission,
                copter::LAND => FlightMode::Land,
                copter::RTL | copter::SMART_RTL => FlightMode::ReturnToLaunch,
                _ => FlightMode::Other,
            },
        };
        ModeSeen { kind, custom_mode }
    }

    /// The mode's name as the autopilot's ground station shows it.
    pub fn mode_name(self, mode: ModeSeen) -> String {
        match self {
            Self::Px4 => Px4CustomMode::from_custom_mode(mode.custom_mode).to_string(),
            Self::ArduPilot => copter::NAMES
                .iter()
                .find(|(n, _)| *n == mode.custom_mode)
                .map_or_else(|| format!("mode {}", mode.custom_mode), |(_, s)| (*s).to_string()),
        }
    }

    /// The HEARTBEAT `custom_mode` that shows `mode` as DO_SET_MODE asks for it.
    pub fn custom_mode(self, mode: FlightMode) -> Option<u32> {
        let p = self.set_mode_params(mode)?;
        Some(match self {
            Self::Px4 => (p[1] as u32) << 16 | (p[2] as u32) << 24,
            Self::ArduPilot => p[1] as u32,
        })
    }

    /// DO_SET_MODE's seven parameters for `mode`, or `None` when this autopilot has no such
    /// mode to ask for (ArduCopter has no take-off mode: it takes off in GUIDED).
    pub fn set_mode_params(self, mode: FlightMode) -> Option<[f32; 7]> {
        let base = f32::from(m::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits());
        match self {
            Self::Px4 => {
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
                Some([base, f32::from(main), f32::from(sub), 0.0, 0.0, 0.0, 0.0])
            }
            Self::ArduPilot => {
                let n = match mode {
                    FlightMode::Offboard => copter::GUIDED,
                    FlightMode::Hold => copter::BRAKE,
                    FlightMode::Mission => copter::AUTO,
                    FlightMode::Land => copter::LAND,
                    FlightMode::ReturnToLaunch => copter::RTL,
                    FlightMode::Takeoff | FlightMode::Other => return None,
                };
                Some([base, n as f32, 0.0, 0.0, 0.0, 0.0, 0.0])
            }
        }
    }

    /// The streams the bridge asks for, with their rates (Hz), in order: what closes a control
    /// tick first (the state at the control rate, and on PX4 the proximity message the
    /// autopilot relays), then what the mission and the safety rules read.
    /// `obstacles` is the proximity message read ([`super::ObstacleSource::message_id`]) when
    /// the autopilot may be what sends it (`None`: a sensor component does).
    pub fn streams(self, obstacles: Option<u32>) -> Vec<(u32, f32)> {
        match self {
            Self::Px4 => std::iter::once((ids::ODOMETRY, 50.0)).chain(obstacles.map(|id| (id, 50.0))).collect(),
            // ArduPilot streams nothing of this by default and has no ODOMETRY stream; it
            // consumes proximity, it does not send it (a sensor component does).
            Self::ArduPilot => vec![
                (ids::ATTITUDE_QUATERNION, 50.0),
                (ids::LOCAL_POSITION_NED, 50.0),
                (ids::EXTENDED_SYS_STATE, 5.0),
                (ids::MISSION_CURRENT, 2.0),
                (ids::HOME_POSITION, 1.0),
            ],
        }
    }

    /// The first mission item that is flown (ArduPilot's item 0 is the home position).
    pub fn first_item(self) -> usize {
        match self {
            Self::Px4 => 0,
            Self::ArduPilot => 1,
        }
    }

    /// The default bound on the commanded attitude's rate of change (rad/s, 0 = unbounded).
    /// ArduCopter shapes its attitude input (ATC_INPUT_TC) and tracks well what changes
    /// smoothly, but a command that jumps ±19° every 20 ms (the DRL policy's bang-bang in
    /// transit) only shakes it. Measured on ArduCopter SITL (goto 3 m, hold error 16–28 s
    /// after the start, one flight each, `docs/bridge.md`): unbounded max 0.435 m, 1.5 rad/s
    /// 0.131 m, 2.5 rad/s 0.075 m, 4 rad/s 0.123 m, 8 rad/s 0.088 m: 2.5 rad/s (2.9° per 20 ms
    /// setpoint). PX4 (and `fieldpilot sim`, which flies the paper's DRL attitude controller on
    /// the command as trained) gets the command unfiltered.
    pub fn tilt_rate_radps(self) -> f64 {
        match self {
            Self::Px4 => 0.0,
            Self::ArduPilot => 2.5,
        }
    }

    /// The parameter that holds the hover thrust (0..1).
    pub fn hover_param(self) -> &'static str {
        match self {
            Self::Px4 => "MPC_THR_HOVER",
            Self::ArduPilot => "MOT_THST_HOVER",
        }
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
        command_long(MavId::new(self.target_system, 1), command, p)
    }

    /// DO_SET_MODE to `mode` (`None` when the autopilot has no such mode).
    pub fn set_mode(&self, mode: FlightMode) -> Option<Msg> {
        self.profile.set_mode_params(mode).map(|p| self.command(m::MavCmd::MAV_CMD_DO_SET_MODE, p))
    }

    /// SET_MESSAGE_INTERVAL: message `id` at `hz`.
    pub fn set_interval(&self, id: u32, hz: f32) -> Msg {
        set_message_interval(MavId::new(self.target_system, 1), id, 1e6 / hz)
    }

    /// REQUEST_MESSAGE `id`.
    pub fn request_message(&self, id: u32) -> Msg {
        self.command(m::MavCmd::MAV_CMD_REQUEST_MESSAGE, [id as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    }

    /// PARAM_REQUEST_READ of `name`.
    pub fn read_param(&self, name: &str) -> Msg {
        let id = crate::wire::messages::param_id(name);
        Msg::Std(m::MavMessage::PARAM_REQUEST_READ(m::PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: self.target_system,
            target_component: 1,
            param_id: id.into(),
        }))
    }

    /// PARAM_SET of a REAL32 parameter `name` to `value`.
    pub fn set_param(&self, name: &str, value: f32) -> Msg {
        let id = crate::wire::messages::param_id(name);
        Msg::Std(m::MavMessage::PARAM_SET(m::PARAM_SET_DATA {
            param_value: value,
            target_system: self.target_system,
            target_component: 1,
            param_id: id.into(),
            param_type: m::MavParamType::MAV_PARAM_TYPE_REAL32,
        }))
    }

    /// COMPONENT_ARM_DISARM: arm.
    pub fn arm(&self) -> Msg {
        self.command(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    }

    /// Arming (when not armed) and the take-off: PX4's AUTO.TAKEOFF to MIS_TAKEOFF_ALT (NaN
    /// params); ArduCopter's GUIDED first (it takes off in GUIDED, arming there needs no
    /// pilot throttle), then NAV_TAKEOFF with param7 = `alt_m` above home. Sent in one go:
    /// the autopilot handles them in order, so a fast simulator cannot disarm in between.
    pub fn takeoff(&self, armed: bool, alt_m: f32) -> Vec<Msg> {
        let arm = (!armed).then(|| self.arm());
        match self.profile {
            Profile::Px4 => {
                arm.into_iter().chain([self.command(m::MavCmd::MAV_CMD_NAV_TAKEOFF, [f32::NAN; 7])]).collect()
            }
            Profile::ArduPilot => self
                .set_mode(FlightMode::Offboard)
                .into_iter()
                .chain(arm)
                .chain([self.command(m::MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, f32::NAN, 0.0, 0.0, alt_m])])
                .collect(),
        }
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
        assert_eq!(p.streams(Some(ids::OBSTACLE_DISTANCE)), vec![(331, 50.0), (330, 50.0)]);
        assert_eq!(p.streams(None), vec![(331, 50.0)], "a sensor companion's proximity is not asked of PX4");
        assert_eq!(p.first_item(), 0);
    }

    #[test]
    fn regress_14_ardupilot_modes_are_arducopter_numbers_not_px4_ones() {
        // Issue #14: the bridge asked ArduCopter for DO_SET_MODE(1, 6, 0) — PX4's OFFBOARD,
        // ArduCopter's RTL — every 0.5 s, and read GUIDED (4) as nothing it knew.
        let p = Profile::of_autopilot(m::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA).unwrap();
        assert_eq!(p, Profile::ArduPilot);
        assert_eq!(p.set_mode_params(FlightMode::Offboard), Some([1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0]), "GUIDED");
        assert_eq!(p.set_mode_params(FlightMode::Hold), Some([1.0, 17.0, 0.0, 0.0, 0.0, 0.0, 0.0]), "BRAKE");
        assert_eq!(p.set_mode_params(FlightMode::Mission).map(|x| x[1]), Some(3.0));
        assert_eq!(p.set_mode_params(FlightMode::Takeoff), None, "no take-off mode");
        assert_eq!(p.mode_of(4).kind, FlightMode::Offboard);
        assert_eq!(p.mode_of(6).kind, FlightMode::ReturnToLaunch);
        assert_eq!(p.mode_of(3).kind, FlightMode::Mission);
        assert_eq!(p.mode_of(0).kind, FlightMode::Other, "STABILIZE");
        assert_eq!(p.mode_name(p.mode_of(17)), "BRAKE");
        // No ODOMETRY (ArduPilot refuses its interval); the state and what missions need.
        let s: Vec<u32> = p.streams(Some(ids::OBSTACLE_DISTANCE_3D)).iter().map(|x| x.0).collect();
        assert_eq!(s, vec![31, 32, 245, 42, 242]);
        assert_eq!(p.first_item(), 1, "item 0 is home");
        let c = Commander { target_system: 1, profile: p };
        let t = c.takeoff(false, 3.0);
        let ids: Vec<_> = t
            .iter()
            .map(|x| match x {
                Msg::Std(m::MavMessage::COMMAND_LONG(l)) => (l.command, l.param1, l.param2, l.param7),
                _ => unreachable!(),
            })
            .collect();
        use m::MavCmd as C;
        assert_eq!(
            ids,
            vec![
                (C::MAV_CMD_DO_SET_MODE, 1.0, 4.0, 0.0),
                (C::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0, 0.0),
                (C::MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 3.0)
            ],
            "GUIDED, arm, NAV_TAKEOFF to 3 m (PX4's AUTO.TAKEOFF does not exist)"
        );
        assert_eq!(c.takeoff(true, 3.0).len(), 2);
        assert_eq!(Profile::of_autopilot(m::MavAutopilot::MAV_AUTOPILOT_GENERIC), None);
    }
}
