//! Issue #14: the bridge against an autopilot that is not `fieldpilot sim`. A fake ArduCopter
//! (its conventions as `ArduCopter/mode.h`, `GCS_MAVLink_Copter.cpp` and `mode_guided.cpp`
//! state them: plain mode numbers, no ODOMETRY stream, nothing streamed until asked, item 0 =
//! home, GUIDED take-off with NAV_TAKEOFF param7, the last attitude setpoint held for
//! GUID_TIMEOUT) with point-mass dynamics, a first-order attitude response and a separate
//! proximity component, flown in-process against the bridge. One test per defect of the
//! issue, numbered as there; the link defects (9, 10) are over real sockets at the end.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use fieldpilot::bridge::{Bridge, BridgeConfig, Output, State};
use fieldpilot::math::Vec3;
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use fieldpilot::wire::Msg;
use fieldpilot::wire::dialect::std_msgs as m;
use fieldpilot::wire::ids;
use fieldpilot::wire::messages::{TextAssembler, param_id};
use nalgebra::{UnitQuaternion, Vector3};
use std::collections::BTreeMap;

const GUIDED: u32 = 4;
const AUTO: u32 = 3;
const LOITER: u32 = 5;
const RTL: u32 = 6;
const BRAKE: u32 = 17;
const G: f64 = 9.81;
/// ArduCopter's GUID_TIMEOUT (s).
const GUID_TIMEOUT_S: f64 = 3.0;
/// The proximity companion's component id (MAV_COMP_ID_OBSTACLE_AVOIDANCE).
const SENSOR_COMP: u8 = 196 - 38;

/// A fake ArduCopter: system 1, component 1.
struct FakeCopter {
    t_s: f64,
    mode: u32,
    armed: bool,
    guid_options: f32,
    /// GUID_TIMEOUT (s): how long the last attitude setpoint stays in force.
    guid_timeout_s: f32,
    hover: f64,
    /// NED position, velocity (m, m/s).
    p: Vector3<f64>,
    v: Vector3<f64>,
    /// Attitude (FRD → NED) and the commanded one, with its thrust and time.
    q: UnitQuaternion<f64>,
    sp: Option<(UnitQuaternion<f64>, f64, f64)>,
    /// The position target (NED position, velocity feed-forward) and its time.
    pos_sp: Option<(Vector3<f64>, Vector3<f64>, f64)>,
    takeoff_alt: Option<f64>,
    /// Streams asked for: message id → interval (s), and when each was last sent.
    streams: BTreeMap<u32, (f64, f64)>,
    mission: Vec<m::MISSION_ITEM_INT_DATA>,
    current: u16,
    /// Everything the bridge sent, in order.
    rx: Vec<Msg>,
    /// ACKs to send addressed to somebody else first (defect 8).
    foreign_acks: bool,
    proximity: bool,
    last_hb_s: f64,
    last_scan_s: f64,
}

impl FakeCopter {
    fn new(mode: u32, airborne: bool) -> Self {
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
        }
    }

    fn ack(&self, command: m::MavCmd, result: m::MavResult, to: (u8, u8)) -> Msg {
        Msg::Std(m::MavMessage::COMMAND_ACK(m::COMMAND_ACK_DATA {
            command,
            result,
            progress: 0,
            result_param2: 0,
            target_system: to.0,
            target_component: to.1,
        }))
    }

    fn on_command(&mut self, c: &m::COMMAND_LONG_DATA, from: (u8, u8), out: &mut Vec<Msg>) {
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
            _ => m::MavResult::MAV_RESULT_UNSUPPORTED,
        };
        if self.foreign_acks {
            out.push(self.ack(c.command, r, (42, 190)));
        }
        out.push(self.ack(c.command, r, from));
    }

    /// One message from the bridge (sent by `from`).
    fn receive(&mut self, msg: &Msg, from: (u8, u8), out: &mut Vec<Msg>) {
        self.rx.push(msg.clone());
        match msg {
            Msg::Std(m::MavMessage::COMMAND_LONG(c)) if c.target_system == 1 => self.on_command(c, from, out),
            Msg::Std(m::MavMessage::PARAM_REQUEST_READ(r)) if r.target_system == 1 => {
                let name = r.param_id.to_str().unwrap_or("").to_string();
                let value = match name.as_str() {
                    "GUID_OPTIONS" => self.guid_options,
                    "GUID_TIMEOUT" => self.guid_timeout_s,
                    "MOT_THST_HOVER" => self.hover as f32,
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
                    target_system: from.0,
                    target_component: from.1,
                    ..Default::default()
                })));
            }
            Msg::Std(m::MavMessage::MISSION_REQUEST_INT(r)) => {
                if let Some(it) = self.mission.get(usize::from(r.seq)) {
                    let mut it = it.clone();
                    it.target_system = from.0;
                    it.target_component = from.1;
                    out.push(Msg::Std(m::MavMessage::MISSION_ITEM_INT(it)));
                }
            }
            _ => {}
        }
    }

    fn landed(&self) -> bool {
        self.p.z > -0.05 && self.v.z >= -0.01
    }

    /// Integrates `dt` seconds.
    fn step(&mut self, dt: f64) {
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
                let (p_sp, v_ff, _) = self.pos_sp.unwrap_or_default();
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

    fn tilt_rad(&self) -> f64 {
        (self.q * Vector3::z()).angle(&Vector3::z())
    }

    /// What it streams at time `t_s`: heartbeat 1 Hz, the streams asked for, and from the
    /// proximity component an empty 72-sector scan (nothing within range) at 10 Hz.
    fn telemetry(&mut self) -> Vec<(Msg, u8)> {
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
struct Loop {
    ap: FakeCopter,
    b: Bridge,
    /// Every message the bridge sent, with the time.
    sent: Vec<(f64, Msg)>,
    /// (time, commanded tilt rad, vehicle tilt rad, speed m/s) at each attitude setpoint.
    trace: Vec<(f64, f64, f64, f64)>,
}

impl Loop {
    fn new(ap: FakeCopter, cfg: BridgeConfig) -> Self {
        let b = Bridge::try_new(cfg, Quadrotor::new(VehicleParams::cf2x())).unwrap();
        Self { ap, b, sent: Vec::new(), trace: Vec::new() }
    }

    fn deliver(&mut self, out: Vec<Msg>) {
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
            let from = (self.b.config().source_system, self.b.config().component_id);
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

    fn run_until(&mut self, t_end_s: f64) {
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

    fn texts(&self) -> String {
        let mut s = String::new();
        let mut asm = TextAssembler::default();
        for (_, msg) in &self.sent {
            if let Msg::Std(m::MavMessage::STATUSTEXT(t)) = msg
                && let Some(text) = asm.push((1, 196), t)
            {
                s.push_str(&text);
                s.push('\n');
            }
        }
        s
    }

    fn modes_asked(&self) -> Vec<u32> {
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

    fn setpoints(&self) -> usize {
        self.sent.iter().filter(|(_, msg)| matches!(msg, Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(_)))).count()
    }
}

fn cfg() -> BridgeConfig {
    BridgeConfig::new(1)
}

/// NED goal → the bridge's ENU.
fn goal_ned(b: &mut Bridge, n: f64, e: f64, d: f64) {
    b.set_goal(Vec3::new(e, n, -d), 0.0, &mut Vec::new());
}

#[test]
fn regress_14_1_arducopter_is_asked_for_guided_sees_itself_in_control_and_yields_to_the_gcs() {
    let mut l = Loop::new(FakeCopter::new(LOITER, true), cfg());
    goal_ned(&mut l.b, 2.0, 0.0, -2.5);
    l.run_until(8.0);
    let asked = l.modes_asked();
    assert!(!asked.is_empty() && asked.iter().all(|&m| m == GUIDED), "asked for {asked:?} (RTL is 6)");
    assert_eq!(l.ap.mode, GUIDED);
    assert!(matches!(l.b.state(), State::Reached | State::Flying), "{:?}", l.b.state());
    assert!((l.ap.p - Vector3::new(2.0, 0.0, -2.5)).norm() < 0.3, "at {:?}", l.ap.p);
    // The ground station switches to LOITER: the bridge yields and stops commanding.
    l.ap.mode = LOITER;
    l.ap.last_hb_s = -10.0;
    l.run_until(10.0);
    assert_eq!(l.b.state(), State::Preempted);
    let n = l.setpoints();
    l.run_until(12.0);
    assert_eq!(l.setpoints(), n, "no setpoint after the pilot took over");
    assert_eq!(l.ap.mode, LOITER, "and no take-over");
}

#[test]
fn regress_14_2_a_stopping_bridge_leaves_a_level_hover_setpoint_then_brake() {
    let mut l = Loop::new(FakeCopter::new(GUIDED, true), cfg());
    goal_ned(&mut l.b, 8.0, 0.0, -2.5);
    while l.ap.tilt_rad() < 0.1 && l.ap.t_s < 3.0 {
        let t = l.ap.t_s + 0.02;
        l.run_until(t);
    }
    assert!(l.ap.tilt_rad() > 0.1, "accelerating, tilted: {} rad", l.ap.tilt_rad());
    let mut out = Vec::new();
    l.b.release(&mut out);
    let level = out.iter().position(|msg| match msg {
        Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(s)) => {
            let tilt = 2.0 * f64::from(s.q[1].hypot(s.q[2])).asin();
            tilt < 1e-6 && (f64::from(s.thrust) - 0.39).abs() < 1e-6
        }
        _ => false,
    });
    let brake = out.iter().position(|msg| {
        matches!(msg, Msg::Std(m::MavMessage::COMMAND_LONG(c))
            if c.command == m::MavCmd::MAV_CMD_DO_SET_MODE && c.param2 as u32 == BRAKE)
    });
    assert!(level.is_some() && brake.is_some() && level < brake, "level hover at MOT_THST_HOVER, then BRAKE: {out:?}");
    // Lose BRAKE on the way (the worst case): only the level setpoint is in force.
    let keep: Vec<Msg> =
        out.into_iter().filter(|m| matches!(m, Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(_)))).collect();
    l.deliver(keep);
    let t0 = l.ap.t_s;
    while l.ap.t_s < t0 + GUID_TIMEOUT_S {
        l.ap.step(0.0025);
    }
    assert!(l.ap.tilt_rad() < 0.01, "level within the autopilot's own timeout: {} rad", l.ap.tilt_rad());
    assert!((l.ap.p.z + 2.5).abs() < 0.5, "holding altitude: {}", l.ap.p.z);
}

#[test]
fn regress_14_2_a_killed_bridge_leaves_its_last_setpoint_in_force_half_a_second_not_three() {
    // A SIGKILL sends nothing: what bounds the last (tilted) setpoint is the autopilot's
    // timeout, which the bridge shortened to FP_AP_SP_TIMEOUT when it started.
    let mut l = Loop::new(FakeCopter::new(GUIDED, true), cfg());
    goal_ned(&mut l.b, 8.0, 0.0, -2.5);
    while l.ap.tilt_rad() < 0.1 && l.ap.t_s < 3.0 {
        let t = l.ap.t_s + 0.02;
        l.run_until(t);
    }
    assert!((l.ap.guid_timeout_s - 0.5).abs() < 1e-6, "GUID_TIMEOUT {} s", l.ap.guid_timeout_s);
    assert!(l.texts().contains("GUID_TIMEOUT 3.0 -> 0.5 s"), "{}", l.texts());
    let t0 = l.ap.t_s;
    while l.ap.t_s < t0 + 1.0 {
        l.ap.step(0.0025);
    }
    assert!(
        l.ap.tilt_rad() < 0.02,
        "level 1 s after the bridge died (0.5 s timeout, then 0.1 s attitude lag): {} rad",
        l.ap.tilt_rad()
    );
    // Left alone with FP_AP_SP_TIMEOUT = 0.
    let mut c = cfg();
    c.setpoint_timeout_s = 0.0;
    let mut l = Loop::new(FakeCopter::new(GUIDED, true), c);
    goal_ned(&mut l.b, 8.0, 0.0, -2.5);
    l.run_until(2.0);
    assert_eq!(l.ap.guid_timeout_s, 3.0);
}

#[test]
fn regress_14_3_state_and_mission_streams_are_asked_for_and_the_bridge_flies_without_odometry() {
    let mut l = Loop::new(FakeCopter::new(GUIDED, true), cfg());
    goal_ned(&mut l.b, 1.0, 0.0, -2.5);
    l.run_until(4.0);
    for id in [ids::LOCAL_POSITION_NED, ids::ATTITUDE_QUATERNION, ids::EXTENDED_SYS_STATE, ids::MISSION_CURRENT] {
        assert!(l.ap.streams.contains_key(&id), "message {id} asked for: {:?}", l.ap.streams.keys());
    }
    assert!(l.ap.streams[&ids::LOCAL_POSITION_NED].0 <= 0.021, "the state at 50 Hz");
    assert!(l.setpoints() > 100, "flies on LOCAL_POSITION_NED + ATTITUDE_QUATERNION");
}

#[test]
fn regress_14_4_proximity_from_a_sensor_component_and_a_clear_word_when_there_is_none() {
    let mut ap = FakeCopter::new(GUIDED, true);
    ap.proximity = false;
    let mut l = Loop::new(ap, cfg());
    goal_ned(&mut l.b, 1.0, 0.0, -2.5);
    l.run_until(3.0);
    assert_eq!(l.setpoints(), 0);
    let texts = l.texts();
    assert!(texts.contains("no OBSTACLE_DISTANCE_3D from system 1 yet: not flying"), "{texts}");
    assert_eq!(texts.matches("not flying").count(), 1, "said once");
    // A sensor companion (component 158) starts publishing: the bridge flies.
    l.ap.proximity = true;
    l.run_until(5.0);
    assert!(l.setpoints() > 50);
    // ... and `--no-proximity-ok` flies with none at all.
    let mut ap = FakeCopter::new(GUIDED, true);
    ap.proximity = false;
    let mut c = cfg();
    c.no_proximity_ok = true;
    let mut l = Loop::new(ap, c);
    goal_ned(&mut l.b, 1.0, 0.0, -2.5);
    l.run_until(2.0);
    assert!(l.setpoints() > 50);
}

fn item(seq: u16, command: m::MavCmd, frame: m::MavFrame, n_m: f64, e_m: f64, alt_m: f32) -> m::MISSION_ITEM_INT_DATA {
    // Home at (-35.363261, 149.165230), 584 m AMSL (ArduPilot's CMAC).
    let lat = -35.363261 + n_m / 111_320.0;
    let lon = 149.165230 + e_m / (111_320.0 * (-35.363261f64).to_radians().cos());
    m::MISSION_ITEM_INT_DATA {
        seq,
        command,
        frame,
        x: (lat * 1e7).round() as i32,
        y: (lon * 1e7).round() as i32,
        z: alt_m,
        autocontinue: 1,
        ..Default::default()
    }
}

#[test]
fn regress_14_5_item_0_is_home_and_is_not_flown_and_the_take_off_is_guided_with_param7() {
    let mut ap = FakeCopter::new(AUTO, false);
    use m::MavCmd as C;
    use m::MavFrame as F;
    ap.mission = vec![
        item(0, C::MAV_CMD_NAV_WAYPOINT, F::MAV_FRAME_GLOBAL, 0.0, 0.0, 584.0),
        item(1, C::MAV_CMD_NAV_TAKEOFF, F::MAV_FRAME_GLOBAL_RELATIVE_ALT, 0.0, 0.0, 2.0),
        item(2, C::MAV_CMD_NAV_WAYPOINT, F::MAV_FRAME_GLOBAL_RELATIVE_ALT, 2.0, 0.0, 2.0),
        item(3, C::MAV_CMD_NAV_LAND, F::MAV_FRAME_GLOBAL_RELATIVE_ALT, 2.0, 0.0, 0.0),
    ];
    let mut c = cfg();
    c.take_over_missions = true;
    let mut l = Loop::new(ap, c);
    // HOME_POSITION, as ArduCopter answers REQUEST_MESSAGE (home at the origin, 584 m).
    let home = Msg::Std(m::MavMessage::HOME_POSITION(m::HOME_POSITION_DATA {
        latitude: -353_632_610,
        longitude: 1_491_652_300,
        altitude: 584_000,
        q: [1.0, 0.0, 0.0, 0.0],
        ..Default::default()
    }));
    l.b.handle(&home, 1, 1, 0.0, &mut Vec::new());
    let mut lowest_after_takeoff = f64::INFINITY;
    let mut took_off = false;
    while l.ap.t_s < 20.0 {
        let t = l.ap.t_s + 0.1;
        l.run_until(t);
        if -l.ap.p.z > 1.5 {
            took_off = true;
        }
        if took_off && l.ap.mode == GUIDED {
            lowest_after_takeoff = lowest_after_takeoff.min(-l.ap.p.z);
        }
    }
    let takeoff = l.sent.iter().find_map(|(_, msg)| match msg {
        Msg::Std(m::MavMessage::COMMAND_LONG(c)) if c.command == C::MAV_CMD_NAV_TAKEOFF => Some(c.param7),
        _ => None,
    });
    assert_eq!(takeoff, Some(2.0), "GUIDED take-off to the NAV_TAKEOFF item's altitude: {}", l.texts());
    assert!(took_off, "took off: {:?}", l.ap.p);
    assert!(lowest_after_takeoff > 1.2, "never flew to home's 584 m AMSL (item 0): lowest {lowest_after_takeoff} m");
    let reached: Vec<u16> = l
        .sent
        .iter()
        .filter_map(|(_, msg)| match msg {
            Msg::Std(m::MavMessage::MISSION_ITEM_REACHED(r)) => Some(r.seq),
            _ => None,
        })
        .collect();
    assert!(!reached.contains(&0), "item 0 is not a waypoint: {reached:?}");
    assert!(reached.contains(&2), "waypoint 2 reached: {reached:?} {}", l.texts());
}

/// Step-to-step change of the commanded tilt (rad) over a trace window: (median, p95, max).
fn tilt_steps(trace: &[(f64, f64, f64, f64)]) -> (f64, f64, f64) {
    let mut d: Vec<f64> = trace.windows(2).map(|w| (w[1].1 - w[0].1).abs()).collect();
    d.sort_by(f64::total_cmp);
    let at = |p: f64| d[((d.len() - 1) as f64 * p).round() as usize];
    (at(0.5), at(0.95), at(1.0))
}

#[test]
fn regress_14_6_the_attitude_command_does_not_chatter_on_ardupilot() {
    let mut l = Loop::new(FakeCopter::new(GUIDED, true), cfg());
    goal_ned(&mut l.b, 6.0, 0.0, -2.5);
    l.run_until(12.0);
    let (median, p95, max) = tilt_steps(&l.trace);
    let deg = f64::to_degrees;
    println!("tilt command step median {:.2}° p95 {:.2}° max {:.2}°", deg(median), deg(p95), deg(max));
    // Before: p95 49° per 20 ms (±19° bang-bang). ArduPilot's own default angle rate limit
    // (ATC_RATE_*_MAX 0 = none, ANGLE_MAX 30°) would take that in 0.1 s; the bridge's
    // FP_TILT_RATE default is the bound.
    let bound = l.b.config().tilt_rate_radps_for(fieldpilot::bridge::profile::Profile::ArduPilot) * 0.02;
    assert!(max <= bound + 1e-6, "max step {:.2}° > {:.2}°", deg(max), deg(bound));
    assert!(p95 < 3f64.to_radians(), "p95 {:.2}°", deg(p95));
    let at = (l.ap.p - Vector3::new(6.0, 0.0, -2.5)).norm();
    assert!(at < 0.1, "holds the goal to < 0.1 m: {at:.3} m");
    let cruise = l.trace.iter().map(|s| s.3).fold(0.0, f64::max);
    // The shipped networks' natural velocity is 0.59 m/s, not the paper's ṽ = 1.5 (see
    // docs/experiments.md): with the paper's ṽ the cruise is v̄ · 0.59 / 1.5.
    assert!((cruise - 2.0 * 0.59 / 1.5).abs() < 0.15, "cruise {cruise:.2} m/s");
    // With ṽ measured (`--v-tilde measured`), the cruise is v̄.
    let mut c = cfg();
    let cascade = fieldpilot::control::DrlCascade::shipped(Quadrotor::new(VehicleParams::cf2x()));
    c.apf.v_tilde_mps = fieldpilot::control::natural_velocity(&cascade, c.apf.clip_m).unwrap();
    let mut l = Loop::new(FakeCopter::new(GUIDED, true), c);
    goal_ned(&mut l.b, 12.0, 0.0, -2.5);
    l.run_until(16.0);
    let cruise = l.trace.iter().map(|s| s.3).fold(0.0, f64::max);
    let at = (l.ap.p - Vector3::new(12.0, 0.0, -2.5)).norm();
    let (_, p95, _) = tilt_steps(&l.trace);
    println!("ṽ measured: cruise {cruise:.2} m/s, at {at:.3} m, step p95 {:.2}°", deg(p95));
    assert!((cruise - 2.0).abs() < 0.2, "cruise {cruise:.2} m/s, v̄ 2");
    assert!(at < 0.1, "holds the goal to < 0.1 m: {at:.3} m");
}

#[test]
fn regress_14_7_guid_options_without_the_thrust_bit_is_refused_with_a_reason() {
    let mut ap = FakeCopter::new(GUIDED, true);
    ap.guid_options = 0.0;
    let mut l = Loop::new(ap, cfg());
    goal_ned(&mut l.b, 1.0, 0.0, -2.5);
    l.run_until(3.0);
    assert_eq!(l.setpoints(), 0, "thrust would be read as a climb rate");
    let texts = l.texts();
    assert!(texts.contains("GUID_OPTIONS"), "{texts}");
    assert!(matches!(l.b.blocker(), Some(fieldpilot::bridge::Blocker::GuidOptions(0))));
}

#[test]
fn regress_14_8_an_ack_addressed_to_another_client_is_not_taken_as_the_bridges() {
    let mut ap = FakeCopter::new(GUIDED, true);
    ap.foreign_acks = true;
    let mut l = Loop::new(ap, cfg());
    goal_ned(&mut l.b, 1.0, 0.0, -2.5);
    l.run_until(2.0);
    // Each SET_MESSAGE_INTERVAL is sent after the previous one's ACK: with the foreign ACK
    // taken as the bridge's, every second stream would be skipped.
    let asked: Vec<u32> = l
        .sent
        .iter()
        .filter_map(|(_, msg)| match msg {
            Msg::Std(m::MavMessage::COMMAND_LONG(c)) if c.command == m::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                Some(c.param1 as u32)
            }
            _ => None,
        })
        .collect();
    let want: Vec<u32> = fieldpilot::bridge::profile::Profile::ArduPilot
        .streams(ids::OBSTACLE_DISTANCE_3D)
        .into_iter()
        .map(|(id, _)| id)
        .collect();
    assert_eq!(asked, want);
}

#[test]
fn regress_14_10_actuators_are_refused_on_ardupilot_with_a_whole_reason() {
    let mut c = cfg();
    c.output = Output::Actuators;
    let mut l = Loop::new(FakeCopter::new(GUIDED, true), c);
    goal_ned(&mut l.b, 1.0, 0.0, -2.5);
    // ArduCopter answers REQUEST_MESSAGE(AUTOPILOT_VERSION) with its own version.
    let v = Msg::Std(m::MavMessage::AUTOPILOT_VERSION(m::AUTOPILOT_VERSION_DATA {
        flight_custom_version: *b"2598e9d4",
        ..Default::default()
    }));
    l.b.handle(&v, 1, 1, 0.0, &mut Vec::new());
    l.run_until(2.0);
    let motors = l.sent.iter().filter(|(_, msg)| matches!(msg, Msg::Own(_))).count();
    assert_eq!(motors, 0);
    let texts = l.texts();
    let refusal = texts.lines().find(|t| t.contains("actuators")).unwrap_or_default().to_string();
    assert!(refusal.len() > 50 && refusal.contains("ArduPilot"), "the reason, whole (> 50 characters): {texts}");
}

#[test]
fn regress_14_6_position_output_the_autopilot_tracks_the_model_the_cascade_flies_and_holds_the_goal() {
    // The attitude output on an airframe whose attitude lags: the fake's 0.1 s, the position
    // output on the same airframe: the autopilot's position loop tracks the CF2X model.
    let goal = Vector3::new(6.0, 0.0, -2.5);
    let mut c = cfg();
    c.output = Output::Position;
    let mut ap = FakeCopter::new(GUIDED, true);
    ap.guid_options = 0.0; // thrust semantics do not matter to a position target
    let mut l = Loop::new(ap, c);
    goal_ned(&mut l.b, goal.x, goal.y, goal.z);
    let mut hold_max: f64 = 0.0;
    let mut speed_max: f64 = 0.0;
    while l.ap.t_s < 20.0 {
        l.run_until(l.ap.t_s + 0.1);
        speed_max = speed_max.max(l.ap.v.norm());
        if l.ap.t_s > 14.0 {
            hold_max = hold_max.max((l.ap.p - goal).norm());
        }
    }
    let targets: Vec<&m::SET_POSITION_TARGET_LOCAL_NED_DATA> = l
        .sent
        .iter()
        .filter_map(|(_, msg)| match msg {
            Msg::Std(m::MavMessage::SET_POSITION_TARGET_LOCAL_NED(s)) => Some(s),
            _ => None,
        })
        .collect();
    assert!(targets.len() > 500, "{} position targets: {}", targets.len(), l.texts());
    assert_eq!(l.setpoints(), 0, "no attitude setpoint");
    use m::PositionTargetTypemask as T;
    for s in &targets {
        assert_eq!(s.coordinate_frame, m::MavFrame::MAV_FRAME_LOCAL_NED);
        assert!(
            s.type_mask.contains(T::POSITION_TARGET_TYPEMASK_AX_IGNORE | T::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
        );
        assert!(!s.type_mask.intersects(T::POSITION_TARGET_TYPEMASK_X_IGNORE | T::POSITION_TARGET_TYPEMASK_VX_IGNORE));
    }
    // The last target is the goal the model holds (NED, as sent).
    let last = targets.last().unwrap();
    let at = (Vector3::new(f64::from(last.x), f64::from(last.y), f64::from(last.z)) - goal).norm();
    println!(
        "position output: hold max {hold_max:.3} m, speed max {speed_max:.2} m/s, last target {at:.3} m from the goal"
    );
    assert!(at < 0.05, "the model holds the goal: {at:.3} m");
    assert!(hold_max < 0.05, "the vehicle holds the goal to {hold_max:.3} m");
    assert!(speed_max > 0.5 && speed_max < 1.5, "the model's cruise (ṽ = 1.5): {speed_max:.2} m/s");
    assert_eq!(l.b.stats().reference_resyncs, 0, "the autopilot kept up with the model");
}
