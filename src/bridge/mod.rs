//! `fieldpilot bridge`'s core: one companion-computer controller per vehicle. MAVLink in
//! (state, proximity, heartbeats, goals), the paper's APF + DRL hierarchy, setpoints out.
//! Pure: no sockets, no clock — the shell passes the time of arrival, and everything to send
//! comes back as messages.
//!
//! Data flow per control tick: ODOMETRY (position, attitude, velocity, rates at one time)
//! closes a tick; the obstacles are the closest points of the same time from
//! OBSTACLE_DISTANCE_3D, or the clustered OBSTACLE_DISTANCE scan (`sensors::scan_obstacles`,
//! the function `fieldpilot eval` evaluates); the ApfDrlController gives a desired attitude
//! and thrust (`--output attitude`, SET_ATTITUDE_TARGET) or motor commands (`--output
//! actuators`, FIELDPILOT_MOTOR_SETPOINT), stamped with the state's time_boot_ms so a
//! lockstep simulator advances exactly once per answer.
//!
//! Safety: state or proximity older than `stale_s` → the autopilot is told to Hold and the
//! bridge stops sending setpoints; no autopilot heartbeat for `heartbeat_timeout_s` → stop
//! commanding; a non-finite or out-of-range setpoint is never sent (Hold instead); tilt
//! is limited to `max_tilt_rad`.

pub mod params;

use crate::control::apf::{ApfParams, ApfVariant};
use crate::control::{ApfDrlController, DrlCascade, PositionTarget};
use crate::error::ConfigError;
use crate::frames::{attitude_enu_flu_to_ned_frd, attitude_ned_frd_to_enu_flu, enu_to_ned, frd_to_flu, ned_to_enu};
use crate::link::Msg;
use crate::link::dialect::{own, statustext, std_msgs as m};
use crate::math::Vec3;
use crate::sensors::{ClusterParams, ObstacleId, ProximityReading, Scan, scan_obstacles};
use crate::sitl::mission::{Geo, MissionItem, cmd as mcmd, frame as mframe};
use crate::vehicle::{MotorCommand, Quadrotor, RigidBodyState};
use nalgebra::{Quaternion, UnitQuaternion};

/// MAV_COMP_ID_OBSTACLE_AVOIDANCE.
pub const BRIDGE_COMPID: u8 = 196;

/// What the bridge sends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// SET_ATTITUDE_TARGET (type_mask 7): attitude + thrust normalised to the vehicle's
    /// maximum thrust — PX4 OFFBOARD. (ArduPilot GUIDED reads thrust as a climb rate unless
    /// GUID_OPTIONS bit 3 is set; see the README.)
    Attitude,
    /// FIELDPILOT_MOTOR_SETPOINT: the whole cascade runs here, per-motor 0..1.
    Actuators,
}

/// Where obstacles come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObstacleSource {
    /// OBSTACLE_DISTANCE_3D closest points (what the paper's ideal sensor gives).
    Closest3d,
    /// The OBSTACLE_DISTANCE scan, clustered.
    Scan,
}

/// Bridge settings.
#[derive(Debug, Clone)]
pub struct BridgeConfig {
    /// System id of the vehicle this bridge flies.
    pub target_system: u8,
    /// The bridge's component id (default MAV_COMP_ID_OBSTACLE_AVOIDANCE).
    pub component_id: u8,
    /// APF parameters and variant.
    pub apf: ApfParams,
    /// Output kind.
    pub output: Output,
    /// Obstacle source.
    pub obstacles: ObstacleSource,
    /// Data older than this is stale (s). Default 0.5 (PX4's and ArduPilot's proximity timeout).
    pub stale_s: f64,
    /// No autopilot heartbeat for this long → stop commanding (s). Default 3 (MAVSDK's).
    pub heartbeat_timeout_s: f64,
    /// Largest commanded tilt (rad). Default 0.6.
    pub max_tilt_rad: f64,
    /// Distance that counts as reaching the goal (m). Default 0.1 (the paper's).
    pub reach_radius_m: f64,
    /// FIELDPILOT_APF_STATUS rate (Hz). Default 4.
    pub status_hz: f64,
    /// Take over when the autopilot enters AUTO.MISSION (as well as on MISSION_START
    /// addressed to the bridge).
    pub take_over_missions: bool,
    /// Also treat other vehicles seen in telemetry (GLOBAL_POSITION_INT of other system ids,
    /// e.g. forwarded by the autopilot) as obstacles of this radius (m) when the proximity
    /// sensor does not already see them; 0 = off.
    pub peer_radius_m: f64,
    /// How long a closest-point obstacle reading stays in use when no newer reading of that
    /// obstacle arrives (s of the autopilot's time). Default 0.1 (5 ticks at 50 Hz): a lost
    /// or late OBSTACLE_DISTANCE_3D does not make the obstacle vanish. 0 = only readings
    /// of the state's own time.
    pub obstacle_hold_s: f64,
}

impl BridgeConfig {
    /// The paper's controller 1 for system `sysid`, attitude output, closest-point obstacles.
    pub fn new(sysid: u8) -> Self {
        Self {
            target_system: sysid,
            component_id: BRIDGE_COMPID,
            apf: ApfParams::default(),
            output: Output::Attitude,
            obstacles: ObstacleSource::Closest3d,
            stale_s: 0.5,
            heartbeat_timeout_s: 3.0,
            max_tilt_rad: 0.6,
            reach_radius_m: 0.1,
            status_hz: 4.0,
            take_over_missions: false,
            peer_radius_m: 0.0,
            obstacle_hold_s: 0.1,
        }
    }

    /// Checks every value.
    ///
    /// # Errors
    /// [`ConfigError`] naming the bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.apf.validate()?;
        for (n, v) in [
            ("stale_s", self.stale_s),
            ("heartbeat_timeout_s", self.heartbeat_timeout_s),
            ("max_tilt_rad", self.max_tilt_rad),
            ("reach_radius_m", self.reach_radius_m),
            ("status_hz", self.status_hz),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError(format!("bridge.{n} must be finite and > 0 (got {v})")));
            }
        }
        if self.max_tilt_rad >= std::f64::consts::FRAC_PI_2 {
            return Err(ConfigError("bridge.max_tilt_rad must be below pi/2".into()));
        }
        if self.target_system == 0 {
            return Err(ConfigError("bridge target system must be 1..255".into()));
        }
        if !(self.obstacle_hold_s.is_finite() && (0.0..=self.stale_s).contains(&self.obstacle_hold_s)) {
            return Err(ConfigError(format!(
                "bridge.obstacle_hold_s must be within 0..stale_s (got {})",
                self.obstacle_hold_s
            )));
        }
        if !(self.peer_radius_m.is_finite() && self.peer_radius_m >= 0.0) {
            return Err(ConfigError(format!(
                "bridge.peer_radius_m must be finite and >= 0 (got {})",
                self.peer_radius_m
            )));
        }
        Ok(())
    }
}

/// What the bridge is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// No goal.
    Idle,
    /// Waiting for the autopilot (heartbeat, state, proximity, OFFBOARD).
    Waiting,
    /// Flying to the goal with avoidance.
    Flying,
    /// At the goal (within the reach radius), still holding it with avoidance.
    Reached,
    /// Data went stale: the autopilot was told to Hold.
    Holding,
    /// The autopilot's heartbeat is gone: not commanding.
    Lost,
    /// The autopilot left OFFBOARD after the bridge had taken over (a pilot, the ground
    /// station or a failsafe chose another mode): not commanding, and not taking over again,
    /// until a new goal or MISSION_START.
    Preempted,
    /// The mission is done and the vehicle is being handed back (land, RTL or Hold): the
    /// hand-back command is repeated and the last goal is held with setpoints until the
    /// autopilot shows the mode asked for, so a lost command can never leave the vehicle to
    /// the offboard-loss failsafe.
    HandingBack,
}

/// How a finished mission hands the vehicle back to the autopilot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Handover {
    /// NAV_LAND: PX4 AUTO.LAND.
    Land,
    /// NAV_RETURN_TO_LAUNCH: PX4 AUTO.RTL.
    ReturnToLaunch,
    /// DO_SET_MODE Hold: PX4 AUTO.LOITER.
    Hold,
}

impl Handover {
    /// PX4 (main, sub) mode the autopilot shows once it has taken the vehicle back.
    fn px4_mode(self) -> (u8, u8) {
        match self {
            Self::Land => (4, 6),
            Self::ReturnToLaunch => (4, 5),
            Self::Hold => (4, 3),
        }
    }

    fn command(self) -> m::MavCmd {
        match self {
            Self::Land => m::MavCmd::MAV_CMD_NAV_LAND,
            Self::ReturnToLaunch => m::MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
            Self::Hold => m::MavCmd::MAV_CMD_DO_SET_MODE,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Self::Land => "land",
            Self::ReturnToLaunch => "return",
            Self::Hold => "hold",
        }
    }
}

/// A hand-back in progress.
#[derive(Debug, Clone, Copy)]
struct Handback {
    how: Handover,
    /// The bridge's clock (s) and the autopilot's (time_boot_ms of the newest state) when the
    /// command was last sent: it is repeated after [`HANDBACK_REPEAT_S`] of either, so a run
    /// faster than real time (lockstep) repeats in simulated time, not only in wall time.
    sent_s: f64,
    sent_ms: Option<u32>,
    tries: u32,
    /// The failsafe's mode was seen and said so (once).
    failsafe_noted: bool,
}

/// Repeat period of the hand-back command (s, of the bridge's or the autopilot's clock),
/// well under PX4's COM_OF_LOSS_T default of 1 s.
const HANDBACK_REPEAT_S: f64 = 0.25;
/// Hand-back commands sent before a Land or Return that never shows falls back to Hold.
const HANDBACK_TRIES: u32 = 20;

/// Counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BridgeStats {
    /// Setpoints sent.
    pub setpoints: u64,
    /// Setpoints withheld because they were not finite.
    pub withheld: u64,
    /// Times the bridge commanded a hold on stale data.
    pub holds: u64,
    /// Setpoints sent again for a state that came again (lockstep re-send, duplicate).
    pub repeated: u64,
    /// Obstacle readings dropped because more than [`MAX_OBSTACLES`] were waiting or placed.
    pub obstacles_dropped: u64,
}

/// The control period the state stream is expected at (PX4's 50 Hz ODOMETRY in the sim).
const NOMINAL_DT_S: f64 = 0.02;
/// Longest time step the APF's time difference is taken over (a gap longer than this is a
/// restart, not a step).
const MAX_DT_S: f64 = 0.1;
/// Bound on obstacle readings waiting for their state and on obstacles placed.
pub const MAX_OBSTACLES: usize = 256;

#[derive(Debug, Clone)]
struct Estimate {
    state: RigidBodyState,
    boot_ms: u32,
    rx_s: f64,
}

/// One vehicle's bridge.
#[derive(Debug)]
pub struct Bridge {
    cfg: BridgeConfig,
    ctrl: ApfDrlController,
    model: Quadrotor,
    estimate: Option<Estimate>,
    obstacles: Vec<ProximityReading>,
    obstacles_rx_s: Option<f64>,
    /// OBSTACLE_DISTANCE_3D not placed yet (their state has not arrived): time_boot_ms,
    /// obstacle id, vector in body FLU, max distance.
    pending: Vec<(u32, u16, Vec3, f64)>,
    /// Obstacles placed in the local frame, the newest reading per id: id, time_boot_ms,
    /// closest point, max distance. A reading lives `obstacle_hold_s` of state time, so one
    /// lost or late message does not make an obstacle vanish for a tick.
    placed: Vec<(u16, u32, Vec3, f64)>,
    /// The last states (time_boot_ms, position, attitude) to place late readings with.
    recent: std::collections::VecDeque<(u32, Vec3, UnitQuaternion<f64>)>,
    /// The last setpoint and the state time it answers: repeated when that state comes
    /// again (a lockstep re-send after a lost setpoint).
    last_setpoint: Option<(u32, Msg)>,
    /// Time since the previous state (s), for the APF's time difference.
    state_dt_s: f64,
    goal: Option<(Vec3, f64)>,
    heartbeat_rx_s: Option<f64>,
    mode: (u8, u8),
    armed: bool,
    state: State,
    stats: BridgeStats,
    last_heartbeat_tx_s: f64,
    last_status_tx_s: f64,
    last_mode_request_s: f64,
    streams_requested: bool,
    /// Message ids whose 50 Hz interval the autopilot has not acknowledged yet, requested one
    /// at a time (a COMMAND_ACK does not say which request it answers) and again with every
    /// heartbeat until acknowledged: a lost request must not leave a stream at its default.
    streams_todo: Vec<u32>,
    download: Option<Download>,
    mission: Option<MissionRun>,
    home: Option<(Geo, Vec3)>,
    landed: Option<m::MavLandedState>,
    last_step_request_s: f64,
    last_set_current_s: f64,
    /// OFFBOARD was seen under this bridge's setpoints since the goal was set.
    took_over: bool,
    /// The mission's hand-back (land / RTL / hold) in progress.
    handback: Option<Handback>,
    /// HEARTBEAT.system_status of the autopilot: PX4 reports MAV_STATE_CRITICAL while a
    /// failsafe is active (`streams/HEARTBEAT.hpp`), which tells a failsafe's mode change
    /// from a pilot's.
    autopilot_failsafe: bool,
    /// Attitude from ATTITUDE_QUATERNION (for autopilots without ODOMETRY, e.g. ArduPilot).
    att: Option<(UnitQuaternion<f64>, Vec3)>,
    odometry_rx_s: Option<f64>,
    /// The autopilot's current mission item (MISSION_CURRENT): a restarted bridge resumes there.
    autopilot_current: Option<u16>,
    /// Other vehicles from their GLOBAL_POSITION_INT: system id → (lat, lon, alt AMSL, rx time).
    peers: Vec<(u8, Geo, f64)>,
}

/// A mission download from the autopilot in progress.
#[derive(Debug, Clone)]
struct Download {
    count: Option<u16>,
    items: Vec<MissionItem>,
    /// When the last answer (count or item) arrived, or the download started.
    progress_s: f64,
    /// Requests repeated since that answer.
    retries: u32,
}

/// The mission protocol's per-request timeout (mavlink.io: "timeout"; 0.5 s here, well above
/// a loopback round trip) and the retries before the download starts over.
const DOWNLOAD_TIMEOUT_S: f64 = 0.5;
const DOWNLOAD_RETRIES: u32 = 5;

/// Flying a downloaded mission with avoidance.
#[derive(Debug, Clone)]
struct MissionRun {
    items: Vec<MissionItem>,
    current: usize,
    phase: MissionPhase,
    hold_until_s: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum MissionPhase {
    /// Arming and the autopilot's own takeoff (AUTO.TAKEOFF), from the ground.
    TakeOff,
    /// Flying items with avoidance.
    Items,
    /// Handed back to the autopilot (land / RTL / hold): done.
    Done,
}

impl Bridge {
    /// A bridge with validated settings.
    ///
    /// # Errors
    /// [`ConfigError`] for bad settings.
    pub fn try_new(cfg: BridgeConfig, model: Quadrotor) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let ctrl = ApfDrlController::try_new(DrlCascade::shipped(model.clone()), cfg.apf)?;
        Ok(Self {
            cfg,
            ctrl,
            model,
            estimate: None,
            obstacles: Vec::new(),
            obstacles_rx_s: None,
            pending: Vec::new(),
            placed: Vec::new(),
            recent: std::collections::VecDeque::new(),
            last_setpoint: None,
            state_dt_s: NOMINAL_DT_S,
            goal: None,
            heartbeat_rx_s: None,
            mode: (0, 0),
            armed: false,
            state: State::Idle,
            stats: BridgeStats::default(),
            last_heartbeat_tx_s: f64::NEG_INFINITY,
            last_status_tx_s: f64::NEG_INFINITY,
            last_mode_request_s: f64::NEG_INFINITY,
            streams_requested: false,
            streams_todo: Vec::new(),
            download: None,
            mission: None,
            home: None,
            landed: None,
            last_step_request_s: f64::NEG_INFINITY,
            last_set_current_s: f64::NEG_INFINITY,
            took_over: false,
            handback: None,
            autopilot_failsafe: false,
            att: None,
            odometry_rx_s: None,
            autopilot_current: None,
            peers: Vec::new(),
        })
    }

    /// What it is doing.
    pub fn state(&self) -> State {
        self.state
    }

    /// Counters.
    pub fn stats(&self) -> BridgeStats {
        self.stats
    }

    /// The last state estimate (local ENU about the autopilot's home).
    pub fn estimate(&self) -> Option<&RigidBodyState> {
        self.estimate.as_ref().map(|e| &e.state)
    }

    /// Sets the goal: a position in the autopilot's local frame as ENU (m) and a heading.
    pub fn set_goal(&mut self, position_enu_m: Vec3, yaw_rad: f64, out: &mut Vec<Msg>) {
        self.goal = Some((position_enu_m, yaw_rad));
        self.took_over = false;
        self.handback = None;
        self.ctrl_reset();
        self.set_state(State::Waiting, out);
    }

    fn ctrl_reset(&mut self) {
        use crate::control::Controller;
        let obstacles = std::mem::take(&mut self.obstacles);
        self.ctrl.reset();
        self.obstacles = obstacles;
    }

    fn set_state(&mut self, s: State, out: &mut Vec<Msg>) {
        if self.state != s {
            if s == State::Waiting {
                // A new take-over: OFFBOARD has to be seen again before leaving it preempts.
                self.took_over = false;
            }
            self.state = s;
            let text = match s {
                State::Idle => "fieldpilot: idle".to_string(),
                State::Waiting => "fieldpilot: goal set, waiting for offboard".to_string(),
                State::Flying => "fieldpilot: flying with avoidance".to_string(),
                State::Reached => "fieldpilot: goal reached".to_string(),
                State::Holding => "fieldpilot: stale data, holding".to_string(),
                State::Lost => "fieldpilot: autopilot heartbeat lost, not commanding".to_string(),
                State::Preempted => {
                    format!("fieldpilot: preempted (mode {}.{}), not commanding", self.mode.0, self.mode.1)
                }
                State::HandingBack => {
                    let how = self.handback.map_or("hold", |h| h.how.name());
                    format!("fieldpilot: mission complete, handing back ({how})")
                }
            };
            let sev = match s {
                State::Holding | State::Lost | State::Preempted => m::MavSeverity::MAV_SEVERITY_WARNING,
                _ => m::MavSeverity::MAV_SEVERITY_INFO,
            };
            out.push(statustext(sev, &text));
        }
    }

    fn command(&self, command: m::MavCmd, p: [f32; 7]) -> Msg {
        Msg::Std(m::MavMessage::COMMAND_LONG(m::COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command,
            target_system: self.cfg.target_system,
            target_component: 1,
            confirmation: 0,
        }))
    }

    /// DO_SET_MODE to Hold (AUTO.LOITER).
    fn hold_command(&self) -> Msg {
        self.command(m::MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 3.0, 0.0, 0.0, 0.0, 0.0])
    }

    fn set_interval(&self, id: u32, hz: f32) -> Msg {
        self.command(m::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, [id as f32, 1e6 / hz, 0.0, 0.0, 0.0, 0.0, 0.0])
    }

    fn hold(&mut self, now_s: f64, out: &mut Vec<Msg>) {
        if self.mode != (4, 3) && now_s - self.last_mode_request_s > 0.5 {
            self.last_mode_request_s = now_s;
            self.stats.holds += 1;
            out.push(self.hold_command());
        }
    }

    /// Handles a message from system `sys`, component `comp`, received at `now_s`. Returns
    /// after appending what to send (setpoints are answered at once, on the state's time).
    pub fn handle(&mut self, msg: &Msg, sys: u8, comp: u8, now_s: f64, out: &mut Vec<Msg>) {
        let from_autopilot = sys == self.cfg.target_system && comp == 1;
        match msg {
            Msg::Std(m::MavMessage::HEARTBEAT(h)) if from_autopilot => {
                self.heartbeat_rx_s = Some(now_s);
                self.mode = (((h.custom_mode >> 16) & 0xFF) as u8, ((h.custom_mode >> 24) & 0xFF) as u8);
                self.armed = h.base_mode.contains(m::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                self.autopilot_failsafe = h.system_status == m::MavState::MAV_STATE_CRITICAL;
                if self.state == State::HandingBack {
                    self.handback_progress(now_s, out);
                }
                if matches!(self.state, State::Waiting | State::Flying | State::Reached) {
                    if self.mode == (6, 0) {
                        self.took_over = true;
                    } else if self.took_over {
                        // Someone else chose the mode: never fight a pilot, a ground station
                        // or a failsafe for the vehicle.
                        self.took_over = false;
                        self.goal = None;
                        self.mission = None;
                        self.set_state(State::Preempted, out);
                    }
                }
                if self.cfg.take_over_missions
                    && self.mode == (4, 4)
                    && self.download.is_none()
                    && self.mission.as_ref().is_none_or(|r| r.phase == MissionPhase::Done)
                {
                    self.start_download(now_s, out);
                }
                if !self.streams_requested {
                    // ODOMETRY closes a tick; the obstacles must come every tick too.
                    self.streams_requested = true;
                    let obstacles = match self.cfg.obstacles {
                        ObstacleSource::Closest3d => 11037,
                        ObstacleSource::Scan => 330,
                    };
                    self.streams_todo = vec![331, obstacles];
                }
                if let Some(&id) = self.streams_todo.first() {
                    out.push(self.set_interval(id, 50.0));
                }
            }
            Msg::Std(m::MavMessage::OBSTACLE_DISTANCE(d)) if from_autopilot => {
                if self.cfg.obstacles == ObstacleSource::Scan
                    && let Some(e) = &self.estimate
                {
                    let scan = scan_of(d);
                    let yaw = e.state.attitude.euler_angles().2;
                    let frame_yaw =
                        if d.frame == m::MavFrame::MAV_FRAME_BODY_FRD { yaw } else { std::f64::consts::FRAC_PI_2 };
                    scan_obstacles(
                        &scan,
                        &e.state.position_m,
                        frame_yaw,
                        &ClusterParams::default(),
                        self.cfg.apf.sensing_range_m,
                        &mut self.obstacles,
                    );
                }
                // Either way the sensor is alive.
                self.obstacles_rx_s = Some(now_s);
            }
            Msg::Std(m::MavMessage::OBSTACLE_DISTANCE_3D(d))
                if from_autopilot && self.cfg.obstacles == ObstacleSource::Closest3d =>
            {
                self.obstacles_rx_s = Some(now_s);
                let body = frd_to_flu(&Vec3::new(f64::from(d.x), f64::from(d.y), f64::from(d.z)));
                if d.frame == m::MavFrame::MAV_FRAME_BODY_FRD
                    && body.iter().all(|x| x.is_finite())
                    && f64::from(d.max_distance).is_finite()
                {
                    // Placed with the state of the same time_boot_ms (ArduPilot's batch
                    // rule) when that arrives; a duplicate replaces its copy.
                    self.pending.retain(|(t, id, _, _)| !(*t == d.time_boot_ms && *id == d.obstacle_id));
                    if self.pending.len() >= MAX_OBSTACLES {
                        self.pending.remove(0);
                        self.stats.obstacles_dropped += 1;
                    }
                    self.pending.push((d.time_boot_ms, d.obstacle_id, body, f64::from(d.max_distance)));
                }
            }
            Msg::Std(m::MavMessage::ATTITUDE_QUATERNION(a)) if from_autopilot => {
                let q = Quaternion::new(f64::from(a.q1), f64::from(a.q2), f64::from(a.q3), f64::from(a.q4));
                let rates = Vec3::new(f64::from(a.rollspeed), f64::from(a.pitchspeed), f64::from(a.yawspeed));
                if q.coords.iter().all(|x| x.is_finite())
                    && (q.norm() - 1.0).abs() < 1e-3
                    && rates.iter().all(|x| x.is_finite())
                {
                    self.att =
                        Some((attitude_ned_frd_to_enu_flu(&UnitQuaternion::from_quaternion(q)), frd_to_flu(&rates)));
                }
            }
            Msg::Std(m::MavMessage::LOCAL_POSITION_NED(l)) if from_autopilot => {
                // Without ODOMETRY (ArduPilot streams LOCAL_POSITION_NED + ATTITUDE_QUATERNION),
                // the estimate is their combination and LOCAL_POSITION_NED closes the tick.
                if self.odometry_rx_s.is_some_and(|t| now_s - t <= self.cfg.stale_s) {
                    return;
                }
                let Some((attitude, rates)) = self.att else { return };
                let v = [l.x, l.y, l.z, l.vx, l.vy, l.vz];
                if !v.iter().all(|x| x.is_finite()) {
                    return;
                }
                let st = RigidBodyState {
                    position_m: ned_to_enu(&Vec3::new(f64::from(l.x), f64::from(l.y), f64::from(l.z))),
                    velocity_mps: ned_to_enu(&Vec3::new(f64::from(l.vx), f64::from(l.vy), f64::from(l.vz))),
                    attitude,
                    body_rate_radps: rates,
                    rotor_rpm: [0.0; 4],
                };
                self.on_state(st, l.time_boot_ms, now_s, out);
            }
            Msg::Std(m::MavMessage::ODOMETRY(o)) if from_autopilot => {
                let Some(st) = state_of(o) else { return };
                self.odometry_rx_s = Some(now_s);
                self.on_state(st, (o.time_usec / 1000) as u32, now_s, out);
            }
            Msg::Std(m::MavMessage::EXTENDED_SYS_STATE(x)) if from_autopilot => self.landed = Some(x.landed_state),
            Msg::Std(m::MavMessage::MISSION_CURRENT(c)) if from_autopilot => self.autopilot_current = Some(c.seq),
            Msg::Std(m::MavMessage::GLOBAL_POSITION_INT(g))
                if self.cfg.peer_radius_m > 0.0 && sys != self.cfg.target_system && comp == 1 =>
            {
                let geo = Geo {
                    lat_deg: f64::from(g.lat) * 1e-7,
                    lon_deg: f64::from(g.lon) * 1e-7,
                    alt_m: f64::from(g.alt) * 1e-3,
                };
                self.peers.retain(|(s, _, _)| *s != sys);
                self.peers.push((sys, geo, now_s));
                if self.home.is_none() && now_s - self.last_step_request_s > 1.0 {
                    self.last_step_request_s = now_s;
                    out.push(self.command(m::MavCmd::MAV_CMD_REQUEST_MESSAGE, [242.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
                }
            }
            Msg::Std(m::MavMessage::HOME_POSITION(h)) if from_autopilot => {
                let geo = Geo {
                    lat_deg: f64::from(h.latitude) * 1e-7,
                    lon_deg: f64::from(h.longitude) * 1e-7,
                    alt_m: f64::from(h.altitude) * 1e-3,
                };
                let local = ned_to_enu(&Vec3::new(f64::from(h.x), f64::from(h.y), f64::from(h.z)));
                if geo.lat_deg.is_finite() && geo.lon_deg.is_finite() && local.iter().all(|x| x.is_finite()) {
                    self.home = Some((geo, local));
                }
            }
            Msg::Std(m::MavMessage::MISSION_COUNT(c))
                if from_autopilot && c.target_component == self.cfg.component_id =>
            {
                if let Some(d) = self.download.as_mut() {
                    d.count = Some(c.count);
                    d.items.clear();
                    (d.progress_s, d.retries) = (now_s, 0);
                    if c.count == 0 {
                        self.download = None;
                        out.push(statustext(
                            m::MavSeverity::MAV_SEVERITY_WARNING,
                            "fieldpilot: the autopilot has no mission",
                        ));
                    } else {
                        out.push(self.request_item(0));
                    }
                }
            }
            Msg::Std(m::MavMessage::MISSION_ITEM_INT(it))
                if from_autopilot && it.target_component == self.cfg.component_id =>
            {
                self.mission_item(it, now_s, out);
            }
            Msg::Std(m::MavMessage::COMMAND_ACK(a))
                if from_autopilot
                    && (a.target_component == self.cfg.component_id || a.target_component == 0)
                    && self.handback.is_some_and(|h| h.how.command() == a.command) =>
            {
                self.handback_ack(a.result, out);
            }
            Msg::Std(m::MavMessage::COMMAND_ACK(a))
                if from_autopilot
                    && a.command == m::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
                    && !self.streams_todo.is_empty() =>
            {
                let id = self.streams_todo.remove(0);
                if a.result != m::MavResult::MAV_RESULT_ACCEPTED {
                    out.push(statustext(
                        m::MavSeverity::MAV_SEVERITY_WARNING,
                        &format!("fieldpilot: autopilot refused the 50 Hz interval of message {id} ({:?})", a.result),
                    ));
                }
                if let Some(&next) = self.streams_todo.first() {
                    out.push(self.set_interval(next, 50.0));
                }
            }
            Msg::Std(m::MavMessage::COMMAND_LONG(c))
                if c.target_component == self.cfg.component_id
                    && (c.target_system == self.cfg.target_system || c.target_system == 0) =>
            {
                let result = match c.command {
                    m::MavCmd::MAV_CMD_MISSION_START => {
                        self.start_download(now_s, out);
                        m::MavResult::MAV_RESULT_ACCEPTED
                    }
                    _ => m::MavResult::MAV_RESULT_UNSUPPORTED,
                };
                out.push(Msg::Std(m::MavMessage::COMMAND_ACK(m::COMMAND_ACK_DATA {
                    command: c.command,
                    result,
                    progress: 0,
                    result_param2: 0,
                    target_system: sys,
                    target_component: comp,
                })));
            }
            Msg::Std(m::MavMessage::PARAM_REQUEST_LIST(r)) if r.target_component == self.cfg.component_id => {
                for i in 0..params::NAMES.len() {
                    out.push(self.param_value(i));
                }
            }
            Msg::Std(m::MavMessage::PARAM_REQUEST_READ(r)) if r.target_component == self.cfg.component_id => {
                let i = if r.param_index >= 0 {
                    Some(r.param_index as usize).filter(|i| *i < params::NAMES.len())
                } else {
                    r.param_id.to_str().ok().and_then(|n| params::NAMES.iter().position(|x| *x == n))
                };
                if let Some(i) = i {
                    out.push(self.param_value(i));
                }
            }
            Msg::Std(m::MavMessage::PARAM_SET(p)) if p.target_component == self.cfg.component_id => {
                let name = p.param_id.to_str().unwrap_or("").to_string();
                let Some(i) = params::NAMES.iter().position(|x| *x == name) else {
                    out.push(statustext(
                        m::MavSeverity::MAV_SEVERITY_WARNING,
                        &format!("fieldpilot: no parameter {name}"),
                    ));
                    return;
                };
                let v = if params::is_int(&name) {
                    let bits = f64::from(p.param_value.to_bits().cast_signed());
                    if p.param_value.is_finite() && p.param_value.abs() >= 1e-30 {
                        f64::from(p.param_value)
                    } else {
                        bits
                    }
                } else {
                    f64::from(p.param_value)
                };
                match params::set(&self.cfg, &name, v).and_then(|c| {
                    ApfDrlController::try_new(DrlCascade::shipped(self.model.clone()), c.apf)
                        .map(|k| (c, k))
                        .map_err(|e| e.to_string())
                }) {
                    Ok((c, k)) => {
                        self.cfg = c;
                        self.ctrl = k;
                    }
                    // STATUSTEXT holds 50 characters: the name and the reason, nothing else.
                    Err(e) => out.push(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, &format!("{name}: {e}"))),
                }
                out.push(self.param_value(i));
            }
            Msg::Std(m::MavMessage::SET_POSITION_TARGET_LOCAL_NED(t))
                if t.target_system == self.cfg.target_system
                    && t.target_component == self.cfg.component_id
                    && t.coordinate_frame == m::MavFrame::MAV_FRAME_LOCAL_NED =>
            {
                let p = ned_to_enu(&Vec3::new(f64::from(t.x), f64::from(t.y), f64::from(t.z)));
                let yaw = if t.yaw.is_finite() {
                    crate::frames::yaw_ned_to_enu(f64::from(t.yaw))
                } else {
                    self.goal.map_or(0.0, |g| g.1)
                };
                if p.iter().all(|x| x.is_finite()) {
                    self.set_goal(p, yaw, out);
                }
            }
            _ => {}
        }
    }

    /// A state of time `boot_ms` closes a tick: answered with a setpoint unless it is old.
    fn on_state(&mut self, st: RigidBodyState, boot_ms: u32, now_s: f64, out: &mut Vec<Msg>) {
        let mut dt = NOMINAL_DT_S;
        if let Some(e) = &self.estimate {
            if boot_ms.saturating_add(1000) < e.boot_ms {
                // Time went back by more than a second: the autopilot rebooted (or the
                // simulator restarted). Whatever was being flown is void.
                self.autopilot_rebooted(out);
            } else if boot_ms == e.boot_ms {
                // The same state again: a lockstep re-send because our answer was lost, or a
                // duplicate on the way. Answer it again, identically.
                if let Some((t, sp)) = &self.last_setpoint
                    && *t == boot_ms
                {
                    out.push(sp.clone());
                    self.stats.repeated += 1;
                }
                return;
            } else if boot_ms < e.boot_ms {
                // A late, reordered state: superseded.
                return;
            } else {
                dt = (f64::from(boot_ms - e.boot_ms) / 1000.0).min(MAX_DT_S);
            }
        }
        self.state_dt_s = dt;
        let (p, q) = (st.position_m, st.attitude);
        self.estimate = Some(Estimate { state: st, boot_ms, rx_s: now_s });
        if self.cfg.obstacles == ObstacleSource::Closest3d {
            self.place_obstacles(boot_ms, p, q);
        }
        self.control(now_s, out);
    }

    /// The closest-point obstacles at time `boot_ms`: every reading not newer than this state
    /// is placed in the local frame (with the state of its own time when that is known), the
    /// newest reading per obstacle is kept for `obstacle_hold_s`, and those within their
    /// sensor's range of the vehicle now are what the APF sees.
    fn place_obstacles(&mut self, boot_ms: u32, p: Vec3, q: UnitQuaternion<f64>) {
        if self.recent.len() >= 16 {
            self.recent.pop_front();
        }
        self.recent.push_back((boot_ms, p, q));
        let hold_ms = (self.cfg.obstacle_hold_s * 1000.0).round() as u32;
        let (recent, placed, stats) = (&self.recent, &mut self.placed, &mut self.stats);
        self.pending.retain(|&(t, id, body, max)| {
            if t > boot_ms {
                // A reading ahead of its (late) state: kept for that state, within reason.
                return t - boot_ms <= 1000;
            }
            if boot_ms - t > hold_ms {
                return false;
            }
            let (pt, qt) = recent.iter().rev().find(|r| r.0 == t).map_or((p, q), |r| (r.1, r.2));
            let w = qt * body;
            let point = Vec3::new(pt.x + w.x, pt.y + w.y, pt.z);
            match placed.iter_mut().find(|x| x.0 == id) {
                Some(x) if x.1 > t => {}
                Some(x) => *x = (id, t, point, max),
                None => {
                    if placed.len() >= MAX_OBSTACLES {
                        placed.remove(0);
                        stats.obstacles_dropped += 1;
                    }
                    placed.push((id, t, point, max));
                }
            }
            false
        });
        self.placed.retain(|x| boot_ms.saturating_sub(x.1) <= hold_ms);
        self.obstacles.clear();
        for (id, _, point, max) in &self.placed {
            let dist = (point.xy() - p.xy()).norm();
            if dist.is_finite() && dist <= *max {
                self.obstacles.push(ProximityReading {
                    id: ObstacleId::Sensed(usize::from(*id)),
                    closest_point_m: Vec3::new(point.x, point.y, p.z),
                    horizontal_distance_m: dist,
                    surface_radius_m: f64::INFINITY,
                });
            }
        }
    }

    /// Other vehicles from telemetry (fresh within `stale_s`), as circles of `peer_radius_m`,
    /// unless a sensed obstacle is already where they are.
    fn add_peers(&mut self, st: &RigidBodyState, now_s: f64) {
        let Some((geo, home)) = self.home else { return };
        if self.cfg.peer_radius_m <= 0.0 {
            return;
        }
        let r = self.cfg.peer_radius_m;
        for (sys, g, t) in &self.peers {
            if now_s - t > self.cfg.stale_s {
                continue;
            }
            let c = home + geo.local_of(g);
            let d = Vec3::new(st.position_m.x - c.x, st.position_m.y - c.y, 0.0);
            let dist = (d.norm() - r).max(0.0);
            if dist > self.cfg.apf.sensing_range_m || d.norm() < 1e-9 {
                continue;
            }
            let closest = Vec3::new(c.x, c.y, st.position_m.z) + d / d.norm() * r;
            if self.obstacles.iter().any(|o| (o.closest_point_m - closest).xy().norm() < r + 0.2) {
                continue; // the sensor sees it already
            }
            self.obstacles.push(ProximityReading {
                id: ObstacleId::Vehicle(usize::from(*sys)),
                closest_point_m: closest,
                horizontal_distance_m: dist,
                surface_radius_m: r,
            });
        }
    }

    fn param_value(&self, i: usize) -> Msg {
        let name = params::NAMES[i];
        let v = params::get(&self.cfg, name).unwrap_or(f64::NAN);
        let mut id = [0u8; 16];
        for (b, c) in id.iter_mut().zip(name.bytes()) {
            *b = c;
        }
        let (value, ty) = if params::is_int(name) {
            (f32::from_bits((v as i32).cast_unsigned()), m::MavParamType::MAV_PARAM_TYPE_INT32)
        } else {
            (v as f32, m::MavParamType::MAV_PARAM_TYPE_REAL32)
        };
        Msg::Std(m::MavMessage::PARAM_VALUE(m::PARAM_VALUE_DATA {
            param_value: value,
            param_count: params::NAMES.len() as u16,
            param_index: i as u16,
            param_id: id.into(),
            param_type: ty,
        }))
    }

    /// The current settings.
    pub fn config(&self) -> &BridgeConfig {
        &self.cfg
    }

    fn request_item(&self, seq: u16) -> Msg {
        Msg::Std(m::MavMessage::MISSION_REQUEST_INT(m::MISSION_REQUEST_INT_DATA {
            seq,
            target_system: self.cfg.target_system,
            target_component: 1,
            mission_type: m::MavMissionType::MAV_MISSION_TYPE_MISSION,
        }))
    }

    fn start_download(&mut self, now_s: f64, out: &mut Vec<Msg>) {
        self.download = Some(Download { count: None, items: Vec::new(), progress_s: now_s, retries: 0 });
        self.mission = None;
        self.handback = None;
        if self.state == State::Preempted {
            // MISSION_START after a preemption: the mission may take over again.
            self.state = State::Idle;
        }
        out.push(statustext(m::MavSeverity::MAV_SEVERITY_INFO, "fieldpilot: downloading the mission"));
        out.push(self.command(m::MavCmd::MAV_CMD_REQUEST_MESSAGE, [242.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
        out.push(self.request_list());
    }

    fn request_list(&self) -> Msg {
        Msg::Std(m::MavMessage::MISSION_REQUEST_LIST(m::MISSION_REQUEST_LIST_DATA {
            target_system: self.cfg.target_system,
            target_component: 1,
            mission_type: m::MavMissionType::MAV_MISSION_TYPE_MISSION,
        }))
    }

    fn mission_item(&mut self, it: &m::MISSION_ITEM_INT_DATA, now_s: f64, out: &mut Vec<Msg>) {
        let Some(d) = self.download.as_mut() else { return };
        let Some(count) = d.count else { return };
        if usize::from(it.seq) != d.items.len() {
            return;
        }
        (d.progress_s, d.retries) = (now_s, 0);
        d.items.push(MissionItem {
            command: it.command as u16,
            frame: it.frame as u8,
            params: [it.param1, it.param2, it.param3, it.param4],
            x: it.x,
            y: it.y,
            z: it.z,
            autocontinue: it.autocontinue != 0,
        });
        if d.items.len() < usize::from(count) {
            let next = d.items.len() as u16;
            out.push(self.request_item(next));
            return;
        }
        let items = std::mem::take(&mut d.items);
        self.download = None;
        out.push(Msg::Std(m::MavMessage::MISSION_ACK(m::MISSION_ACK_DATA {
            target_system: self.cfg.target_system,
            target_component: 1,
            mavtype: m::MavMissionResult::MAV_MISSION_ACCEPTED,
            mission_type: m::MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        })));
        out.push(statustext(
            m::MavSeverity::MAV_SEVERITY_INFO,
            &format!("fieldpilot: flying {} mission items with avoidance", items.len()),
        ));
        // TakeOff first: it passes straight to the items (resuming at the autopilot's current
        // one) once the vehicle is known to be airborne, or takes off from the ground.
        self.mission = Some(MissionRun { items, current: 0, phase: MissionPhase::TakeOff, hold_until_s: None });
        self.last_step_request_s = f64::NEG_INFINITY;
    }

    /// Local ENU position of a mission item, from the autopilot's home.
    fn item_local(&self, it: &MissionItem, here: &Vec3) -> Option<Vec3> {
        let (geo, home) = self.home?;
        let mut p = if it.command == mcmd::NAV_LAND && it.x == 0 && it.y == 0 {
            *here
        } else {
            let g = Geo { lat_deg: f64::from(it.x) * 1e-7, lon_deg: f64::from(it.y) * 1e-7, alt_m: geo.alt_m };
            home + geo.local_of(&g)
        };
        p.z = if it.frame == mframe::GLOBAL { home.z + f64::from(it.z) - geo.alt_m } else { home.z + f64::from(it.z) };
        Some(p)
    }

    /// Advances the mission: the goal of the current item, item completion, hand-back.
    fn mission_step(&mut self, now_s: f64, out: &mut Vec<Msg>) {
        let Some(run) = self.mission.clone() else { return };
        let Some(e) = self.estimate.clone() else { return };
        let here = e.state.position_m;
        match run.phase {
            MissionPhase::Done => {}
            MissionPhase::TakeOff => {
                let in_air = self.landed.is_some_and(|l| l == m::MavLandedState::MAV_LANDED_STATE_IN_AIR);
                if in_air && self.armed && self.mode != (4, 2) && self.autopilot_current.is_some() {
                    // Airborne (a restarted bridge, or the autopilot's takeoff is done): fly the
                    // items from the autopilot's current one.
                    let resume = self.autopilot_current.map_or(0, usize::from).min(run.items.len().saturating_sub(1));
                    if resume > 0 {
                        out.push(statustext(
                            m::MavSeverity::MAV_SEVERITY_INFO,
                            &format!("fieldpilot: resuming the mission at item {resume}"),
                        ));
                    }
                    if let Some(r) = self.mission.as_mut() {
                        r.phase = MissionPhase::Items;
                        r.current = resume;
                    }
                } else if self.landed.is_some() && now_s - self.last_step_request_s > 0.3 {
                    // Arm and take off in one go (the autopilot handles them in order), so
                    // a fast simulator cannot auto-disarm in between.
                    self.last_step_request_s = now_s;
                    if !self.armed {
                        out.push(
                            self.command(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
                        );
                    }
                    if self.mode != (4, 2) && !in_air {
                        out.push(self.command(m::MavCmd::MAV_CMD_NAV_TAKEOFF, [f32::NAN; 7]));
                    }
                }
            }
            MissionPhase::Items => {
                if run.current < run.items.len()
                    && self.autopilot_current.is_some_and(|c| usize::from(c) != run.current)
                    && now_s - self.last_set_current_s > 0.5
                {
                    // The autopilot's MISSION_CURRENT lags ours: MISSION_SET_CURRENT has no
                    // answer, so it is repeated until the autopilot shows it (a lost one
                    // would leave the ground station's progress behind).
                    self.last_set_current_s = now_s;
                    out.push(self.set_current(run.current));
                }
                let Some(it) = run.items.get(run.current).copied() else {
                    self.finish_mission(Handover::Hold, now_s, out);
                    return;
                };
                match it.command {
                    mcmd::NAV_WAYPOINT | mcmd::NAV_TAKEOFF | mcmd::NAV_LAND => {
                        let Some(mut goal) = self.item_local(&it, &here) else {
                            if now_s - self.last_step_request_s > 1.0 {
                                self.last_step_request_s = now_s;
                                out.push(self.command(
                                    m::MavCmd::MAV_CMD_REQUEST_MESSAGE,
                                    [242.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                                ));
                            }
                            return;
                        };
                        if it.command == mcmd::NAV_TAKEOFF {
                            goal.x = here.x;
                            goal.y = here.y;
                        }
                        if it.command == mcmd::NAV_LAND {
                            goal.z = here.z;
                        }
                        let yaw = self.goal.map_or(e.state.attitude.euler_angles().2, |g| g.1);
                        if self.goal.is_none_or(|(g, _)| (g - goal).norm() > 1e-6) {
                            self.goal = Some((goal, yaw));
                            if self.state == State::Idle {
                                self.set_state(State::Waiting, out);
                            }
                        }
                        let radius = if it.command == mcmd::NAV_WAYPOINT && it.params[1] > 0.0 {
                            f64::from(it.params[1])
                        } else {
                            self.cfg.reach_radius_m.max(0.1)
                        };
                        let close = if it.command == mcmd::NAV_LAND {
                            (here - goal).xy().norm() <= radius
                        } else {
                            (here - goal).norm() <= radius
                        };
                        if close && self.mode == (6, 0) {
                            let hold = if it.command == mcmd::NAV_WAYPOINT && it.params[0].is_finite() {
                                f64::from(it.params[0]).max(0.0)
                            } else {
                                0.0
                            };
                            let until = run.hold_until_s.unwrap_or(now_s + hold);
                            if let Some(r) = self.mission.as_mut() {
                                r.hold_until_s = Some(until);
                            }
                            if now_s >= until {
                                if it.command == mcmd::NAV_LAND {
                                    self.item_reached(run.current, out);
                                    self.finish_mission(Handover::Land, now_s, out);
                                } else {
                                    self.item_reached(run.current, out);
                                }
                            }
                        }
                    }
                    mcmd::NAV_RETURN_TO_LAUNCH => {
                        self.item_reached(run.current, out);
                        self.finish_mission(Handover::ReturnToLaunch, now_s, out);
                    }
                    _ => self.item_reached(run.current, out),
                }
            }
        }
    }

    /// MISSION_ITEM_REACHED for the ground station, and MISSION_SET_CURRENT so the
    /// autopilot's mission progress (and QGC's) follows (superseded by
    /// MAV_CMD_DO_SET_MISSION_CURRENT, but PX4 and ArduPilot still take it and the issue asks
    /// for it).
    #[allow(deprecated)]
    fn item_reached(&mut self, seq: usize, out: &mut Vec<Msg>) {
        out.push(Msg::Std(m::MavMessage::MISSION_ITEM_REACHED(m::MISSION_ITEM_REACHED_DATA { seq: seq as u16 })));
        out.push(self.set_current(seq + 1));
        if let Some(r) = self.mission.as_mut() {
            r.current = seq + 1;
            r.hold_until_s = None;
        }
    }

    fn handback_command(&self, how: Handover) -> Msg {
        match how {
            Handover::Hold => self.hold_command(),
            _ => self.command(how.command(), [f32::NAN; 7]),
        }
    }

    #[allow(deprecated)]
    fn set_current(&self, seq: usize) -> Msg {
        Msg::Std(m::MavMessage::MISSION_SET_CURRENT(m::MISSION_SET_CURRENT_DATA {
            seq: seq as u16,
            target_system: self.cfg.target_system,
            target_component: 1,
        }))
    }

    /// Hands the vehicle back: land, RTL, or hold (`DO_SET_MODE` = Hold). The goal stays: the
    /// bridge keeps answering every state with a setpoint that holds it, and repeats the
    /// command, until the autopilot shows the mode asked for ([`Self::handback_progress`]).
    fn finish_mission(&mut self, how: Handover, now_s: f64, out: &mut Vec<Msg>) {
        if let Some(r) = self.mission.as_mut() {
            r.phase = MissionPhase::Done;
        }
        self.handback =
            Some(Handback { how, sent_s: f64::NEG_INFINITY, sent_ms: None, tries: 0, failsafe_noted: false });
        self.set_state(State::HandingBack, out);
        self.handback_send(now_s, out);
    }

    /// Sends the hand-back command now.
    fn handback_send(&mut self, now_s: f64, out: &mut Vec<Msg>) {
        let Some(mut h) = self.handback else { return };
        h.sent_s = now_s;
        h.sent_ms = self.estimate.as_ref().map(|e| e.boot_ms);
        h.tries += 1;
        self.handback = Some(h);
        out.push(self.handback_command(h.how));
    }

    /// Repeats the hand-back command when it is due: [`HANDBACK_REPEAT_S`] after the last one
    /// by the bridge's clock or by the autopilot's, while the autopilot shows OFFBOARD or the
    /// mode of a failsafe. After [`HANDBACK_TRIES`] a Land or Return that never shows falls
    /// back to Hold.
    fn handback_due(&mut self, now_s: f64, out: &mut Vec<Msg>) {
        let Some(h) = self.handback else { return };
        if self.state != State::HandingBack || !(self.mode == (6, 0) || self.autopilot_failsafe) {
            return;
        }
        let by_wall = now_s - h.sent_s >= HANDBACK_REPEAT_S;
        let by_autopilot = match (h.sent_ms, self.estimate.as_ref()) {
            (Some(t0), Some(e)) => f64::from(e.boot_ms.saturating_sub(t0)) / 1000.0 >= HANDBACK_REPEAT_S,
            _ => false,
        };
        if !(by_wall || by_autopilot) {
            return;
        }
        if h.tries >= HANDBACK_TRIES && h.how != Handover::Hold {
            out.push(statustext(
                m::MavSeverity::MAV_SEVERITY_WARNING,
                &format!("fieldpilot: {} not taken after {} tries, holding", h.how.name(), h.tries),
            ));
            self.handback = Some(Handback { how: Handover::Hold, tries: 0, ..h });
        }
        self.handback_send(now_s, out);
    }

    /// The autopilot's mode during a hand-back: the mode asked for ends it; a failsafe's mode
    /// (HEARTBEAT system_status CRITICAL) does not — the command is sent again so the vehicle
    /// lands (or returns) as the mission asked instead of hovering in the failsafe's Hold;
    /// any other mode is a pilot's or a ground station's choice, which the bridge leaves alone.
    fn handback_progress(&mut self, now_s: f64, out: &mut Vec<Msg>) {
        let Some(mut h) = self.handback else { return };
        if self.mode == h.how.px4_mode() && !self.autopilot_failsafe {
            self.handback = None;
            self.goal = None;
            self.state = State::Idle;
            out.push(statustext(
                m::MavSeverity::MAV_SEVERITY_INFO,
                &format!("fieldpilot: handed back ({}), idle", h.how.name()),
            ));
        } else if self.mode == (6, 0) {
            // Still ours: keep holding the goal and repeating the command.
        } else if self.autopilot_failsafe {
            if !h.failsafe_noted {
                h.failsafe_noted = true;
                self.handback = Some(h);
                out.push(statustext(
                    m::MavSeverity::MAV_SEVERITY_WARNING,
                    &format!(
                        "fieldpilot: failsafe mode {}.{} during the hand-back, asking {} again",
                        self.mode.0,
                        self.mode.1,
                        h.how.name()
                    ),
                ));
                self.handback_send(now_s, out);
            } else {
                self.handback_due(now_s, out);
            }
        } else {
            self.handback = None;
            self.goal = None;
            self.state = State::Idle;
            out.push(statustext(
                m::MavSeverity::MAV_SEVERITY_INFO,
                &format!("fieldpilot: hand-back ended in mode {}.{} chosen elsewhere, idle", self.mode.0, self.mode.1),
            ));
        }
    }

    /// COMMAND_ACK of the hand-back command: a refusal that will not change (DENIED,
    /// UNSUPPORTED, FAILED) of a Land or Return falls back to Hold at once; TEMPORARILY_REJECTED
    /// is retried when due.
    fn handback_ack(&mut self, result: m::MavResult, out: &mut Vec<Msg>) {
        use m::MavResult as R;
        let Some(h) = self.handback else { return };
        if matches!(result, R::MAV_RESULT_DENIED | R::MAV_RESULT_UNSUPPORTED | R::MAV_RESULT_FAILED)
            && h.how != Handover::Hold
        {
            out.push(statustext(
                m::MavSeverity::MAV_SEVERITY_WARNING,
                &format!("fieldpilot: the autopilot refused {} ({result:?}), holding", h.how.name()),
            ));
            self.handback =
                Some(Handback { how: Handover::Hold, sent_s: f64::NEG_INFINITY, sent_ms: None, tries: 0, ..h });
        }
    }

    /// The autopilot's clock restarted: forget the state, the goal and the mission, and say so
    /// (a restarted autopilot starts landed and disarmed; a new goal or MISSION_START is needed).
    fn autopilot_rebooted(&mut self, out: &mut Vec<Msg>) {
        self.estimate = None;
        self.goal = None;
        self.mission = None;
        self.download = None;
        self.pending.clear();
        self.placed.clear();
        self.recent.clear();
        self.last_setpoint = None;
        self.home = None;
        self.streams_requested = false;
        self.streams_todo.clear();
        self.handback = None;
        self.ctrl_reset();
        out.push(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, "fieldpilot: autopilot rebooted, goal cleared"));
        self.state = State::Idle;
    }

    /// The bridge is shutting down: if it is commanding the vehicle, tell the autopilot to
    /// Hold now (instead of letting the last setpoint run for COM_OF_LOSS_T).
    pub fn release(&mut self, out: &mut Vec<Msg>) {
        if self.mode != (6, 0) {
            return;
        }
        if let (State::HandingBack, Some(h)) = (self.state, self.handback) {
            // Stopping in the middle of a hand-back: what the mission asked for, once more.
            out.push(self.handback_command(h.how));
            out.push(statustext(
                m::MavSeverity::MAV_SEVERITY_WARNING,
                &format!("fieldpilot: bridge stopping, {}", h.how.name()),
            ));
        } else if matches!(self.state, State::Flying | State::Reached | State::Waiting) {
            out.push(self.hold_command());
            out.push(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, "fieldpilot: bridge stopping, holding"));
        }
    }

    /// Periodic work (call at ≥ 10 Hz): own heartbeat at 1 Hz, status, heartbeat loss.
    pub fn tick(&mut self, now_s: f64, out: &mut Vec<Msg>) {
        self.handback_due(now_s, out);
        if now_s - self.last_heartbeat_tx_s >= 1.0 {
            self.last_heartbeat_tx_s = now_s;
            out.push(Msg::Std(m::MavMessage::HEARTBEAT(m::HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: m::MavType::MAV_TYPE_ONBOARD_CONTROLLER,
                autopilot: m::MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: m::MavModeFlag::empty(),
                system_status: if matches!(self.state, State::Flying | State::Reached) {
                    m::MavState::MAV_STATE_ACTIVE
                } else {
                    m::MavState::MAV_STATE_STANDBY
                },
                mavlink_version: 3,
            })));
        }
        if self.heartbeat_rx_s.is_some_and(|t| now_s - t > self.cfg.heartbeat_timeout_s) {
            self.set_state(State::Lost, out);
        }
        // A download that stalled (a lost request or answer): ask again for what is missing,
        // and after DOWNLOAD_RETRIES unanswered requests start it over.
        if let Some(d) = self.download.as_mut()
            && now_s - d.progress_s > DOWNLOAD_TIMEOUT_S * f64::from(d.retries + 1)
        {
            d.retries += 1;
            if d.retries > DOWNLOAD_RETRIES {
                out.push(statustext(
                    m::MavSeverity::MAV_SEVERITY_WARNING,
                    "fieldpilot: mission download timed out, starting over",
                ));
                self.start_download(now_s, out);
            } else {
                let next = d.count.map(|_| d.items.len() as u16);
                out.push(match next {
                    Some(seq) => self.request_item(seq),
                    None => self.request_list(),
                });
            }
        }
        if matches!(self.state, State::Flying | State::Reached | State::Waiting)
            && self.stale(now_s)
            && self.goal.is_some()
            && self.heartbeat_rx_s.is_some()
            && (self.state != State::Waiting || self.mode == (6, 0))
        {
            self.set_state(State::Holding, out);
        }
        if self.state == State::Holding {
            self.hold(now_s, out);
        }
        if now_s - self.last_status_tx_s >= 1.0 / self.cfg.status_hz {
            self.last_status_tx_s = now_s;
            if let Some(s) = self.status_message() {
                out.push(s);
            }
        }
    }

    fn stale(&self, now_s: f64) -> bool {
        let old = |t: Option<f64>| t.is_none_or(|t| now_s - t > self.cfg.stale_s);
        old(self.estimate.as_ref().map(|e| e.rx_s)) || old(self.obstacles_rx_s)
    }

    fn control(&mut self, now_s: f64, out: &mut Vec<Msg>) {
        if self.mission.is_some() {
            self.mission_step(now_s, out);
            if self.mission.as_ref().is_some_and(|r| r.phase == MissionPhase::TakeOff) {
                return;
            }
        }
        let Some((goal, yaw)) = self.goal else { return };
        if self.state == State::Lost {
            // The heartbeat came back (handled by `handle`): resume waiting, or the hand-back.
            if self.heartbeat_rx_s.is_some_and(|t| now_s - t <= self.cfg.heartbeat_timeout_s) {
                let back = if self.handback.is_some() { State::HandingBack } else { State::Waiting };
                self.set_state(back, out);
            } else {
                return;
            }
        }
        let handing_back = self.state == State::HandingBack;
        if handing_back && self.mode != (6, 0) {
            // The autopilot has the vehicle (or its failsafe has): nothing to stream.
            self.handback_due(now_s, out);
            return;
        }
        if self.stale(now_s) {
            return;
        }
        if self.state == State::Holding {
            // Fresh again: take over anew.
            self.ctrl_reset();
            self.set_state(State::Waiting, out);
        }
        let Some(e) = self.estimate.clone() else { return };
        self.add_peers(&e.state, now_s);
        {
            use crate::control::Controller;
            self.ctrl.sense(&self.obstacles);
        }
        let target = PositionTarget::hold(goal, yaw);
        let dt = self.state_dt_s;
        let sp = match self.cfg.output {
            Output::Attitude => {
                let (r_d, w) = self.ctrl.attitude_target(&e.state, &target, dt);
                // nalgebra's `from_matrix` iterates until it converges, which a non-finite
                // matrix never does (found by the long fuzz run): bounded, and refused below.
                let finite = r_d.iter().all(|x| x.is_finite());
                let r = if finite {
                    nalgebra::Rotation3::from_matrix_eps(&r_d, f64::EPSILON, 100, nalgebra::Rotation3::identity())
                } else {
                    nalgebra::Rotation3::identity()
                };
                let q = limit_tilt(&UnitQuaternion::from_rotation_matrix(&r), self.cfg.max_tilt_rad);
                let max_thrust = self.model.params().rotor.thrust_to_weight * self.model.params().weight_n();
                let thrust = (w.thrust_n / max_thrust).clamp(0.0, 1.0);
                let q_ned = attitude_enu_flu_to_ned_frd(&q);
                let qv = [q_ned.w as f32, q_ned.i as f32, q_ned.j as f32, q_ned.k as f32];
                if !(finite && qv.iter().all(|x| x.is_finite()) && thrust.is_finite()) {
                    None
                } else {
                    use m::AttitudeTargetTypemask as T;
                    Some(Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(m::SET_ATTITUDE_TARGET_DATA {
                        time_boot_ms: e.boot_ms,
                        q: qv,
                        body_roll_rate: 0.0,
                        body_pitch_rate: 0.0,
                        body_yaw_rate: 0.0,
                        thrust: thrust as f32,
                        target_system: self.cfg.target_system,
                        target_component: 1,
                        type_mask: T::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                            | T::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                            | T::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
                        thrust_body: [0.0; 3],
                    })))
                }
            }
            Output::Actuators => {
                let (_, w) = self.ctrl.attitude_target(&e.state, &target, dt);
                let cmd = self.ctrl.cascade().attitude().motor_command(&w);
                let mp = &self.model.params().motor;
                let pwm = match cmd {
                    MotorCommand::Pwm(u) => u,
                    MotorCommand::Rpm(r) => r.map(|x| self.model.params().rpm_to_pwm(x)),
                };
                let u = pwm.map(|x| ((x - mp.pwm_min) / (mp.pwm_max - mp.pwm_min)).clamp(0.0, 1.0));
                if !u.iter().all(|x| x.is_finite()) {
                    None
                } else {
                    let mut motors = [f32::NAN; 8];
                    for (k, x) in u.iter().enumerate() {
                        motors[k] = *x as f32;
                    }
                    Some(Msg::Own(own::MavMessage::FIELDPILOT_MOTOR_SETPOINT(own::FIELDPILOT_MOTOR_SETPOINT_DATA {
                        time_boot_ms: e.boot_ms,
                        target_system: self.cfg.target_system,
                        target_component: 1,
                        count: 4,
                        flags: own::FieldpilotMotorSetpointFlags::FIELDPILOT_MOTOR_SETPOINT_FLAGS_LOCKSTEP,
                        motors,
                    })))
                }
            }
        };
        let Some(sp) = sp else {
            self.stats.withheld += 1;
            self.set_state(State::Holding, out);
            self.hold(now_s, out);
            return;
        };
        self.last_setpoint = Some((e.boot_ms, sp.clone()));
        out.push(sp);
        self.stats.setpoints += 1;
        if handing_back {
            self.handback_due(now_s, out);
            return;
        }
        if self.mode != (6, 0) {
            // Take over: PX4 enters OFFBOARD only with a fresh setpoint, which just went out.
            if now_s - self.last_mode_request_s > 0.5 {
                self.last_mode_request_s = now_s;
                out.push(self.command(m::MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
            }
            return;
        }
        let d = (e.state.position_m - goal).norm();
        if d <= self.cfg.reach_radius_m {
            self.set_state(State::Reached, out);
        } else if self.state != State::Reached {
            self.set_state(State::Flying, out);
        }
    }

    fn status_message(&self) -> Option<Msg> {
        let e = self.estimate.as_ref()?;
        let o = self.ctrl.last_output()?;
        let (goal, _) = self.goal?;
        let pushed = goal + Vec3::new(o.repulsive_force.x, o.repulsive_force.y, 0.0);
        let ned = |v: Vec3| {
            let n = enu_to_ned(&v);
            [n.x as f32, n.y as f32, n.z as f32]
        };
        let nearest = self.obstacles.iter().map(|r| r.horizontal_distance_m).fold(f64::INFINITY, f64::min);
        let variant = match self.cfg.apf.variant {
            ApfVariant::Full => own::FieldpilotApfVariant::FIELDPILOT_APF_VARIANT_FULL,
            ApfVariant::NoRadialCancellation => {
                own::FieldpilotApfVariant::FIELDPILOT_APF_VARIANT_NO_RADIAL_CANCELLATION
            }
            ApfVariant::NoVelocity => own::FieldpilotApfVariant::FIELDPILOT_APF_VARIANT_NO_VELOCITY,
        };
        Some(Msg::Own(own::MavMessage::FIELDPILOT_APF_STATUS(own::FIELDPILOT_APF_STATUS_DATA {
            time_boot_ms: e.boot_ms,
            pushed_target: ned(pushed),
            repulsive_force: ned(o.repulsive_force),
            target_velocity: ned(o.target_velocity),
            nearest_obstacle_distance: if nearest.is_finite() { nearest as f32 } else { f32::NAN },
            obstacle_count: self.obstacles.len().min(255) as u8,
            variant,
        })))
    }
}

/// The tilt of `q` limited to `max` (heading kept).
fn limit_tilt(q: &UnitQuaternion<f64>, max: f64) -> UnitQuaternion<f64> {
    let z = q * Vec3::z();
    let tilt = z.z.clamp(-1.0, 1.0).acos();
    if tilt <= max {
        return *q;
    }
    let axis = Vec3::z().cross(&z);
    let yaw = q.euler_angles().2;
    let Some(axis) = nalgebra::Unit::try_new(axis, 1e-12) else { return *q };
    let tilt_q = UnitQuaternion::from_axis_angle(&axis, max);
    tilt_q * UnitQuaternion::from_euler_angles(0.0, 0.0, yaw)
}

/// The state in an ODOMETRY (LOCAL_NED / BODY_FRD child frame), as ENU/FLU, or None if any
/// value is not finite.
fn state_of(o: &m::ODOMETRY_DATA) -> Option<RigidBodyState> {
    let f = [o.x, o.y, o.z, o.vx, o.vy, o.vz, o.rollspeed, o.pitchspeed, o.yawspeed, o.q[0], o.q[1], o.q[2], o.q[3]];
    if !f.iter().all(|x| x.is_finite()) {
        return None;
    }
    let q = Quaternion::new(f64::from(o.q[0]), f64::from(o.q[1]), f64::from(o.q[2]), f64::from(o.q[3]));
    if (q.norm() - 1.0).abs() > 1e-3 {
        return None;
    }
    let q_ned = UnitQuaternion::from_quaternion(q);
    let v_body = Vec3::new(f64::from(o.vx), f64::from(o.vy), f64::from(o.vz));
    let v_ned = if o.child_frame_id == m::MavFrame::MAV_FRAME_BODY_FRD { q_ned * v_body } else { v_body };
    Some(RigidBodyState {
        position_m: ned_to_enu(&Vec3::new(f64::from(o.x), f64::from(o.y), f64::from(o.z))),
        velocity_mps: ned_to_enu(&v_ned),
        attitude: attitude_ned_frd_to_enu_flu(&q_ned),
        body_rate_radps: frd_to_flu(&Vec3::new(f64::from(o.rollspeed), f64::from(o.pitchspeed), f64::from(o.yawspeed))),
        rotor_rpm: [0.0; 4],
    })
}

/// OBSTACLE_DISTANCE as a [`Scan`]: `increment_f` when non-zero, else `increment`.
fn scan_of(d: &m::OBSTACLE_DISTANCE_DATA) -> Scan {
    let inc = if d.increment_f != 0.0 { f64::from(d.increment_f) } else { f64::from(d.increment) };
    Scan {
        distances_cm: d.distances,
        increment_deg: if inc.is_finite() && inc.abs() > 0.0 { inc } else { 5.0 },
        angle_offset_deg: if d.angle_offset.is_finite() { f64::from(d.angle_offset) } else { 0.0 },
        min_distance_cm: d.min_distance,
        max_distance_cm: d.max_distance,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::VehicleParams;

    fn hb(main: u8, armed: bool) -> Msg {
        let mut base = m::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if armed {
            base |= m::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        crate::link::dialect::px4_heartbeat(u32::from(main) << 16, base, m::MavState::MAV_STATE_ACTIVE)
    }

    fn odometry(t_ms: u32, z: f32) -> Msg {
        crate::link::dialect::odometry(u64::from(t_ms) * 1000, [0.0, 0.0, z], [1.0, 0.0, 0.0, 0.0], [0.0; 3], [0.0; 3])
    }

    fn scan_msg() -> Msg {
        Msg::Std(m::MavMessage::OBSTACLE_DISTANCE(m::OBSTACLE_DISTANCE_DATA {
            time_usec: 0,
            distances: [201; 72],
            min_distance: 0,
            max_distance: 200,
            sensor_type: m::MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
            increment: 5,
            increment_f: 5.0,
            angle_offset: 0.0,
            frame: m::MavFrame::MAV_FRAME_BODY_FRD,
        }))
    }

    fn bridge(output: Output) -> Bridge {
        let mut c = BridgeConfig::new(1);
        c.output = output;
        Bridge::try_new(c, Quadrotor::new(VehicleParams::cf2x())).unwrap()
    }

    fn setpoint_stamp(out: &[Msg]) -> Option<u32> {
        out.iter().find_map(|m| match m {
            Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(s)) => Some(s.time_boot_ms),
            Msg::Own(own::MavMessage::FIELDPILOT_MOTOR_SETPOINT(s)) => Some(s.time_boot_ms),
            _ => None,
        })
    }

    fn mode_request(out: &[Msg]) -> Option<(f32, f32)> {
        out.iter().find_map(|m| match m {
            Msg::Std(m::MavMessage::COMMAND_LONG(c)) if c.command == m::MavCmd::MAV_CMD_DO_SET_MODE => {
                Some((c.param2, c.param3))
            }
            _ => None,
        })
    }

    #[test]
    fn answers_each_state_with_a_setpoint_stamped_with_its_time_and_takes_over() {
        let mut b = bridge(Output::Attitude);
        let mut out = Vec::new();
        b.handle(&hb(4, true), 1, 1, 0.0, &mut out);
        b.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
        b.handle(&scan_msg(), 1, 1, 0.0, &mut out);
        out.clear();
        b.handle(&odometry(1234, -2.5), 1, 1, 0.01, &mut out);
        assert_eq!(setpoint_stamp(&out), Some(1234));
        assert_eq!(mode_request(&out), Some((6.0, 0.0)), "asks for OFFBOARD right after the setpoint");
        // Non-finite state: nothing is sent.
        out.clear();
        b.handle(&odometry(1254, f32::NAN), 1, 1, 0.02, &mut out);
        assert_eq!(setpoint_stamp(&out), None);
        // In OFFBOARD, per-motor output stays in [0, 1].
        let mut a = bridge(Output::Actuators);
        a.handle(&hb(6, true), 1, 1, 0.0, &mut out);
        a.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
        a.handle(&scan_msg(), 1, 1, 0.0, &mut out);
        out.clear();
        a.handle(&odometry(20, -2.5), 1, 1, 0.01, &mut out);
        let Some(Msg::Own(own::MavMessage::FIELDPILOT_MOTOR_SETPOINT(s))) =
            out.iter().find(|m| matches!(m, Msg::Own(own::MavMessage::FIELDPILOT_MOTOR_SETPOINT(_))))
        else {
            panic!("{out:?}")
        };
        assert!(s.motors[..4].iter().all(|u| (0.0..=1.0).contains(u)) && s.count == 4);
        assert_eq!(a.state(), State::Flying);
    }

    #[test]
    fn local_position_and_attitude_quaternion_work_without_odometry() {
        let mut b = bridge(Output::Attitude);
        let mut out = Vec::new();
        b.handle(&hb(6, true), 1, 1, 0.0, &mut out);
        b.set_goal(Vec3::new(1.0, 0.0, 2.5), 0.0, &mut out);
        b.handle(&scan_msg(), 1, 1, 0.0, &mut out);
        let att = Msg::Std(m::MavMessage::ATTITUDE_QUATERNION(m::ATTITUDE_QUATERNION_DATA {
            time_boot_ms: 40,
            q1: 1.0,
            q2: 0.0,
            q3: 0.0,
            q4: 0.0,
            rollspeed: 0.0,
            pitchspeed: 0.0,
            yawspeed: 0.0,
            repr_offset_q: [0.0; 4],
        }));
        let lpn = Msg::Std(m::MavMessage::LOCAL_POSITION_NED(m::LOCAL_POSITION_NED_DATA {
            time_boot_ms: 40,
            x: 0.0,
            y: 0.0,
            z: -2.5,
            vx: 0.0,
            vy: 0.0,
            vz: 0.0,
        }));
        b.handle(&att, 1, 1, 0.01, &mut out);
        out.clear();
        b.handle(&lpn, 1, 1, 0.01, &mut out);
        assert_eq!(setpoint_stamp(&out), Some(40));
    }

    #[test]
    fn stale_data_commands_a_hold_and_a_lost_heartbeat_stops_commanding() {
        let mut b = bridge(Output::Attitude);
        let mut out = Vec::new();
        b.handle(&hb(6, true), 1, 1, 0.0, &mut out);
        b.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
        b.handle(&scan_msg(), 1, 1, 0.0, &mut out);
        b.handle(&odometry(20, -2.5), 1, 1, 0.0, &mut out);
        assert_eq!(b.state(), State::Flying);
        out.clear();
        b.handle(&hb(6, true), 1, 1, 0.6, &mut out);
        b.tick(0.6, &mut out);
        assert_eq!(b.state(), State::Holding);
        assert_eq!(mode_request(&out), Some((4.0, 3.0)), "Hold (AUTO.LOITER)");
        assert!(out.iter().any(
            |m| matches!(m, Msg::Std(m::MavMessage::STATUSTEXT(t)) if t.text.to_str().unwrap_or("").contains("stale"))
        ));
        // Fresh data again: it takes over again.
        b.handle(&hb(4, true), 1, 1, 0.7, &mut out);
        b.handle(&scan_msg(), 1, 1, 0.7, &mut out);
        out.clear();
        b.handle(&odometry(40, -2.5), 1, 1, 0.7, &mut out);
        assert_eq!(setpoint_stamp(&out), Some(40));
        // No heartbeat for 3 s: lost, and no more setpoints.
        b.tick(4.0, &mut out);
        assert_eq!(b.state(), State::Lost);
        out.clear();
        b.handle(&scan_msg(), 1, 1, 4.0, &mut out);
        b.handle(&odometry(60, -2.5), 1, 1, 4.0, &mut out);
        assert_eq!(setpoint_stamp(&out), None);
        assert!(BridgeConfig { stale_s: f64::NAN, ..BridgeConfig::new(1) }.validate().is_err());
        assert!(BridgeConfig { max_tilt_rad: 2.0, ..BridgeConfig::new(1) }.validate().is_err());
    }

    #[test]
    fn a_mode_chosen_by_someone_else_preempts_and_the_bridge_never_takes_the_vehicle_back() {
        let mut b = bridge(Output::Attitude);
        let mut out = Vec::new();
        b.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
        b.handle(&hb(6, true), 1, 1, 0.0, &mut out);
        b.handle(&scan_msg(), 1, 1, 0.0, &mut out);
        b.handle(&odometry(20, -2.5), 1, 1, 0.0, &mut out);
        assert_eq!(b.state(), State::Flying);
        // A failsafe, the pilot or the GCS switches to Hold (4.3): the bridge yields.
        out.clear();
        b.handle(&hb(4, true), 1, 1, 0.1, &mut out);
        assert_eq!(b.state(), State::Preempted);
        assert!(out.iter().any(
            |m| matches!(m, Msg::Std(m::MavMessage::STATUSTEXT(t)) if t.text.to_str().unwrap_or("").contains("preempted"))
        ));
        for k in 0..100u32 {
            out.clear();
            let t = 0.1 + f64::from(k) * 0.02;
            b.handle(&scan_msg(), 1, 1, t, &mut out);
            b.handle(&odometry(40 + 20 * k, -2.5), 1, 1, t, &mut out);
            b.tick(t, &mut out);
            assert_eq!(setpoint_stamp(&out), None, "no setpoints while preempted");
            assert_eq!(mode_request(&out), None, "no mode requests while preempted");
        }
        // A new goal is a new take-over.
        b.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
        out.clear();
        b.handle(&odometry(3000, -2.5), 1, 1, 2.2, &mut out);
        assert_eq!(setpoint_stamp(&out), Some(3000));
        assert_eq!(mode_request(&out), Some((6.0, 0.0)));
    }

    #[test]
    fn a_huge_but_finite_state_is_refused_instead_of_hanging_the_attitude_solver() {
        // Found by the long fuzz run: nalgebra's from_matrix never returned on the
        // non-finite attitude this state produced.
        let mut b = bridge(Output::Attitude);
        let mut out = Vec::new();
        b.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
        b.handle(&hb(6, true), 1, 1, 0.0, &mut out);
        b.handle(&scan_msg(), 1, 1, 0.0, &mut out);
        let mut huge = odometry(20, -2.5);
        if let Msg::Std(m::MavMessage::ODOMETRY(o)) = &mut huge {
            (o.x, o.vy, o.yawspeed) = (3.0e38, -3.0e38, 3.0e38);
        }
        out.clear();
        b.handle(&huge, 1, 1, 0.0, &mut out);
        assert_eq!(setpoint_stamp(&out), None);
        assert_eq!(b.stats().withheld, 1);
        assert_eq!(b.state(), State::Holding);
    }

    #[test]
    fn a_repeated_state_is_answered_with_the_same_setpoint_and_a_lost_reading_is_held() {
        let mut b = bridge(Output::Attitude);
        let mut out = Vec::new();
        b.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
        b.handle(&hb(6, true), 1, 1, 0.0, &mut out);
        let o3d = |t: u32| {
            Msg::Std(m::MavMessage::OBSTACLE_DISTANCE_3D(m::OBSTACLE_DISTANCE_3D_DATA {
                time_boot_ms: t,
                x: 0.8,
                y: 0.0,
                z: 0.0,
                min_distance: 0.0,
                max_distance: 2.0,
                obstacle_id: 7,
                sensor_type: m::MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
                frame: m::MavFrame::MAV_FRAME_BODY_FRD,
            }))
        };
        b.handle(&o3d(20), 1, 1, 0.0, &mut out);
        out.clear();
        b.handle(&odometry(20, -2.5), 1, 1, 0.0, &mut out);
        let first: Vec<Msg> =
            out.iter().filter(|m| setpoint_stamp(std::slice::from_ref(m)).is_some()).cloned().collect();
        assert_eq!(first.len(), 1);
        assert_eq!(b.obstacles.len(), 1);
        // The same state again (lockstep re-send): the same setpoint, nothing recomputed.
        out.clear();
        b.handle(&odometry(20, -2.5), 1, 1, 0.01, &mut out);
        assert_eq!(out, first);
        assert_eq!(b.stats().repeated, 1);
        // The next tick's reading is lost: the obstacle is still seen (held 0.1 s)...
        b.handle(&odometry(40, -2.5), 1, 1, 0.02, &mut out);
        assert_eq!(b.obstacles.len(), 1);
        // ...but not for longer than the hold.
        b.handle(&odometry(140, -2.5), 1, 1, 0.14, &mut out);
        assert_eq!(b.obstacles.len(), 0);
    }

    #[test]
    fn another_vehicle_from_its_telemetry_repels_when_the_sensor_does_not_see_it() {
        let mut c = BridgeConfig::new(1);
        c.peer_radius_m = 0.06;
        let mut b = Bridge::try_new(c, Quadrotor::new(VehicleParams::cf2x())).unwrap();
        let mut out = Vec::new();
        b.handle(&hb(6, true), 1, 1, 0.0, &mut out);
        b.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
        let home = Geo { lat_deg: 47.0, lon_deg: 8.0, alt_m: 400.0 };
        b.handle(
            &Msg::Std(m::MavMessage::HOME_POSITION(m::HOME_POSITION_DATA {
                latitude: 470_000_000,
                longitude: 80_000_000,
                altitude: 400_000,
                x: 0.0,
                y: 0.0,
                z: 0.0,
                q: [1.0, 0.0, 0.0, 0.0],
                approach_x: 0.0,
                approach_y: 0.0,
                approach_z: 0.0,
                time_usec: 0,
            })),
            1,
            1,
            0.0,
            &mut out,
        );
        let peer = home.offset(&Vec3::new(0.0, 1.0, 2.5));
        b.handle(
            &Msg::Std(m::MavMessage::GLOBAL_POSITION_INT(m::GLOBAL_POSITION_INT_DATA {
                time_boot_ms: 0,
                lat: (peer.lat_deg * 1e7).round() as i32,
                lon: (peer.lon_deg * 1e7).round() as i32,
                alt: (peer.alt_m * 1e3).round() as i32,
                relative_alt: 2500,
                vx: 0,
                vy: 0,
                vz: 0,
                hdg: 0,
            })),
            2,
            1,
            0.0,
            &mut out,
        );
        b.handle(&scan_msg(), 1, 1, 0.0, &mut out);
        b.handle(&odometry(20, -2.5), 1, 1, 0.01, &mut out);
        let f = b.ctrl.last_output().unwrap().repulsive_force;
        assert!(f.y < -0.01, "pushed away from the vehicle 1 m north: {f}");
    }

    #[test]
    fn an_autopilot_reboot_clears_the_goal_instead_of_holding_forever() {
        let mut b = bridge(Output::Attitude);
        let mut out = Vec::new();
        b.handle(&hb(6, true), 1, 1, 0.0, &mut out);
        b.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
        b.handle(&scan_msg(), 1, 1, 0.0, &mut out);
        b.handle(&odometry(60_000, -2.5), 1, 1, 0.0, &mut out);
        assert_eq!(b.state(), State::Flying);
        out.clear();
        b.handle(&odometry(40, 0.0), 1, 1, 0.1, &mut out);
        assert_eq!(b.state(), State::Idle);
        assert_eq!(setpoint_stamp(&out), None, "nothing commanded after the reboot");
        assert!(out.iter().any(|m| matches!(m, Msg::Std(m::MavMessage::STATUSTEXT(t)) if t.text.to_str().unwrap_or("").contains("rebooted"))));
        // A duplicate (same time) is not taken for a reboot: it is answered again, and a
        // late state (older, within a second) is ignored.
        let mut c = bridge(Output::Attitude);
        c.handle(&hb(6, true), 1, 1, 0.0, &mut out);
        c.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
        c.handle(&scan_msg(), 1, 1, 0.0, &mut out);
        c.handle(&odometry(60_000, -2.5), 1, 1, 0.0, &mut out);
        out.clear();
        c.handle(&odometry(60_000, -2.5), 1, 1, 0.0, &mut out);
        assert_eq!(setpoint_stamp(&out), Some(60_000));
        out.clear();
        c.handle(&odometry(59_980, -2.5), 1, 1, 0.0, &mut out);
        assert_eq!(setpoint_stamp(&out), None);
        assert_eq!(c.state(), State::Flying);
    }
}
