//! A fake ArduCopter for the bridge's tests (issues #14 and #31): its conventions as
//! `ArduCopter/mode.h`, `GCS_MAVLink_Copter.cpp` and `mode_guided.cpp` state them (plain mode
//! numbers, no ODOMETRY stream, nothing streamed until asked, item 0 = home, GUIDED take-off with
//! NAV_TAKEOFF param7, the last attitude setpoint held for GUID_TIMEOUT, a position target moved
//! on with its velocity for GUID_TIMEOUT and then held), point-mass dynamics with a first-order
//! attitude response and a separate proximity component, and the loop that flies a bridge
//! against it in-process.
#![allow(dead_code)]

use fieldpilot::bridge::{Bridge, BridgeConfig};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use fieldpilot::wire::dialect::std_msgs as m;
use fieldpilot::wire::ids;
use fieldpilot::wire::messages::{TextAssembler, param_id};
use fieldpilot::wire::{MavId, Msg};
use nalgebra::{UnitQuaternion, Vector3};
use std::collections::BTreeMap;

pub const GUIDED: u32 = 4;
pub const AUTO: u32 = 3;
pub const LOITER: u32 = 5;
pub const RTL: u32 = 6;
pub const BRAKE: u32 = 17;
pub const G: f64 = 9.81;
/// ArduCopter's GUID_TIMEOUT (s).
pub const GUID_TIMEOUT_S: f64 = 3.0;
/// The proximity companion's component id (MAV_COMP_ID_OBSTACLE_AVOIDANCE).
pub const SENSOR_COMP: u8 = 196 - 38;

/// A fake ArduCopter: system 1, component 1.
pub struct FakeCopter {
    pub t_s: f64,
    pub mode: u32,
    pub armed: bool,
    pub guid_options: f32,
    /// GUID_TIMEOUT (s): how long the last attitude setpoint stays in force.
    pub guid_timeout_s: f32,
    pub hover: f64,
    /// NED position, velocity (m, m/s).
    pub p: Vector3<f64>,
    pub v: Vector3<f64>,
    /// Attitude (FRD → NED) and the commanded one, with its thrust and time.
    pub q: UnitQuaternion<f64>,
    pub sp: Option<(UnitQuaternion<f64>, f64, f64)>,
    /// The position target (NED position, velocity feed-forward) and its time.
    pub pos_sp: Option<(Vector3<f64>, Vector3<f64>, f64)>,
    pub takeoff_alt: Option<f64>,
    /// Streams asked for: message id → interval (s), and when each was last sent.
    pub streams: BTreeMap<u32, (f64, f64)>,
    pub mission: Vec<m::MISSION_ITEM_INT_DATA>,
    pub current: u16,
    /// Everything the bridge sent, in order.
    pub rx: Vec<Msg>,
    /// ACKs to send addressed to somebody else first (defect 8).
    pub foreign_acks: bool,
    pub proximity: bool,
    pub last_hb_s: f64,
    pub last_scan_s: f64,
    /// DO_SET_MODE commands to drop, unanswered, before taking one.
    pub drop_set_modes: u32,
}

impl FakeCopter {
    pub fn new(mode: u32, airborne: bool) -> Self {
        Self {
            t_s: 0.0,
            mode,
            armed: airborne,
            guid_options: 8.0,
            guid_timeout_s: GUID_TIMEOUT_S as f32,
            hover: 0.39,
            p: Vector3::new(0.0, 0.0, if airborne { -2.5 } else { 0.0 }),
            v: Vector3::zeros(),
            q: UnitQuaternion::identity(),
            sp: None,
            pos_sp: None,
            takeoff_alt: None,
            streams: BTreeMap::new(),
            mission: Vec::new(),
            current: 0,
            rx: Vec::new(),
            foreign_acks: false,
            proximity: true,
            last_hb_s: -1.0,
            last_scan_s: -1.0,
            drop_set_modes: 0,
        }
    }

    pub fn ack(&self, command: m::MavCmd, result: m::MavResult, to: MavId) -> Msg {
        Msg::Std(m::MavMessage::COMMAND_ACK(m::COMMAND_ACK_DATA {
            command,
            result,
            progress: 0,
            result_param2: 0,
            target_system: to.system,
            target_component: to.component,
        }))
    }

    pub fn on_command(&mut self, c: &m::COMMAND_LONG_DATA, from: MavId, out: &mut Vec<Msg>) {
        use m::MavCmd as C;
        let r = match c.command {
            C::MAV_CMD_DO_SET_MODE => {
                self.mode = c.param2 as u32;
                m::MavResult::MAV_RESULT_ACCEPTED
            }
            C::MAV_CMD_SET_MESSAGE_INTERVAL => {
                let id = c.param1 as u32;
                if id == ids::ODOMETRY {
                    m::MavResult::MAV_RESULT_DENIED
                } else {
                    self.streams.insert(id, (f64::from(c.param2) * 1e-6, -1.0));
                    m::MavResult::MAV_RESULT_ACCEPTED
                }
            }
            C::MAV_CMD_COMPONENT_ARM_DISARM => {
                self.armed = c.param1 > 0.5;
                m::MavResult::MAV_RESULT_ACCEPTED
            }
            C::MAV_CMD_NAV_TAKEOFF if self.mode == GUIDED && self.armed && c.param7 > 0.0 => {
                self.takeoff_alt = Some(f64::from(c.param7));
                m::MavResult::MAV_RESULT_ACCEPTED
            }
            C::MAV_CMD_NAV_LAND => {
                self.mode = 9;
                m::MavResult::MAV_RESULT_ACCEPTED
            }
            C::MAV_CMD_NAV_RETURN_TO_LAUNCH => {
                self.mode = RTL;
                m::MavResult::MAV_RESULT_ACCEPTED
            }
            C::MAV_CMD_DO_SET_MISSION_CURRENT => {
                self.current = c.param1 as u16;
                m::MavResult::MAV_RESULT_ACCEPTED
            }
            // GCS_MAVLINK::handle_command_request_message: HEARTBEAT at once.
            C::MAV_CMD_REQUEST_MESSAGE if c.param1 == 0.0 => {
                self.last_hb_s = f64::NEG_INFINITY;
                m::MavResult::MAV_RESULT_ACCEPTED
            }
            // ... and AUTOPILOT_VERSION, before its ACK (GCS_Common.cpp send_autopilot_version).
            C::MAV_CMD_REQUEST_MESSAGE if c.param1 as u32 == ids::AUTOPILOT_VERSION => {
                out.push(Msg::Std(m::MavMessage::AUTOPILOT_VERSION(m::AUTOPILOT_VERSION_DATA {
                    flight_sw_version: 0x0407_00ff,
                    capabilities: m::MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2,
                    ..Default::default()
                })));
                m::MavResult::MAV_RESULT_ACCEPTED
            }
            _ => m::MavResult::MAV_RESULT_UNSUPPORTED,
        };
        if self.foreign_acks {
            out.push(self.ack(c.command, r, MavId::new(42, 190)));
        }
        out.push(self.ack(c.command, r, from));
    }

    /// One message from the bridge (sent by `from`).
    pub fn receive(&mut self, msg: &Msg, from: MavId, out: &mut Vec<Msg>) {
        self.rx.push(msg.clone());
        match msg {
            Msg::Std(m::MavMessage::COMMAND_LONG(c))
                if c.target_system == 1 && c.command == m::MavCmd::MAV_CMD_DO_SET_MODE && self.drop_set_modes > 0 =>
            {
                // Lost on the way (issue #31's worst case): no mode change, no ACK.
                self.drop_set_modes -= 1;
            }
            Msg::Std(m::MavMessage::COMMAND_LONG(c)) if c.target_system == 1 => self.on_command(c, from, out),
            Msg::Std(m::MavMessage::PARAM_REQUEST_READ(r)) if r.target_system == 1 => {
                let name = r.param_id.to_str().unwrap_or("").to_string();
                let value = match name.as_str() {
                    "GUID_OPTIONS" => self.guid_options,
                    "GUID_TIMEOUT" => self.guid_timeout_s,
                    "MOT_THST_HOVER" => self.hover as f32,
                    // The defaults: AC_WPNav.h WPNAV_ACCELERATION (cm/s²), AC_PosControl.h
                    // POSCONTROL_JERK_NE_MSSS (m/s³), AC_WPNav.cpp WPNAV_WP_RADIUS_CM (cm).
                    "WPNAV_ACCEL" => 250.0,
                    "PSC_JERK_XY" => 5.0,
                    "WPNAV_RADIUS" => 200.0,
                    _ => return,
                };
                out.push(Msg::Std(m::MavMessage::PARAM_VALUE(m::PARAM_VALUE_DATA {
                    param_value: value,
                    param_count: 1000,
                    param_index: 7,
                    param_id: param_id(&name).into(),
                    param_type: m::MavParamType::MAV_PARAM_TYPE_REAL32,
                })));
            }
            Msg::Std(m::MavMessage::PARAM_SET(p)) if p.target_system == 1 => {
                // ArduPilot answers a PARAM_SET with the PARAM_VALUE it now has.
                let name = p.param_id.to_str().unwrap_or("").to_string();
                if name == "GUID_TIMEOUT" {
                    self.guid_timeout_s = p.param_value.clamp(0.1, 5.0);
                    out.push(Msg::Std(m::MavMessage::PARAM_VALUE(m::PARAM_VALUE_DATA {
                        param_value: self.guid_timeout_s,
                        param_count: 1000,
                        param_index: 8,
                        param_id: param_id(&name).into(),
                        param_type: m::MavParamType::MAV_PARAM_TYPE_REAL32,
                    })));
                }
            }
            Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(s)) if s.target_system == 1 && self.mode == GUIDED => {
                let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    f64::from(s.q[0]),
                    f64::from(s.q[1]),
                    f64::from(s.q[2]),
                    f64::from(s.q[3]),
                ));
                self.takeoff_alt = None;
                self.sp = Some((q, f64::from(s.thrust), self.t_s));
                self.pos_sp = None;
            }
            Msg::Std(m::MavMessage::SET_POSITION_TARGET_LOCAL_NED(s))
                if s.target_system == 1
                    && self.mode == GUIDED
                    && s.coordinate_frame == m::MavFrame::MAV_FRAME_LOCAL_NED =>
            {
                use m::PositionTargetTypemask as T;
                let v = if s.type_mask.contains(T::POSITION_TARGET_TYPEMASK_VX_IGNORE) {
                    Vector3::zeros()
                } else {
                    Vector3::new(f64::from(s.vx), f64::from(s.vy), f64::from(s.vz))
                };
                self.takeoff_alt = None;
                self.sp = None;
                self.pos_sp = Some((Vector3::new(f64::from(s.x), f64::from(s.y), f64::from(s.z)), v, self.t_s));
            }
            Msg::Std(m::MavMessage::MISSION_REQUEST_LIST(_)) => {
                out.push(Msg::Std(m::MavMessage::MISSION_COUNT(m::MISSION_COUNT_DATA {
                    count: self.mission.len() as u16,
                    target_system: from.system,
                    target_component: from.component,
                    ..Default::default()
                })));
            }
            Msg::Std(m::MavMessage::MISSION_REQUEST_INT(r)) => {
                if let Some(it) = self.mission.get(usize::from(r.seq)) {
                    let mut it = it.clone();
                    it.target_system = from.system;
                    it.target_component = from.component;
                    out.push(Msg::Std(m::MavMessage::MISSION_ITEM_INT(it)));
                }
            }
            _ => {}
        }
    }

    pub fn landed(&self) -> bool {
        self.p.z > -0.05 && self.v.z >= -0.01
    }

    /// Integrates `dt` seconds.
    pub fn step(&mut self, dt: f64) {
        self.t_s += dt;
        let g = Vector3::new(0.0, 0.0, G);
        let brake = |v: &Vector3<f64>| -v / 0.4;
        let (a, q_target) = match self.mode {
            GUIDED if self.takeoff_alt.is_some() => {
                let alt = self.takeoff_alt.unwrap_or(0.0);
                let vz = if -self.p.z < alt - 0.05 { -1.0 } else { 0.0 };
                if vz == 0.0 {
                    self.takeoff_alt = None;
                }
                (Vector3::new(-self.v.x / 0.4, -self.v.y / 0.4, (vz - self.v.z) / 0.3), UnitQuaternion::identity())
            }
            // ArduCopter's position controller (AC_PosControl), reduced: velocity = PSC_POSXY_P
            // (1 /s) × the position error + the feed-forward, acceleration = 2 /s × the
            // velocity error, the tilt that gives it reached through the same attitude lag.
            GUIDED if self.pos_sp.is_some() => {
                // `posvelaccel_control_run`: the target moves on with its velocity until
                // GUID_TIMEOUT after the last one, then the velocity is zeroed and the target held.
                let (p_sp, v_ff, t_sp) = self.pos_sp.unwrap_or_default();
                let age = (self.t_s - t_sp).min(f64::from(self.guid_timeout_s));
                let (p_sp, v_ff) = if self.t_s - t_sp > f64::from(self.guid_timeout_s) {
                    (p_sp + v_ff * age, Vector3::zeros())
                } else {
                    (p_sp + v_ff * age, v_ff)
                };
                let v_sp = (p_sp - self.p) + v_ff;
                let mut a = (v_sp - self.v) * 2.0;
                let h = a.xy().norm();
                if h > 5.0 {
                    a.x *= 5.0 / h;
                    a.y *= 5.0 / h;
                }
                let f = a - g;
                let z_cmd = nalgebra::Unit::new_normalize(-f);
                let q_cmd = UnitQuaternion::rotation_between_axis(&nalgebra::Vector3::z_axis(), &z_cmd)
                    .unwrap_or_else(UnitQuaternion::identity);
                let body_z = self.q * Vector3::new(0.0, 0.0, -f.norm());
                (body_z + g, q_cmd)
            }
            GUIDED => match self.sp {
                Some((q_cmd, thrust, t)) if self.t_s - t <= f64::from(self.guid_timeout_s) => {
                    let body_z = self.q * Vector3::new(0.0, 0.0, -thrust / self.hover * G);
                    (body_z + g, q_cmd)
                }
                // GUID_TIMEOUT: ArduCopter stops (mode_guided.cpp angle control: level, hold).
                _ => (brake(&self.v), UnitQuaternion::identity()),
            },
            _ => (brake(&self.v), UnitQuaternion::identity()),
        };
        // A first-order attitude response (ArduPilot's input shaping, ~0.1 s).
        let k = (dt / 0.1).min(1.0);
        self.q = self.q.try_slerp(&q_target, k, 1e-12).unwrap_or(q_target);
        if !self.armed {
            self.v = Vector3::zeros();
            return;
        }
        self.v += a * dt;
        self.p += self.v * dt;
        if self.p.z > 0.0 {
            self.p.z = 0.0;
            self.v = Vector3::zeros();
        }
    }

    pub fn tilt_rad(&self) -> f64 {
        (self.q * Vector3::z()).angle(&Vector3::z())
    }

    /// What it streams at time `t_s`: heartbeat 1 Hz, the streams asked for, and from the
    /// proximity component an empty 72-sector scan (nothing within range) at 10 Hz.
    pub fn telemetry(&mut self) -> Vec<(Msg, u8)> {
        let mut out = Vec::new();
        if self.t_s - self.last_hb_s >= 1.0 {
            self.last_hb_s = self.t_s;
            let mut base = m::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
            if self.armed {
                base |= m::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
            }
            out.push((
                Msg::Std(m::MavMessage::HEARTBEAT(m::HEARTBEAT_DATA {
                    custom_mode: self.mode,
                    mavtype: m::MavType::MAV_TYPE_QUADROTOR,
                    autopilot: m::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                    base_mode: base,
                    system_status: m::MavState::MAV_STATE_ACTIVE,
                    mavlink_version: 3,
                })),
                1,
            ));
        }
        if self.proximity && self.t_s - self.last_scan_s >= 0.1 {
            self.last_scan_s = self.t_s;
            {
                out.push((
                    Msg::Std(m::MavMessage::OBSTACLE_DISTANCE(m::OBSTACLE_DISTANCE_DATA {
                        time_usec: (self.t_s * 1e6) as u64,
                        distances: [1001; 72],
                        min_distance: 10,
                        max_distance: 1000,
                        sensor_type: m::MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
                        increment: 5,
                        increment_f: 5.0,
                        angle_offset: 0.0,
                        frame: m::MavFrame::MAV_FRAME_BODY_FRD,
                    })),
                    SENSOR_COMP,
                ));
            }
        }
        let boot_ms = (self.t_s * 1000.0).round() as u32;
        let ids: Vec<u32> = self.streams.keys().copied().collect();
        for id in ids {
            let (interval, last) = self.streams[&id];
            if self.t_s - last + 1e-9 < interval {
                continue;
            }
            self.streams.insert(id, (interval, self.t_s));
            let msg = match id {
                ids::ATTITUDE_QUATERNION => m::MavMessage::ATTITUDE_QUATERNION(m::ATTITUDE_QUATERNION_DATA {
                    time_boot_ms: boot_ms,
                    q1: self.q.w as f32,
                    q2: self.q.i as f32,
                    q3: self.q.j as f32,
                    q4: self.q.k as f32,
                    ..Default::default()
                }),
                ids::LOCAL_POSITION_NED => m::MavMessage::LOCAL_POSITION_NED(m::LOCAL_POSITION_NED_DATA {
                    time_boot_ms: boot_ms,
                    x: self.p.x as f32,
                    y: self.p.y as f32,
                    z: self.p.z as f32,
                    vx: self.v.x as f32,
                    vy: self.v.y as f32,
                    vz: self.v.z as f32,
                }),
                ids::EXTENDED_SYS_STATE => m::MavMessage::EXTENDED_SYS_STATE(m::EXTENDED_SYS_STATE_DATA {
                    vtol_state: m::MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                    landed_state: if !self.armed || self.landed() {
                        m::MavLandedState::MAV_LANDED_STATE_ON_GROUND
                    } else {
                        m::MavLandedState::MAV_LANDED_STATE_IN_AIR
                    },
                }),
                ids::MISSION_CURRENT => {
                    m::MavMessage::MISSION_CURRENT(m::MISSION_CURRENT_DATA { seq: self.current, ..Default::default() })
                }
                _ => continue,
            };
            out.push((Msg::Std(msg), 1));
        }
        out
    }
}

/// The bridge and the fake, wired together: 400 Hz dynamics, telemetry each 2.5 ms tick.
pub struct Loop {
    pub ap: FakeCopter,
    pub b: Bridge,
    /// Every message the bridge sent, with the time.
    pub sent: Vec<(f64, Msg)>,
    /// (time, commanded tilt rad, vehicle tilt rad, speed m/s) at each attitude setpoint.
    pub trace: Vec<(f64, f64, f64, f64)>,
}

impl Loop {
    pub fn new(ap: FakeCopter, cfg: BridgeConfig) -> Self {
        let b = Bridge::try_new(cfg, Quadrotor::new(VehicleParams::cf2x())).unwrap();
        Self { ap, b, sent: Vec::new(), trace: Vec::new() }
    }

    pub fn deliver(&mut self, out: Vec<Msg>) {
        let mut replies = Vec::new();
        for msg in out {
            if let Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(s)) = &msg {
                let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    f64::from(s.q[0]),
                    f64::from(s.q[1]),
                    f64::from(s.q[2]),
                    f64::from(s.q[3]),
                ));
                let tilt = (q * Vector3::z()).angle(&Vector3::z());
                self.trace.push((self.ap.t_s, tilt, self.ap.tilt_rad(), self.ap.v.norm()));
            }
            let from = MavId::new(self.b.config().source_system, self.b.config().component_id);
            self.ap.receive(&msg, from, &mut replies);
            self.sent.push((self.ap.t_s, msg));
        }
        let now = self.ap.t_s;
        let mut out = Vec::new();
        for r in replies {
            self.b.handle(&r, 1, 1, now, &mut out);
        }
        if !out.is_empty() {
            self.deliver(out);
        }
    }

    pub fn run_until(&mut self, t_end_s: f64) {
        while self.ap.t_s < t_end_s {
            self.ap.step(0.0025);
            let now = self.ap.t_s;
            let mut out = Vec::new();
            for (msg, comp) in self.ap.telemetry() {
                self.b.handle(&msg, 1, comp, now, &mut out);
            }
            if ((now * 400.0).round() as u64).is_multiple_of(8) {
                self.b.tick(now, &mut out);
            }
            self.deliver(out);
        }
    }

    pub fn texts(&self) -> String {
        let mut s = String::new();
        let mut asm = TextAssembler::default();
        for (_, msg) in &self.sent {
            if let Msg::Std(m::MavMessage::STATUSTEXT(t)) = msg
                && let Some(text) = asm.push(MavId::new(1, 196), t)
            {
                s.push_str(&text);
                s.push('\n');
            }
        }
        s
    }

    pub fn modes_asked(&self) -> Vec<u32> {
        self.sent
            .iter()
            .filter_map(|(_, msg)| match msg {
                Msg::Std(m::MavMessage::COMMAND_LONG(c)) if c.command == m::MavCmd::MAV_CMD_DO_SET_MODE => {
                    Some(c.param2 as u32)
                }
                _ => None,
            })
            .collect()
    }

    pub fn setpoints(&self) -> usize {
        self.sent.iter().filter(|(_, msg)| matches!(msg, Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(_)))).count()
    }
}
