//! One simulated PX4-like autopilot: modes, arming, commands, setpoints, missions,
//! parameters. Its inputs are decoded messages and the physics state; its outputs are
//! [`Event`]s (messages to send) and the motor command of each control period.
//!
//! Superseded messages (SET_MODE, MISSION_ITEM, MISSION_REQUEST, MISSION_SET_CURRENT,
//! BODY_NED) are still sent by QGC, pymavlink and MAVSDK versions in use, and PX4 still
//! accepts them, so this module handles them on purpose.
#![allow(deprecated)]

use super::mission::{self, Geo, MissionItem, cmd};
use super::params::Params;
use super::{InnerLoop, SitlStats};
use crate::control::{Controller, DrlCascade, PositionTarget, Se3Controller};
use crate::frames::{attitude_ned_frd_to_enu_flu, frd_to_flu, ned_to_enu, yaw_ned_to_enu};
use crate::link::Msg;
use crate::link::dialect::{own, statustext, std_msgs as m};
use crate::math::Vec3;
use crate::sim::{CollisionEvent, Sim};
use crate::vehicle::{MotorCommand, Quadrotor, RigidBodyState};
use crate::world::Hit;
use nalgebra::{Quaternion, UnitQuaternion};
use num_traits::FromPrimitive;

/// PX4 flight modes (main mode, sub mode of `px4_custom_mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// MANUAL (1, 0): needs RC, refused here.
    Manual,
    /// ALTCTL (2, 0): needs RC, refused here.
    Altctl,
    /// POSCTL (3, 0): needs RC, refused here.
    Posctl,
    /// OFFBOARD (6, 0).
    Offboard,
    /// STABILIZED (7, 0): needs RC, refused here.
    Stabilized,
    /// AUTO.TAKEOFF (4, 2).
    Takeoff,
    /// AUTO.LOITER, "Hold" (4, 3).
    Loiter,
    /// AUTO.MISSION (4, 4).
    Mission,
    /// AUTO.RTL (4, 5).
    Rtl,
    /// AUTO.LAND (4, 6).
    Land,
}

impl Mode {
    /// (main, sub).
    pub fn px4(&self) -> (u8, u8) {
        match self {
            Self::Manual => (1, 0),
            Self::Altctl => (2, 0),
            Self::Posctl => (3, 0),
            Self::Offboard => (6, 0),
            Self::Stabilized => (7, 0),
            Self::Takeoff => (4, 2),
            Self::Loiter => (4, 3),
            Self::Mission => (4, 4),
            Self::Rtl => (4, 5),
            Self::Land => (4, 6),
        }
    }

    /// HEARTBEAT.custom_mode: main mode in byte 2, sub mode in byte 3.
    pub fn custom_mode(&self) -> u32 {
        let (main, sub) = self.px4();
        (u32::from(main) << 16) | (u32::from(sub) << 24)
    }

    /// From (main, sub); AUTO with sub 0 is AUTO.MISSION, as PX4 does.
    pub fn from_px4(main: u8, sub: u8) -> Option<Self> {
        Some(match (main, sub) {
            (1, _) => Self::Manual,
            (2, _) => Self::Altctl,
            (3, _) => Self::Posctl,
            (6, _) => Self::Offboard,
            (7, _) => Self::Stabilized,
            (4, 0 | 4) => Self::Mission,
            (4, 2) => Self::Takeoff,
            (4, 3) => Self::Loiter,
            (4, 5) => Self::Rtl,
            (4, 6) => Self::Land,
            _ => return None,
        })
    }

    /// From a packed custom_mode (SET_MODE).
    pub fn from_custom_mode(c: u32) -> Option<Self> {
        Self::from_px4(((c >> 16) & 0xFF) as u8, ((c >> 24) & 0xFF) as u8)
    }

    fn is_auto(&self) -> bool {
        matches!(self, Self::Takeoff | Self::Loiter | Self::Mission | Self::Rtl | Self::Land)
    }

    /// Name as QGC shows it.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Manual => "Manual",
            Self::Altctl => "Altitude",
            Self::Posctl => "Position",
            Self::Offboard => "Offboard",
            Self::Stabilized => "Stabilized",
            Self::Takeoff => "Takeoff",
            Self::Loiter => "Hold",
            Self::Mission => "Mission",
            Self::Rtl => "Return",
            Self::Land => "Land",
        }
    }
}

/// Why a setpoint was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetpointRejection {
    /// A NaN or infinite value in a used field.
    NonFinite,
    /// The attitude quaternion is not unit length (|‖q‖ − 1| > 1e-3).
    NonUnitQuaternion,
    /// Thrust or a motor value outside [0, 1].
    OutOfRange,
    /// A type_mask / frame combination this vehicle does not fly.
    Unsupported,
}

/// What an offboard client asked for.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Setpoint {
    /// Attitude body FLU → world ENU and normalised collective thrust 0..1.
    Attitude { q: UnitQuaternion<f64>, thrust: f64 },
    /// Body rates FLU (rad/s) and normalised thrust.
    Rates { rates: Vec3, thrust: f64 },
    /// Position and/or velocity, world ENU.
    PosVel { p: Option<Vec3>, v: Option<Vec3>, yaw: Option<f64> },
    /// Per-motor commands 0..1 over the PWM range.
    Motors([f64; 4]),
}

/// Something to send.
#[derive(Debug, Clone)]
pub(super) enum Event {
    /// On one link.
    Send {
        /// Link index.
        link: usize,
        /// Message.
        msg: Msg,
    },
    /// On both links of the vehicle.
    Both(Msg),
}

/// Where a message came from and the time it arrived.
pub(super) struct Ctx {
    pub link: usize,
    pub peer_sys: u8,
    pub peer_comp: u8,
    pub time_s: f64,
    pub origin: Geo,
    pub unix_boot_us: u64,
}

/// A mission upload in progress.
#[derive(Debug, Clone)]
struct Upload {
    count: u16,
    items: Vec<MissionItem>,
    link: usize,
    peer: (u8, u8),
}

/// The position reference of the autopilot's own modes: a carrot that moves towards
/// `target` at the cruise speeds, tracked by the inner loop.
#[derive(Debug, Clone, Copy)]
struct Nav {
    target: Vec3,
    carrot: Vec3,
    yaw: f64,
}

/// Phases of RTL and of landing inside a mission.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Climb,
    Transit,
    Descend,
}

/// One autopilot.
#[derive(Debug)]
pub(super) struct Autopilot {
    index: usize,
    pub(super) params: Params,
    drl: DrlCascade,
    se3: Se3Controller,
    model: Quadrotor,
    armed: bool,
    mode: Mode,
    pub(super) home: Vec3,
    crashed: bool,
    flew: bool,
    landed_since_s: Option<f64>,
    armed_at_s: f64,
    setpoint: Option<Setpoint>,
    setpoint_rx_s: f64,
    setpoint_stamp_ms: u32,
    rate_attitude: Option<UnitQuaternion<f64>>,
    nav: Option<Nav>,
    phase: Phase,
    pub(super) mission: Vec<MissionItem>,
    pub(super) mission_current: u16,
    pub(super) mission_complete: bool,
    mission_started: bool,
    hold_until_s: Option<f64>,
    cruise_mps: Option<f64>,
    upload: Option<Upload>,
    pub(super) streams: [super::telemetry::Streams; 2],
    pub(super) mission_current_dirty: bool,
    /// Time spent armed (s), for the battery model.
    pub(super) armed_time_s: f64,
    /// Lockstep gave up waiting for this vehicle's setpoints (it missed the timeout); it is
    /// waited for again as soon as it answers in time.
    pub(super) lockstep_paused: bool,
    /// Last HEARTBEAT from a ground station (MAV_TYPE_GCS), simulated time.
    gcs_heartbeat_s: Option<f64>,
    /// The data link loss failsafe has fired and the GCS has not come back.
    gcs_lost: bool,
    /// A failsafe chose the current mode (offboard loss, data link loss): HEARTBEAT says
    /// MAV_STATE_CRITICAL, as PX4's does while `vehicle_status.failsafe` is set. Cleared by
    /// the next mode change and by disarming.
    failsafe: bool,
}

const UNIT_TOLERANCE: f64 = 1e-3;

fn ack(command: m::MavCmd, result: m::MavResult, peer: (u8, u8)) -> Msg {
    Msg::Std(m::MavMessage::COMMAND_ACK(m::COMMAND_ACK_DATA {
        command,
        result,
        progress: 0,
        result_param2: 0,
        target_system: peer.0,
        target_component: peer.1,
    }))
}

fn mission_ack(result: m::MavMissionResult, peer: (u8, u8)) -> Msg {
    Msg::Std(m::MavMessage::MISSION_ACK(m::MISSION_ACK_DATA {
        target_system: peer.0,
        target_component: peer.1,
        mavtype: result,
        mission_type: m::MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    }))
}

fn item_of_int(d: &m::MISSION_ITEM_INT_DATA) -> MissionItem {
    MissionItem {
        command: d.command as u16,
        frame: d.frame as u8,
        params: [d.param1, d.param2, d.param3, d.param4],
        x: d.x,
        y: d.y,
        z: d.z,
        autocontinue: d.autocontinue != 0,
    }
}

fn finite(v: &[f32]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Autopilot {
    pub(super) fn new(index: usize, model: &Quadrotor, inner: InnerLoop, home: Vec3, in_air: bool) -> Self {
        let hover = (1.0 / model.params().rotor.thrust_to_weight) as f32;
        let mut params = Params::new((index + 1) as u8, hover);
        if inner == InnerLoop::Se3 {
            let _ = params.set("SIM_CONTROLLER", 1.0);
        }
        Self {
            index,
            params,
            drl: DrlCascade::shipped(model.clone()),
            se3: Se3Controller::new(model.clone()),
            model: model.clone(),
            armed: in_air,
            mode: Mode::Loiter,
            home,
            crashed: false,
            flew: in_air,
            landed_since_s: None,
            armed_at_s: 0.0,
            setpoint: None,
            setpoint_rx_s: f64::NEG_INFINITY,
            setpoint_stamp_ms: 0,
            rate_attitude: None,
            nav: None,
            phase: Phase::Climb,
            mission: Vec::new(),
            mission_current: 0,
            mission_complete: false,
            mission_started: false,
            hold_until_s: None,
            cruise_mps: None,
            upload: None,
            streams: [super::telemetry::Streams::onboard(), super::telemetry::Streams::gcs()],
            mission_current_dirty: true,
            armed_time_s: 0.0,
            lockstep_paused: false,
            gcs_heartbeat_s: None,
            gcs_lost: false,
            failsafe: false,
        }
    }

    pub(super) fn mode(&self) -> Mode {
        self.mode
    }

    pub(super) fn armed(&self) -> bool {
        self.armed
    }

    pub(super) fn is_crashed(&self) -> bool {
        self.crashed
    }

    /// True while a failsafe's mode is in force.
    pub(super) fn in_failsafe(&self) -> bool {
        self.failsafe
    }

    pub(super) fn setpoint_stamp_ms(&self) -> u32 {
        self.setpoint_stamp_ms
    }

    fn max_thrust_n(&self) -> f64 {
        self.model.params().rotor.thrust_to_weight * self.model.params().weight_n()
    }

    fn offboard_fresh(&self, t: f64) -> bool {
        self.setpoint.is_some() && t - self.setpoint_rx_s <= f64::from(self.params.get("COM_OF_LOSS_T")).max(0.02)
    }

    fn set_mode(&mut self, mode: Mode, why: &str, ev: &mut Vec<Event>) {
        if self.mode != mode {
            self.mode = mode;
            self.failsafe = false;
            // Hold keeps the reference where it is now (after a takeoff or a waypoint the
            // carrot is on the target); every other mode starts its own.
            self.nav = match (mode, self.nav) {
                (Mode::Loiter, Some(n)) => Some(Nav { target: n.carrot, ..n }),
                _ => None,
            };
            self.phase = Phase::Climb;
            self.hold_until_s = None;
            self.rate_attitude = None;
            if mode == Mode::Mission {
                self.mission_complete = false;
            }
            ev.push(Event::Both(statustext(m::MavSeverity::MAV_SEVERITY_INFO, &format!("{} mode{why}", mode.name()))));
        }
    }

    fn arm(&mut self, t: f64, ev: &mut Vec<Event>) {
        if !self.armed {
            self.armed = true;
            self.armed_at_s = t;
            self.flew = false;
            self.landed_since_s = None;
            ev.push(Event::Both(statustext(m::MavSeverity::MAV_SEVERITY_INFO, "Armed")));
        }
    }

    fn disarm(&mut self, why: &str, ev: &mut Vec<Event>) {
        if self.armed {
            self.armed = false;
            self.failsafe = false;
            self.drl.reset();
            self.se3.reset();
            ev.push(Event::Both(statustext(m::MavSeverity::MAV_SEVERITY_INFO, &format!("Disarmed{why}"))));
        }
    }

    /// Can the vehicle be armed? (PX4's pre-arm checks, reduced to what the sim knows.)
    pub(super) fn armable(&self) -> bool {
        !self.crashed
    }

    // ---------------------------------------------------------------- incoming messages

    pub(super) fn handle(&mut self, ctx: &Ctx, msg: &Msg, sim: &Sim, ev: &mut Vec<Event>, st: &mut SitlStats) {
        let peer = (ctx.peer_sys, ctx.peer_comp);
        let t = ctx.time_s;
        match msg {
            Msg::Std(m::MavMessage::HEARTBEAT(h)) if h.mavtype == m::MavType::MAV_TYPE_GCS => {
                self.gcs_heartbeat_s = Some(t);
                if self.gcs_lost {
                    self.gcs_lost = false;
                    ev.push(Event::Both(statustext(m::MavSeverity::MAV_SEVERITY_INFO, "Data link regained")));
                }
            }
            Msg::Std(m::MavMessage::COMMAND_LONG(c)) => {
                let p = [c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7];
                let r = self.command(c.command, &p, None, ctx, sim, ev);
                if r != m::MavResult::MAV_RESULT_ACCEPTED {
                    st.refused_commands += 1;
                }
                ev.push(Event::Send { link: ctx.link, msg: ack(c.command, r, peer) });
            }
            Msg::Std(m::MavMessage::COMMAND_INT(c)) => {
                let p = [c.param1, c.param2, c.param3, c.param4, c.x as f32 * 1e-7, c.y as f32 * 1e-7, c.z];
                let r = self.command(c.command, &p, Some((c.x, c.y)), ctx, sim, ev);
                if r != m::MavResult::MAV_RESULT_ACCEPTED {
                    st.refused_commands += 1;
                }
                ev.push(Event::Send { link: ctx.link, msg: ack(c.command, r, peer) });
            }
            Msg::Std(m::MavMessage::SET_MODE(s)) => {
                // Superseded by DO_SET_MODE, still sent by older QGC; no ACK exists for it.
                if let Some(mode) = Mode::from_custom_mode(s.custom_mode) {
                    let _ = self.request_mode(mode, t, sim, ev);
                }
            }
            Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(s)) => {
                let r = self.attitude_setpoint(s);
                self.accept_setpoint(r, s.time_boot_ms, t, ev, st);
            }
            Msg::Std(m::MavMessage::SET_POSITION_TARGET_LOCAL_NED(s)) => {
                let r = self.position_setpoint(s, sim);
                self.accept_setpoint(r, s.time_boot_ms, t, ev, st);
            }
            Msg::Own(own::MavMessage::FIELDPILOT_MOTOR_SETPOINT(s)) => {
                let r = motor_setpoint(s);
                self.accept_setpoint(r, s.time_boot_ms, t, ev, st);
            }
            Msg::Std(m::MavMessage::MISSION_COUNT(c)) => self.mission_count(c, ctx, ev),
            Msg::Std(m::MavMessage::MISSION_ITEM_INT(d)) => self.mission_item(item_of_int(d), d.seq, ctx, ev, st),
            Msg::Std(m::MavMessage::MISSION_ITEM(d)) => {
                let item = MissionItem {
                    command: d.command as u16,
                    frame: d.frame as u8,
                    params: [d.param1, d.param2, d.param3, d.param4],
                    x: (f64::from(d.x) * 1e7).round() as i32,
                    y: (f64::from(d.y) * 1e7).round() as i32,
                    z: d.z,
                    autocontinue: d.autocontinue != 0,
                };
                self.mission_item(item, d.seq, ctx, ev, st);
            }
            Msg::Std(m::MavMessage::MISSION_REQUEST_LIST(r)) => {
                if r.mission_type == m::MavMissionType::MAV_MISSION_TYPE_MISSION {
                    ev.push(Event::Send {
                        link: ctx.link,
                        msg: Msg::Std(m::MavMessage::MISSION_COUNT(m::MISSION_COUNT_DATA {
                            count: self.mission.len() as u16,
                            target_system: peer.0,
                            target_component: peer.1,
                            mission_type: m::MavMissionType::MAV_MISSION_TYPE_MISSION,
                            opaque_id: 0,
                        })),
                    });
                } else {
                    // Fence and rally: none stored, an empty list.
                    ev.push(Event::Send {
                        link: ctx.link,
                        msg: Msg::Std(m::MavMessage::MISSION_COUNT(m::MISSION_COUNT_DATA {
                            count: 0,
                            target_system: peer.0,
                            target_component: peer.1,
                            mission_type: r.mission_type,
                            opaque_id: 0,
                        })),
                    });
                }
            }
            Msg::Std(m::MavMessage::MISSION_REQUEST_INT(r)) => self.send_item(r.seq, r.mission_type, ctx, ev),
            Msg::Std(m::MavMessage::MISSION_REQUEST(r)) => self.send_item(r.seq, r.mission_type, ctx, ev),
            Msg::Std(m::MavMessage::MISSION_CLEAR_ALL(c)) => {
                if c.mission_type == m::MavMissionType::MAV_MISSION_TYPE_MISSION
                    || c.mission_type == m::MavMissionType::MAV_MISSION_TYPE_ALL
                {
                    if self.mode == Mode::Mission && self.armed {
                        self.set_mode(Mode::Loiter, " (mission cleared)", ev);
                    }
                    self.mission.clear();
                    self.mission_current = 0;
                    self.mission_started = false;
                    self.mission_complete = false;
                    self.mission_current_dirty = true;
                }
                ev.push(Event::Send {
                    link: ctx.link,
                    msg: mission_ack(m::MavMissionResult::MAV_MISSION_ACCEPTED, peer),
                });
            }
            Msg::Std(m::MavMessage::MISSION_SET_CURRENT(s)) => {
                if usize::from(s.seq) < self.mission.len() {
                    self.mission_current = s.seq;
                    self.mission_complete = false;
                    self.hold_until_s = None;
                    self.nav = None;
                    self.phase = Phase::Climb;
                    self.mission_current_dirty = true;
                } else {
                    ev.push(Event::Send {
                        link: ctx.link,
                        msg: statustext(m::MavSeverity::MAV_SEVERITY_WARNING, "MISSION_SET_CURRENT: no such item"),
                    });
                    self.mission_current_dirty = true;
                }
            }
            Msg::Std(m::MavMessage::MISSION_ACK(_)) => {}
            Msg::Std(m::MavMessage::PARAM_REQUEST_LIST(_)) => {
                for i in 0..self.params.len() {
                    ev.push(Event::Send { link: ctx.link, msg: self.param_value(i) });
                }
            }
            Msg::Std(m::MavMessage::PARAM_REQUEST_READ(r)) => {
                let idx = if r.param_index >= 0 {
                    Some(r.param_index as usize).filter(|i| *i < self.params.len())
                } else {
                    r.param_id.to_str().ok().and_then(|n| self.params.index_of(n))
                };
                if let Some(i) = idx {
                    ev.push(Event::Send { link: ctx.link, msg: self.param_value(i) });
                }
            }
            Msg::Std(m::MavMessage::PARAM_SET(s)) => {
                let name = s.param_id.to_str().unwrap_or("").to_string();
                match self.params.index_of(&name) {
                    Some(i) => {
                        let v = self.params.from_wire(i, s.param_value);
                        match self.params.set(&name, v) {
                            Ok(_) => {}
                            Err(e) => {
                                st.refused_params += 1;
                                ev.push(Event::Send {
                                    link: ctx.link,
                                    msg: statustext(
                                        m::MavSeverity::MAV_SEVERITY_WARNING,
                                        &format!("Param rejected: {e}"),
                                    ),
                                });
                            }
                        }
                        // PX4 answers with the (possibly unchanged) value either way.
                        ev.push(Event::Send { link: ctx.link, msg: self.param_value(i) });
                    }
                    None => {
                        st.refused_params += 1;
                        ev.push(Event::Send {
                            link: ctx.link,
                            msg: statustext(
                                m::MavSeverity::MAV_SEVERITY_WARNING,
                                &format!("Param rejected: no {name}"),
                            ),
                        });
                    }
                }
            }
            Msg::Std(m::MavMessage::TIMESYNC(ts)) if ts.tc1 == 0 => {
                let now_ns = (t * 1e9) as i64;
                ev.push(Event::Send {
                    link: ctx.link,
                    msg: Msg::Std(m::MavMessage::TIMESYNC(m::TIMESYNC_DATA {
                        tc1: now_ns,
                        ts1: ts.ts1,
                        target_system: peer.0,
                        target_component: peer.1,
                    })),
                });
            }
            _ => {}
        }
    }

    pub(super) fn param_value(&self, i: usize) -> Msg {
        let p = self.params.at(i).copied().unwrap_or_else(|| panic!("param index {i} in range"));
        let mut id = [0u8; 16];
        for (b, c) in id.iter_mut().zip(p.name.bytes()) {
            *b = c;
        }
        Msg::Std(m::MavMessage::PARAM_VALUE(m::PARAM_VALUE_DATA {
            param_value: self.params.wire_value(i),
            param_count: self.params.len() as u16,
            param_index: i as u16,
            param_id: id.into(),
            param_type: if p.int {
                m::MavParamType::MAV_PARAM_TYPE_INT32
            } else {
                m::MavParamType::MAV_PARAM_TYPE_REAL32
            },
        }))
    }

    fn accept_setpoint(
        &mut self,
        r: Result<Setpoint, SetpointRejection>,
        stamp: u32,
        t: f64,
        ev: &mut Vec<Event>,
        st: &mut SitlStats,
    ) {
        match r {
            Ok(_) if stamp < self.setpoint_stamp_ms && self.setpoint.is_some() => {
                // Older than the setpoint in force (reordered or duplicated on the way):
                // ignored, counted, so a late copy never overrides a newer command.
                st.stale_setpoints += 1;
            }
            Ok(sp) => {
                if !matches!(sp, Setpoint::Rates { .. }) {
                    self.rate_attitude = None;
                }
                // An answer to this tick's state or the one before (the sim did not wait
                // for it) puts the vehicle back under lockstep after a timeout: its companion
                // is answering again.
                if f64::from(stamp) + 20.5 >= (t * 1000.0).round() {
                    self.lockstep_paused = false;
                }
                self.setpoint = Some(sp);
                self.setpoint_rx_s = t;
                self.setpoint_stamp_ms = stamp;
            }
            Err(why) => {
                st.rejected_setpoints += 1;
                // Rate-limited: the first rejection and then every 50th.
                if st.rejected_setpoints % 50 == 1 {
                    ev.push(Event::Both(statustext(
                        m::MavSeverity::MAV_SEVERITY_WARNING,
                        &format!("Setpoint rejected: {why:?} ({} so far)", st.rejected_setpoints),
                    )));
                }
            }
        }
    }

    fn attitude_setpoint(&self, s: &m::SET_ATTITUDE_TARGET_DATA) -> Result<Setpoint, SetpointRejection> {
        use m::AttitudeTargetTypemask as T;
        let mask = s.type_mask;
        if mask.contains(T::ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET)
            || mask.contains(T::ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE)
        {
            return Err(SetpointRejection::Unsupported);
        }
        if !s.thrust.is_finite() {
            return Err(SetpointRejection::NonFinite);
        }
        if !(0.0..=1.0).contains(&s.thrust) {
            return Err(SetpointRejection::OutOfRange);
        }
        let thrust = f64::from(s.thrust);
        if !mask.contains(T::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE) {
            if !finite(&s.q) {
                return Err(SetpointRejection::NonFinite);
            }
            let q = Quaternion::new(f64::from(s.q[0]), f64::from(s.q[1]), f64::from(s.q[2]), f64::from(s.q[3]));
            if (q.norm() - 1.0).abs() > UNIT_TOLERANCE {
                return Err(SetpointRejection::NonUnitQuaternion);
            }
            let q_ned = UnitQuaternion::from_quaternion(q);
            return Ok(Setpoint::Attitude { q: attitude_ned_frd_to_enu_flu(&q_ned), thrust });
        }
        let rates_ignored = T::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
            | T::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
            | T::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE;
        if mask.intersects(rates_ignored) {
            return Err(SetpointRejection::Unsupported);
        }
        let r = [s.body_roll_rate, s.body_pitch_rate, s.body_yaw_rate];
        if !finite(&r) {
            return Err(SetpointRejection::NonFinite);
        }
        let frd = Vec3::new(f64::from(r[0]), f64::from(r[1]), f64::from(r[2]));
        if frd.norm() > 20.0 {
            return Err(SetpointRejection::OutOfRange);
        }
        Ok(Setpoint::Rates { rates: frd_to_flu(&frd), thrust })
    }

    fn position_setpoint(
        &self,
        s: &m::SET_POSITION_TARGET_LOCAL_NED_DATA,
        sim: &Sim,
    ) -> Result<Setpoint, SetpointRejection> {
        use m::PositionTargetTypemask as T;
        let mask = s.type_mask;
        let pos_ignored = T::POSITION_TARGET_TYPEMASK_X_IGNORE
            | T::POSITION_TARGET_TYPEMASK_Y_IGNORE
            | T::POSITION_TARGET_TYPEMASK_Z_IGNORE;
        let vel_ignored = T::POSITION_TARGET_TYPEMASK_VX_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VY_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VZ_IGNORE;
        let acc_ignored = T::POSITION_TARGET_TYPEMASK_AX_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AY_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AZ_IGNORE;
        let use_pos = !mask.intersects(pos_ignored);
        let use_vel = !mask.intersects(vel_ignored);
        let partial = |all: T| mask.intersects(all) && !mask.contains(all);
        if partial(pos_ignored) || partial(vel_ignored) || !mask.contains(acc_ignored) || !(use_pos || use_vel) {
            return Err(SetpointRejection::Unsupported);
        }
        let body = match s.coordinate_frame {
            m::MavFrame::MAV_FRAME_LOCAL_NED => false,
            m::MavFrame::MAV_FRAME_BODY_NED => true,
            _ => return Err(SetpointRejection::Unsupported),
        };
        let yaw = if mask.contains(T::POSITION_TARGET_TYPEMASK_YAW_IGNORE) {
            None
        } else if s.yaw.is_finite() {
            Some(yaw_ned_to_enu(f64::from(s.yaw)))
        } else {
            return Err(SetpointRejection::NonFinite);
        };
        let state = sim.vehicles()[self.index].state();
        let heading = state.attitude.euler_angles().2;
        let to_world = |v_ned: Vec3| -> Vec3 {
            let enu = ned_to_enu(&v_ned);
            if body { nalgebra::Rotation3::from_axis_angle(&Vec3::z_axis(), heading) * enu } else { enu }
        };
        let p = if use_pos {
            if !finite(&[s.x, s.y, s.z]) {
                return Err(SetpointRejection::NonFinite);
            }
            let d = to_world(Vec3::new(f64::from(s.x), f64::from(s.y), f64::from(s.z)));
            Some(if body { state.position_m + d } else { self.home + d })
        } else {
            None
        };
        let v = if use_vel {
            if !finite(&[s.vx, s.vy, s.vz]) {
                return Err(SetpointRejection::NonFinite);
            }
            let v = to_world(Vec3::new(f64::from(s.vx), f64::from(s.vy), f64::from(s.vz)));
            if v.norm() > 10.0 {
                return Err(SetpointRejection::OutOfRange);
            }
            Some(v)
        } else {
            None
        };
        Ok(Setpoint::PosVel { p, v, yaw })
    }

    // ---------------------------------------------------------------- commands and modes

    /// Tries to switch mode; PX4's entry conditions.
    /// PX4's data link loss failsafe: a ground station that has sent heartbeats and then none
    /// for COM_DL_LOSS_T (simulated time) triggers NAV_DLL_ACT — 0 nothing (PX4's default:
    /// the flight, offboard or mission, goes on), 1 Hold, 2 Return, 3 Land — once, until a
    /// GCS heartbeat comes back. Called while armed and flying.
    fn data_link_check(&mut self, t: f64, ev: &mut Vec<Event>) {
        let Some(last) = self.gcs_heartbeat_s else { return };
        if self.gcs_lost || t - last <= f64::from(self.params.get("COM_DL_LOSS_T")) {
            return;
        }
        self.gcs_lost = true;
        let (mode, what) = match self.params.get("NAV_DLL_ACT") as u8 {
            1 => (Some(Mode::Loiter), "holding"),
            2 => (Some(Mode::Rtl), "returning"),
            3 => (Some(Mode::Land), "landing"),
            _ => (None, "no action"),
        };
        ev.push(Event::Both(statustext(
            m::MavSeverity::MAV_SEVERITY_WARNING,
            &format!("Failsafe: data link lost, {what}"),
        )));
        if let Some(mode) = mode {
            self.set_mode(mode, " (data link lost)", ev);
            self.failsafe = true;
        }
    }

    fn request_mode(&mut self, mode: Mode, t: f64, sim: &Sim, ev: &mut Vec<Event>) -> m::MavResult {
        use m::MavResult as R;
        let landed = sim.vehicles()[self.index].status() == crate::sim::VehicleStatus::Landed;
        match mode {
            Mode::Manual | Mode::Altctl | Mode::Posctl | Mode::Stabilized => {
                ev.push(Event::Both(statustext(
                    m::MavSeverity::MAV_SEVERITY_WARNING,
                    "Mode needs manual control input (no RC)",
                )));
                R::MAV_RESULT_TEMPORARILY_REJECTED
            }
            Mode::Offboard => {
                if !self.offboard_fresh(t) {
                    ev.push(Event::Both(statustext(
                        m::MavSeverity::MAV_SEVERITY_WARNING,
                        "Offboard: no fresh setpoint",
                    )));
                    return R::MAV_RESULT_TEMPORARILY_REJECTED;
                }
                self.set_mode(Mode::Offboard, "", ev);
                R::MAV_RESULT_ACCEPTED
            }
            Mode::Mission => {
                if self.mission.is_empty() {
                    ev.push(Event::Both(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, "Mission: no mission")));
                    return R::MAV_RESULT_TEMPORARILY_REJECTED;
                }
                if self.mission_complete {
                    self.mission_current = 0;
                    self.mission_complete = false;
                    self.mission_current_dirty = true;
                }
                self.set_mode(Mode::Mission, "", ev);
                R::MAV_RESULT_ACCEPTED
            }
            Mode::Takeoff => {
                if !self.armed {
                    return R::MAV_RESULT_TEMPORARILY_REJECTED;
                }
                self.set_mode(Mode::Takeoff, "", ev);
                R::MAV_RESULT_ACCEPTED
            }
            Mode::Land | Mode::Rtl | Mode::Loiter => {
                if landed && mode != Mode::Loiter && !self.armed {
                    return R::MAV_RESULT_ACCEPTED;
                }
                self.set_mode(mode, "", ev);
                R::MAV_RESULT_ACCEPTED
            }
        }
    }

    fn command(
        &mut self,
        command: m::MavCmd,
        p: &[f32; 7],
        _xy: Option<(i32, i32)>,
        ctx: &Ctx,
        sim: &Sim,
        ev: &mut Vec<Event>,
    ) -> m::MavResult {
        use m::MavCmd as C;
        use m::MavResult as R;
        let t = ctx.time_s;
        let landed = sim.vehicles()[self.index].status() == crate::sim::VehicleStatus::Landed;
        match command {
            C::MAV_CMD_COMPONENT_ARM_DISARM => {
                let force = p[1] == 21196.0;
                if p[0] == 1.0 {
                    if !self.armable() {
                        ev.push(Event::Both(statustext(
                            m::MavSeverity::MAV_SEVERITY_CRITICAL,
                            "Arming denied: vehicle crashed",
                        )));
                        return R::MAV_RESULT_TEMPORARILY_REJECTED;
                    }
                    self.arm(t, ev);
                    R::MAV_RESULT_ACCEPTED
                } else if p[0] == 0.0 {
                    if !landed && self.armed && !force {
                        ev.push(Event::Both(statustext(
                            m::MavSeverity::MAV_SEVERITY_WARNING,
                            "Disarming denied: not landed",
                        )));
                        return R::MAV_RESULT_TEMPORARILY_REJECTED;
                    }
                    self.disarm("", ev);
                    R::MAV_RESULT_ACCEPTED
                } else {
                    R::MAV_RESULT_DENIED
                }
            }
            C::MAV_CMD_NAV_TAKEOFF => {
                if !self.armed || self.crashed {
                    return R::MAV_RESULT_TEMPORARILY_REJECTED;
                }
                if p[6].is_finite() {
                    // param7 is AMSL; MIS_TAKEOFF_ALT is relative to home.
                    let rel = f64::from(p[6]) - (ctx.origin.alt_m + self.home.z);
                    if self.params.set("MIS_TAKEOFF_ALT", rel as f32).is_err() {
                        return R::MAV_RESULT_DENIED;
                    }
                }
                self.set_mode(Mode::Takeoff, "", ev);
                R::MAV_RESULT_ACCEPTED
            }
            C::MAV_CMD_NAV_LAND => self.request_mode(Mode::Land, t, sim, ev),
            C::MAV_CMD_NAV_RETURN_TO_LAUNCH => self.request_mode(Mode::Rtl, t, sim, ev),
            C::MAV_CMD_DO_SET_MODE => {
                // param1 = base mode (CUSTOM_MODE_ENABLED), param2/param3 = main/sub as small floats.
                if (p[0] as u32) & 1 == 0 {
                    return R::MAV_RESULT_DENIED;
                }
                match Mode::from_px4(p[1] as u8, p[2] as u8) {
                    Some(mode) => self.request_mode(mode, t, sim, ev),
                    None => R::MAV_RESULT_DENIED,
                }
            }
            C::MAV_CMD_MISSION_START => {
                if self.mission.is_empty() || self.crashed {
                    return R::MAV_RESULT_DENIED;
                }
                let first = if p[0].is_finite() && p[0] >= 0.0 { p[0] as u16 } else { 0 };
                if usize::from(first) >= self.mission.len() {
                    return R::MAV_RESULT_DENIED;
                }
                self.mission_current = first;
                self.mission_complete = false;
                self.mission_current_dirty = true;
                self.arm(t, ev);
                self.set_mode(Mode::Mission, "", ev);
                R::MAV_RESULT_ACCEPTED
            }
            C::MAV_CMD_DO_REPOSITION => {
                if !self.armed || landed {
                    return R::MAV_RESULT_TEMPORARILY_REJECTED;
                }
                let cur = sim.vehicles()[self.index].state().position_m;
                let mut target = cur;
                if p[4].is_finite() && p[5].is_finite() {
                    let g = Geo { lat_deg: f64::from(p[4]), lon_deg: f64::from(p[5]), alt_m: ctx.origin.alt_m };
                    let l = ctx.origin.local_of(&g);
                    target.x = l.x;
                    target.y = l.y;
                }
                if p[6].is_finite() {
                    target.z = f64::from(p[6]) - ctx.origin.alt_m;
                }
                self.set_mode(Mode::Loiter, "", ev);
                self.nav = Some(Nav {
                    target,
                    carrot: cur,
                    yaw: sim.vehicles()[self.index].state().attitude.euler_angles().2,
                });
                R::MAV_RESULT_ACCEPTED
            }
            C::MAV_CMD_DO_CHANGE_SPEED => {
                if p[1].is_finite() && p[1] > 0.0 {
                    self.cruise_mps = Some(f64::from(p[1]).min(2.0));
                }
                R::MAV_RESULT_ACCEPTED
            }
            C::MAV_CMD_REQUEST_MESSAGE => {
                let id = p[0] as u32;
                match super::telemetry::build(self, self.index, id, sim, ctx.origin, ctx.unix_boot_us, t) {
                    Some(msgs) => {
                        for msg in msgs {
                            ev.push(Event::Send { link: ctx.link, msg });
                        }
                        R::MAV_RESULT_ACCEPTED
                    }
                    None => R::MAV_RESULT_DENIED,
                }
            }
            C::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                if let Some(msgs) = super::telemetry::build(self, self.index, 148, sim, ctx.origin, ctx.unix_boot_us, t)
                {
                    for msg in msgs {
                        ev.push(Event::Send { link: ctx.link, msg });
                    }
                }
                R::MAV_RESULT_ACCEPTED
            }
            C::MAV_CMD_SET_MESSAGE_INTERVAL => {
                let id = p[0] as u32;
                let interval = p[1];
                if !interval.is_finite() || !super::telemetry::streamable(id) {
                    return R::MAV_RESULT_DENIED;
                }
                let kind = ctx.link % 2;
                self.streams[kind].set_interval(id, interval, t);
                R::MAV_RESULT_ACCEPTED
            }
            C::MAV_CMD_DO_MOTOR_TEST | C::MAV_CMD_ACTUATOR_TEST => {
                if self.armed {
                    ev.push(Event::Both(statustext(
                        m::MavSeverity::MAV_SEVERITY_WARNING,
                        "Motor test refused while armed",
                    )));
                    R::MAV_RESULT_DENIED
                } else {
                    R::MAV_RESULT_UNSUPPORTED
                }
            }
            _ => R::MAV_RESULT_UNSUPPORTED,
        }
    }

    // ---------------------------------------------------------------- mission protocol

    fn mission_count(&mut self, c: &m::MISSION_COUNT_DATA, ctx: &Ctx, ev: &mut Vec<Event>) {
        let peer = (ctx.peer_sys, ctx.peer_comp);
        if c.mission_type != m::MavMissionType::MAV_MISSION_TYPE_MISSION {
            // No fences or rally points in this sim.
            ev.push(Event::Send {
                link: ctx.link,
                msg: mission_ack(m::MavMissionResult::MAV_MISSION_UNSUPPORTED, peer),
            });
            return;
        }
        if c.count > mission::MAX_ITEMS {
            ev.push(Event::Send { link: ctx.link, msg: mission_ack(m::MavMissionResult::MAV_MISSION_NO_SPACE, peer) });
            return;
        }
        if self.mode == Mode::Mission && self.armed {
            // PX4 refuses to replace the mission it is flying only when asked to; accept,
            // and restart it from the new item 0 once uploaded.
        }
        if c.count == 0 {
            self.mission.clear();
            self.mission_current = 0;
            self.mission_current_dirty = true;
            ev.push(Event::Send { link: ctx.link, msg: mission_ack(m::MavMissionResult::MAV_MISSION_ACCEPTED, peer) });
            return;
        }
        self.upload =
            Some(Upload { count: c.count, items: Vec::with_capacity(usize::from(c.count)), link: ctx.link, peer });
        ev.push(Event::Send { link: ctx.link, msg: request_int(0, peer) });
    }

    fn mission_item(&mut self, item: MissionItem, seq: u16, ctx: &Ctx, ev: &mut Vec<Event>, st: &mut SitlStats) {
        let peer = (ctx.peer_sys, ctx.peer_comp);
        let Some(up) = self.upload.as_mut() else {
            // An item outside an upload: PX4 ignores it.
            return;
        };
        if up.link != ctx.link || up.peer != peer {
            ev.push(Event::Send { link: ctx.link, msg: mission_ack(m::MavMissionResult::MAV_MISSION_DENIED, peer) });
            return;
        }
        let expected = up.items.len() as u16;
        if seq != expected {
            if seq < expected {
                // A duplicate (our request crossed their resend): ask again for the next one.
                ev.push(Event::Send { link: ctx.link, msg: request_int(expected, peer) });
            } else {
                st.refused_mission_items += 1;
                self.upload = None;
                ev.push(Event::Send {
                    link: ctx.link,
                    msg: mission_ack(m::MavMissionResult::MAV_MISSION_INVALID_SEQUENCE, peer),
                });
            }
            return;
        }
        if let Err(e) = item.validate() {
            st.refused_mission_items += 1;
            self.upload = None;
            let result = m::MavMissionResult::from_u8(e.code()).unwrap_or(m::MavMissionResult::MAV_MISSION_ERROR);
            ev.push(Event::Send {
                link: ctx.link,
                msg: statustext(m::MavSeverity::MAV_SEVERITY_WARNING, &format!("Mission item {seq} rejected: {e}")),
            });
            ev.push(Event::Send { link: ctx.link, msg: mission_ack(result, peer) });
            return;
        }
        up.items.push(item);
        if up.items.len() == usize::from(up.count) {
            let items = std::mem::take(&mut up.items);
            self.upload = None;
            self.mission = items;
            self.mission_current = 0;
            self.mission_complete = false;
            self.mission_started = false;
            self.mission_current_dirty = true;
            if self.mode == Mode::Mission {
                self.nav = None;
                self.phase = Phase::Climb;
            }
            ev.push(Event::Send { link: ctx.link, msg: mission_ack(m::MavMissionResult::MAV_MISSION_ACCEPTED, peer) });
        } else {
            ev.push(Event::Send { link: ctx.link, msg: request_int(up.items.len() as u16, peer) });
        }
    }

    fn send_item(&self, seq: u16, mission_type: m::MavMissionType, ctx: &Ctx, ev: &mut Vec<Event>) {
        let peer = (ctx.peer_sys, ctx.peer_comp);
        let Some(it) =
            self.mission.get(usize::from(seq)).filter(|_| mission_type == m::MavMissionType::MAV_MISSION_TYPE_MISSION)
        else {
            ev.push(Event::Send {
                link: ctx.link,
                msg: mission_ack(m::MavMissionResult::MAV_MISSION_INVALID_SEQUENCE, peer),
            });
            return;
        };
        ev.push(Event::Send {
            link: ctx.link,
            msg: Msg::Std(m::MavMessage::MISSION_ITEM_INT(m::MISSION_ITEM_INT_DATA {
                param1: it.params[0],
                param2: it.params[1],
                param3: it.params[2],
                param4: it.params[3],
                x: it.x,
                y: it.y,
                z: it.z,
                seq,
                command: m::MavCmd::from_u16(it.command).unwrap_or(m::MavCmd::MAV_CMD_NAV_WAYPOINT),
                target_system: peer.0,
                target_component: peer.1,
                frame: m::MavFrame::from_u8(it.frame).unwrap_or(m::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT),
                current: u8::from(seq == self.mission_current),
                autocontinue: u8::from(it.autocontinue),
                mission_type: m::MavMissionType::MAV_MISSION_TYPE_MISSION,
            })),
        });
    }

    /// Local ENU position of a mission item (relative-altitude frames are above home).
    fn item_position(&self, it: &MissionItem, origin: Geo, here: &Vec3) -> Vec3 {
        let has_xy = !(it.command == cmd::NAV_LAND && it.x == 0 && it.y == 0);
        let mut p = if has_xy {
            let g = Geo { lat_deg: f64::from(it.x) * 1e-7, lon_deg: f64::from(it.y) * 1e-7, alt_m: origin.alt_m };
            origin.local_of(&g)
        } else {
            *here
        };
        p.z = if it.frame == mission::frame::GLOBAL {
            f64::from(it.z) - origin.alt_m
        } else {
            self.home.z + f64::from(it.z)
        };
        p
    }

    // ---------------------------------------------------------------- flying

    fn speeds(&self) -> (f64, f64, f64) {
        let xy = self.cruise_mps.unwrap_or(f64::from(self.params.get("MPC_XY_CRUISE")));
        (xy, f64::from(self.params.get("MPC_Z_VEL_MAX_UP")), f64::from(self.params.get("MPC_Z_VEL_MAX_DN")))
    }

    /// Moves the carrot towards the target at the cruise speeds (never more than 1.5 m
    /// ahead of the vehicle, so the inner loop sees errors of the size it was trained on)
    /// and returns the position target.
    fn carrot(&mut self, s: &RigidBodyState, dt: f64, descend_mps: Option<f64>) -> PositionTarget {
        let (vxy, vup, vdn) = self.speeds();
        let nav = self.nav.get_or_insert(Nav {
            target: s.position_m,
            carrot: s.position_m,
            yaw: s.attitude.euler_angles().2,
        });
        let d = nav.target - nav.carrot;
        let dxy = Vec3::new(d.x, d.y, 0.0);
        let step_xy = if dxy.norm() > vxy * dt { dxy * (vxy * dt / dxy.norm()) } else { dxy };
        let vz = if d.z > 0.0 { vup } else { descend_mps.unwrap_or(vdn) };
        let step_z = d.z.clamp(-vz * dt, vz * dt);
        let next = nav.carrot + step_xy + Vec3::new(0.0, 0.0, step_z);
        if (next - s.position_m).norm() <= 1.5 || (next - s.position_m).norm() < (nav.carrot - s.position_m).norm() {
            nav.carrot = next;
        }
        PositionTarget::hold(nav.carrot, nav.yaw)
    }

    fn set_target(&mut self, target: Vec3, s: &RigidBodyState) {
        match self.nav.as_mut() {
            Some(n) => n.target = target,
            None => self.nav = Some(Nav { target, carrot: s.position_m, yaw: s.attitude.euler_angles().2 }),
        }
    }

    fn at_target(&self, s: &RigidBodyState, radius: f64) -> bool {
        self.nav.is_some_and(|n| {
            let e = s.position_m - n.target;
            (n.carrot - n.target).norm() < 1e-9 && e.xy().norm() <= radius && e.z.abs() <= radius.max(0.3)
        })
    }

    fn fly(&mut self, s: &RigidBodyState, target: &PositionTarget, dt: f64) -> MotorCommand {
        if self.params.get("SIM_CONTROLLER") >= 0.5 {
            self.se3.update(s, target, dt)
        } else {
            self.drl.update(s, target, dt)
        }
    }

    fn fly_attitude(&self, s: &RigidBodyState, q: &UnitQuaternion<f64>, thrust: f64) -> MotorCommand {
        let thrust_n = thrust * self.max_thrust_n();
        if self.params.get("SIM_CONTROLLER") >= 0.5 {
            let w = self.se3.attitude_wrench(s, q.to_rotation_matrix().matrix(), thrust_n);
            self.se3.motor_command(&w)
        } else {
            self.drl.attitude().command(s, q, thrust_n)
        }
    }

    /// The motor command for this control period.
    pub(super) fn control(
        &mut self,
        s: &RigidBodyState,
        landed: bool,
        t: f64,
        dt: f64,
        origin: Geo,
        ev: &mut Vec<Event>,
    ) -> MotorCommand {
        let stop = MotorCommand::uniform_rpm(0.0);
        if !self.armed || self.crashed {
            return stop;
        }
        self.armed_time_s += dt;
        self.data_link_check(t, ev);
        // Offboard proof of life (COM_OF_LOSS_T): fall back to Hold, as PX4 does without RC.
        if self.mode == Mode::Offboard && !self.offboard_fresh(t) {
            self.set_mode(Mode::Loiter, " (offboard setpoints lost)", ev);
            self.failsafe = true;
            ev.push(Event::Both(statustext(
                m::MavSeverity::MAV_SEVERITY_WARNING,
                "Failsafe: offboard setpoints lost, holding",
            )));
        }
        match self.mode {
            Mode::Offboard => match self.setpoint {
                Some(Setpoint::Attitude { q, thrust }) => self.fly_attitude(s, &q, thrust),
                Some(Setpoint::Rates { rates, thrust }) => {
                    // Integrate the rate setpoint into an attitude reference and track it.
                    let q0 = self.rate_attitude.unwrap_or(s.attitude);
                    let q = q0 * UnitQuaternion::from_scaled_axis(rates * dt);
                    self.rate_attitude = Some(q);
                    self.fly_attitude(s, &q, thrust)
                }
                Some(Setpoint::PosVel { p, v, yaw }) => {
                    let yaw = yaw.unwrap_or_else(|| self.nav.map_or(s.attitude.euler_angles().2, |n| n.yaw));
                    let base = self.nav.map_or(s.position_m, |n| n.carrot);
                    let position = match (p, v) {
                        (Some(p), _) => p,
                        (None, Some(v)) => base + v * dt,
                        (None, None) => base,
                    };
                    self.nav = Some(Nav { target: position, carrot: position, yaw });
                    let target = PositionTarget {
                        position_m: position,
                        velocity_mps: v.unwrap_or_else(Vec3::zeros),
                        yaw_rad: yaw,
                    };
                    self.fly(s, &target, dt)
                }
                Some(Setpoint::Motors(u)) => {
                    let mp = &self.model.params().motor;
                    MotorCommand::Pwm(u.map(|x| mp.pwm_min + x * (mp.pwm_max - mp.pwm_min)))
                }
                None => stop,
            },
            Mode::Takeoff => {
                let alt = f64::from(self.params.get("MIS_TAKEOFF_ALT"));
                if self.nav.is_none() {
                    self.nav = Some(Nav {
                        target: Vec3::new(s.position_m.x, s.position_m.y, self.home.z + alt),
                        carrot: s.position_m,
                        yaw: s.attitude.euler_angles().2,
                    });
                }
                let target = self.carrot(s, dt, None);
                if self.at_target(s, 0.2) {
                    self.set_mode(Mode::Loiter, " (takeoff complete)", ev);
                }
                self.fly(s, &target, dt)
            }
            Mode::Loiter => {
                if landed && self.nav.is_none() {
                    return stop;
                }
                let target = self.carrot(s, dt, None);
                self.fly(s, &target, dt)
            }
            Mode::Land => self.land(s, landed, dt),
            Mode::Rtl => self.rtl(s, landed, dt),
            Mode::Mission => self.mission_step(s, landed, t, dt, origin, ev),
            Mode::Manual | Mode::Altctl | Mode::Posctl | Mode::Stabilized => stop,
        }
    }

    fn land(&mut self, s: &RigidBodyState, landed: bool, dt: f64) -> MotorCommand {
        if landed {
            return MotorCommand::uniform_rpm(0.0);
        }
        let speed = f64::from(self.params.get("MPC_LAND_SPEED"));
        // Aim below the floor so the descent never stops short; touchdown ends it.
        let target = Vec3::new(s.position_m.x, s.position_m.y, self.home.z - 1.0);
        match self.nav.as_mut() {
            Some(n) => n.target = Vec3::new(n.carrot.x, n.carrot.y, target.z),
            None => self.nav = Some(Nav { target, carrot: s.position_m, yaw: s.attitude.euler_angles().2 }),
        }
        let t = self.carrot(s, dt, Some(speed));
        self.fly(s, &t, dt)
    }

    fn rtl(&mut self, s: &RigidBodyState, landed: bool, dt: f64) -> MotorCommand {
        if landed {
            return MotorCommand::uniform_rpm(0.0);
        }
        let alt = self.home.z + f64::from(self.params.get("RTL_RETURN_ALT"));
        match self.phase {
            Phase::Climb => {
                let z = s.position_m.z.max(alt);
                self.set_target(Vec3::new(s.position_m.x, s.position_m.y, z), s);
                if self.at_target(s, 0.3) {
                    self.phase = Phase::Transit;
                }
            }
            Phase::Transit => {
                let z = self.nav.map_or(alt, |n| n.target.z);
                self.set_target(Vec3::new(self.home.x, self.home.y, z), s);
                if self.at_target(s, f64::from(self.params.get("NAV_ACC_RAD"))) {
                    self.phase = Phase::Descend;
                }
            }
            Phase::Descend => return self.land(s, landed, dt),
        }
        let t = self.carrot(s, dt, None);
        self.fly(s, &t, dt)
    }

    fn mission_step(
        &mut self,
        s: &RigidBodyState,
        landed: bool,
        t: f64,
        dt: f64,
        origin: Geo,
        ev: &mut Vec<Event>,
    ) -> MotorCommand {
        if self.mission_complete {
            self.set_mode(Mode::Loiter, " (mission complete)", ev);
            return if landed { MotorCommand::uniform_rpm(0.0) } else { self.hold(s, dt) };
        }
        let Some(item) = self.mission.get(usize::from(self.mission_current)).copied() else {
            self.mission_complete = true;
            return self.hold(s, dt);
        };
        self.mission_started = true;
        // On the ground with a first item that is not a takeoff: take off first, as PX4 does.
        if landed
            && item.command != cmd::NAV_TAKEOFF
            && !matches!(item.command, cmd::NAV_LAND | cmd::NAV_RETURN_TO_LAUNCH)
        {
            let alt = f64::from(self.params.get("MIS_TAKEOFF_ALT"));
            self.set_target(Vec3::new(s.position_m.x, s.position_m.y, self.home.z + alt), s);
            let target = self.carrot(s, dt, None);
            return self.fly(s, &target, dt);
        }
        match item.command {
            cmd::DO_CHANGE_SPEED => {
                if item.params[1] > 0.0 {
                    self.cruise_mps = Some(f64::from(item.params[1]).min(2.0));
                }
                self.item_reached(ev);
                self.hold(s, dt)
            }
            cmd::NAV_TAKEOFF => {
                let mut p = self.item_position(&item, origin, &s.position_m);
                p.x = self.nav.map_or(s.position_m.x, |n| n.target.x);
                p.y = self.nav.map_or(s.position_m.y, |n| n.target.y);
                if self.nav.is_none() {
                    p.x = s.position_m.x;
                    p.y = s.position_m.y;
                }
                self.set_target(p, s);
                let target = self.carrot(s, dt, None);
                if self.at_target(s, 0.2) {
                    self.item_reached(ev);
                }
                self.fly(s, &target, dt)
            }
            cmd::NAV_WAYPOINT => {
                let p = self.item_position(&item, origin, &s.position_m);
                self.set_target(p, s);
                let target = self.carrot(s, dt, None);
                let radius = if item.params[1] > 0.0 {
                    f64::from(item.params[1])
                } else {
                    f64::from(self.params.get("NAV_ACC_RAD"))
                };
                if self.at_target(s, radius) {
                    let hold = if item.params[0].is_finite() { f64::from(item.params[0]).max(0.0) } else { 0.0 };
                    let until = *self.hold_until_s.get_or_insert(t + hold);
                    if t >= until {
                        self.hold_until_s = None;
                        self.item_reached(ev);
                    }
                }
                self.fly(s, &target, dt)
            }
            cmd::NAV_LAND => {
                if landed {
                    self.item_reached(ev);
                    return MotorCommand::uniform_rpm(0.0);
                }
                if self.phase != Phase::Descend {
                    let mut p = self.item_position(&item, origin, &s.position_m);
                    p.z = s.position_m.z.max(self.nav.map_or(s.position_m.z, |n| n.target.z).min(s.position_m.z + 0.5));
                    self.set_target(p, s);
                    if self.at_target(s, f64::from(self.params.get("NAV_ACC_RAD"))) {
                        self.phase = Phase::Descend;
                    }
                    let target = self.carrot(s, dt, None);
                    return self.fly(s, &target, dt);
                }
                self.land(s, landed, dt)
            }
            cmd::NAV_RETURN_TO_LAUNCH => {
                if landed {
                    self.item_reached(ev);
                    return MotorCommand::uniform_rpm(0.0);
                }
                self.rtl(s, landed, dt)
            }
            _ => {
                self.item_reached(ev);
                self.hold(s, dt)
            }
        }
    }

    fn hold(&mut self, s: &RigidBodyState, dt: f64) -> MotorCommand {
        let target = self.carrot(s, dt, None);
        self.fly(s, &target, dt)
    }

    fn item_reached(&mut self, ev: &mut Vec<Event>) {
        let seq = self.mission_current;
        ev.push(Event::Both(Msg::Std(m::MavMessage::MISSION_ITEM_REACHED(m::MISSION_ITEM_REACHED_DATA { seq }))));
        self.phase = Phase::Climb;
        self.hold_until_s = None;
        if usize::from(seq) + 1 >= self.mission.len() {
            self.mission_complete = true;
        } else {
            self.mission_current = seq + 1;
        }
        self.mission_current_dirty = true;
    }

    /// After the physics step: landed-state bookkeeping and auto-disarm.
    pub(super) fn after_step(&mut self, landed: bool, t: f64, ev: &mut Vec<Event>) {
        if !self.armed {
            self.landed_since_s = None;
            return;
        }
        if !landed {
            self.flew = true;
            self.landed_since_s = None;
            return;
        }
        let since = *self.landed_since_s.get_or_insert(t);
        if self.flew {
            let k = f64::from(self.params.get("COM_DISARM_LAND"));
            if k >= 0.0 && t - since >= k {
                self.disarm(" (landed)", ev);
                if matches!(self.mode, Mode::Land | Mode::Rtl | Mode::Mission) {
                    self.nav = None;
                }
            }
        } else {
            let k = f64::from(self.params.get("COM_DISARM_PRFLT"));
            let taking_off = matches!(self.mode, Mode::Takeoff | Mode::Mission | Mode::Offboard);
            if k > 0.0 && !taking_off && t - self.armed_at_s >= k {
                self.disarm(" (no takeoff)", ev);
            }
        }
    }

    /// A collision: disarm, report on both links.
    pub(super) fn crashed(&mut self, h: &CollisionEvent, sim: &Sim, ev: &mut Vec<Event>) {
        self.crashed = true;
        self.armed = false;
        let s = sim.vehicles()[self.index].state();
        let (hit, index) = match h.hit {
            Hit::Floor => (own::FieldpilotHit::FIELDPILOT_HIT_FLOOR, 0),
            Hit::Ceiling => (own::FieldpilotHit::FIELDPILOT_HIT_CEILING, 0),
            Hit::Cylinder(k) => (own::FieldpilotHit::FIELDPILOT_HIT_CYLINDER, k as u16),
            Hit::Vehicle(k) => (own::FieldpilotHit::FIELDPILOT_HIT_VEHICLE, k as u16),
        };
        let ned = crate::frames::enu_to_ned(&(s.position_m - self.home));
        ev.push(Event::Both(statustext(
            m::MavSeverity::MAV_SEVERITY_CRITICAL,
            &format!("Collision with {}: vehicle stopped", h.hit),
        )));
        ev.push(Event::Both(Msg::Own(own::MavMessage::FIELDPILOT_COLLISION(own::FIELDPILOT_COLLISION_DATA {
            time_boot_ms: (h.time_s * 1000.0).round() as u32,
            index,
            position: [ned.x as f32, ned.y as f32, ned.z as f32],
            speed: s.velocity_mps.norm() as f32,
            hit,
        }))));
    }

    pub(super) fn landed_state(&self, landed: bool) -> m::MavLandedState {
        use m::MavLandedState as L;
        if landed {
            L::MAV_LANDED_STATE_ON_GROUND
        } else if matches!(self.mode, Mode::Land) || (self.mode == Mode::Rtl && self.phase == Phase::Descend) {
            L::MAV_LANDED_STATE_LANDING
        } else if self.mode == Mode::Takeoff {
            L::MAV_LANDED_STATE_TAKEOFF
        } else {
            L::MAV_LANDED_STATE_IN_AIR
        }
    }

    pub(super) fn mission_state(&self) -> m::MissionState {
        use m::MissionState as S;
        if self.mission.is_empty() {
            S::MISSION_STATE_NO_MISSION
        } else if self.mission_complete {
            S::MISSION_STATE_COMPLETE
        } else if self.mode == Mode::Mission && self.mission_started {
            S::MISSION_STATE_ACTIVE
        } else if self.mission_started {
            S::MISSION_STATE_PAUSED
        } else {
            S::MISSION_STATE_NOT_STARTED
        }
    }

    pub(super) fn base_mode(&self) -> m::MavModeFlag {
        use m::MavModeFlag as F;
        let mut f = F::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.armed {
            f |= F::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        if self.mode.is_auto() {
            f |= F::MAV_MODE_FLAG_AUTO_ENABLED | F::MAV_MODE_FLAG_GUIDED_ENABLED | F::MAV_MODE_FLAG_STABILIZE_ENABLED;
        } else if self.mode == Mode::Offboard {
            f |= F::MAV_MODE_FLAG_GUIDED_ENABLED | F::MAV_MODE_FLAG_STABILIZE_ENABLED;
        }
        f
    }

    /// Mean commanded thrust as a fraction of the maximum (VFR_HUD throttle).
    pub(super) fn throttle(&self, s: &RigidBodyState) -> f64 {
        let kf = self.model.params().rotor.thrust_coefficient_n_per_rpm2;
        let thrust: f64 = s.rotor_rpm.iter().map(|w| kf * w * w).sum();
        (thrust / self.max_thrust_n()).clamp(0.0, 1.0)
    }
}

fn request_int(seq: u16, peer: (u8, u8)) -> Msg {
    Msg::Std(m::MavMessage::MISSION_REQUEST_INT(m::MISSION_REQUEST_INT_DATA {
        seq,
        target_system: peer.0,
        target_component: peer.1,
        mission_type: m::MavMissionType::MAV_MISSION_TYPE_MISSION,
    }))
}

fn motor_setpoint(s: &own::FIELDPILOT_MOTOR_SETPOINT_DATA) -> Result<Setpoint, SetpointRejection> {
    if s.count != 4 {
        return Err(SetpointRejection::Unsupported);
    }
    let u = &s.motors[..4];
    if !finite(u) {
        return Err(SetpointRejection::NonFinite);
    }
    if u.iter().any(|x| !(0.0..=1.0).contains(x)) {
        return Err(SetpointRejection::OutOfRange);
    }
    Ok(Setpoint::Motors([f64::from(u[0]), f64::from(u[1]), f64::from(u[2]), f64::from(u[3])]))
}
