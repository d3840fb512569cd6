//! `fieldpilot bridge`'s core: one companion-computer controller per vehicle. MAVLink in
//! (state, proximity, heartbeats, goals), the paper's APF + DRL hierarchy, setpoints out.
//! Pure: no sockets, no clock — the shell passes the time of arrival, and everything to send
//! comes back as messages.
//!
//! Data flow per control tick: ODOMETRY (position, attitude, velocity, rates at one time)
//! closes a tick (`inputs`); the obstacles are the closest points of the same time from
//! OBSTACLE_DISTANCE_3D, or the clustered OBSTACLE_DISTANCE scan (`obstacles`); the
//! ApfDrlController gives a desired attitude and thrust (`--output attitude`,
//! SET_ATTITUDE_TARGET) or motor commands (`--output actuators`, FIELDPILOT_MOTOR_SETPOINT)
//! (`offboard`), stamped with the state's time_boot_ms so a lockstep simulator advances
//! exactly once per answer. Missions are `mission`'s; the autopilot's conventions (mode
//! numbers, streams) are [`profile`]'s; the parameters are [`params`]'.
//!
//! Safety: state or proximity older than `stale_s` → the autopilot is told to Hold and the
//! bridge stops sending setpoints; no autopilot heartbeat for `heartbeat_timeout_s` → stop
//! commanding; a non-finite or out-of-range setpoint is never sent (Hold instead); tilt
//! is limited to `max_tilt_rad`.

mod autopilot;
mod config;
pub mod defaults;
mod inputs;
pub mod kill_safe;
mod liveness;
mod mission;
mod notices;
mod obstacles;
mod offboard;
pub mod params;
pub mod profile;
mod progress;
mod reference;
mod stop;

pub use autopilot::Blocker;
pub use config::{BRIDGE_COMPID, BridgeConfig, ObstacleSource, Output};
pub use mission::Handover;
pub use obstacles::MAX_OBSTACLES;
pub use stop::StopReport;

use crate::control::{ApfDrlController, Controller, DrlCascade, PositionTarget};
use crate::error::ConfigError;
use crate::frames::ned_to_enu;
use crate::math::Vec3;
use crate::vehicle::{Quadrotor, RigidBodyState};
use crate::wire::Msg;
use crate::wire::dialect::std_msgs as m;
use crate::wire::messages::statustext;
use autopilot::Facts;
use inputs::{Arrival, Estimate, NOMINAL_DT_S, Vehicle};
use mission::{MissionClient, StepInput};
use obstacles::Obstacles;
use profile::{Commander, FlightMode, Profile};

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
    /// `Output::Position`: times the model started again from the vehicle's state.
    pub reference_resyncs: u64,
}

/// One vehicle's bridge.
#[derive(Debug)]
pub struct Bridge {
    cfg: BridgeConfig,
    ctrl: ApfDrlController,
    model: Quadrotor,
    cmd: Commander,
    vehicle: Vehicle,
    estimate: Option<Estimate>,
    /// Attitude from ATTITUDE_QUATERNION (for autopilots without ODOMETRY, e.g. ArduPilot).
    att: Option<(nalgebra::UnitQuaternion<f64>, Vec3)>,
    odometry_rx_s: Option<f64>,
    obstacles: Obstacles,
    /// The last setpoint and the state time it answers: repeated when that state comes
    /// again (a lockstep re-send after a lost setpoint).
    last_setpoint: Option<(u32, Msg)>,
    /// Time since the previous state (s), for the APF's time difference.
    state_dt_s: f64,
    goal: Option<(Vec3, f64)>,
    state: State,
    stats: BridgeStats,
    last_heartbeat_tx_s: f64,
    last_status_tx_s: f64,
    last_mode_request_s: f64,
    last_home_request_s: f64,
    streams_requested: bool,
    /// Message ids whose 50 Hz interval the autopilot has not acknowledged yet, requested one
    /// at a time (a COMMAND_ACK does not say which request it answers) and again with every
    /// heartbeat until acknowledged: a lost request must not leave a stream at its default.
    streams_todo: Vec<(u32, f32)>,
    mission: MissionClient,
    /// OFFBOARD was seen under this bridge's setpoints since the goal was set.
    took_over: bool,
    /// When the bridge last asked for OFFBOARD, and when the autopilot ACCEPTED that: the
    /// take-over known before a 1 Hz HEARTBEAT shows it (PX4 SIH: a ground station switching
    /// to Hold within that second was taken for "not yet", and the bridge took the vehicle back).
    offboard_asked_s: Option<f64>,
    offboard_acked_s: Option<f64>,
    /// What the bridge has learned of the autopilot (conventions, hover thrust, settings).
    facts: Facts,
    /// The reason last given for not commanding, so it is said once.
    blocked: Option<Blocker>,
    /// Lines for the operator not yet taken ([`Bridge::take_notes`]).
    notes: Vec<String>,
    /// When the first state with a goal came and no proximity reading has been seen (s).
    no_proximity_since_s: Option<f64>,
    /// The no-proximity warning was given (for this goal).
    no_proximity_said: bool,
    /// The attitude last commanded (tilt-rate limiting) and its state time.
    last_attitude: Option<(u32, nalgebra::UnitQuaternion<f64>)>,
    /// Messages made outside `handle`/`tick` (a goal set before the link is up), sent with
    /// the next tick.
    outbox: Vec<Msg>,
    /// Progress towards the goal (no-progress detection).
    progress: progress::Progress,
    /// `Output::Position`: the model the cascade flies.
    reference: reference::Reference,
    /// The clean stop under way ([`Bridge::begin_stop`]).
    stop: Option<stop::Stop>,
    /// The latest time the shell passed in (s).
    now_s: f64,
}

impl Bridge {
    /// A bridge with validated settings.
    ///
    /// # Errors
    /// [`ConfigError`] for bad settings.
    pub fn try_new(cfg: BridgeConfig, model: Quadrotor) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let ctrl = ApfDrlController::try_new(DrlCascade::shipped(model.clone()), cfg.apf)?;
        let reference = reference::Reference::new(model.clone());
        let cmd = Commander { target_system: cfg.target_system, profile: cfg.autopilot.unwrap_or(Profile::Px4) };
        let facts = Facts::new(cfg.autopilot);
        Ok(Self {
            cfg,
            ctrl,
            model,
            cmd,
            vehicle: Vehicle::new(),
            estimate: None,
            att: None,
            odometry_rx_s: None,
            obstacles: Obstacles::default(),
            last_setpoint: None,
            state_dt_s: NOMINAL_DT_S,
            goal: None,
            state: State::Idle,
            stats: BridgeStats::default(),
            last_heartbeat_tx_s: f64::NEG_INFINITY,
            last_status_tx_s: f64::NEG_INFINITY,
            last_mode_request_s: f64::NEG_INFINITY,
            last_home_request_s: f64::NEG_INFINITY,
            streams_requested: false,
            streams_todo: Vec::new(),
            mission: MissionClient::new(),
            took_over: false,
            offboard_asked_s: None,
            offboard_acked_s: None,
            facts,
            blocked: None,
            notes: Vec::new(),
            no_proximity_since_s: None,
            no_proximity_said: false,
            progress: progress::Progress::default(),
            reference,
            last_attitude: None,
            outbox: Vec::new(),
            stop: None,
            now_s: 0.0,
        })
    }

    /// The system id of the vehicle it flies.
    pub fn target_system(&self) -> u8 {
        self.cfg.target_system
    }

    /// The autopilot's conventions, once known.
    pub fn profile(&self) -> Option<Profile> {
        self.facts.profile
    }

    /// Why the bridge is not commanding the autopilot, if it is not allowed to.
    pub fn blocker(&self) -> Option<Blocker> {
        self.facts.blocker(&self.cfg)
    }

    /// Queues messages to go out with the next [`Bridge::tick`] (e.g. what [`Bridge::set_goal`]
    /// said before the link was up).
    pub fn queue(&mut self, msgs: impl IntoIterator<Item = Msg>) {
        self.outbox.extend(msgs);
    }

    /// What it is doing.
    pub fn state(&self) -> State {
        self.state
    }

    /// Counters.
    pub fn stats(&self) -> BridgeStats {
        BridgeStats {
            obstacles_dropped: self.obstacles.dropped,
            reference_resyncs: self.reference.resyncs,
            ..self.stats
        }
    }

    /// The last state estimate (local ENU about the autopilot's home).
    pub fn estimate(&self) -> Option<&RigidBodyState> {
        self.estimate.as_ref().map(|e| &e.state)
    }

    /// The current settings.
    pub fn config(&self) -> &BridgeConfig {
        &self.cfg
    }

    /// Sets the goal: a position in the autopilot's local frame as ENU (m) and a heading.
    pub fn set_goal(&mut self, position_enu_m: Vec3, yaw_rad: f64, out: &mut Vec<Msg>) {
        self.goal = Some((position_enu_m, yaw_rad));
        self.took_over = false;
        self.no_proximity_said = false;
        self.no_proximity_since_s = None;
        self.mission.handback = None;
        self.ctrl_reset();
        self.set_state(State::Waiting, out);
    }

    fn ctrl_reset(&mut self) {
        let obstacles = std::mem::take(&mut self.obstacles.readings);
        self.ctrl.reset();
        self.reference.reset();
        self.obstacles.readings = obstacles;
    }

    fn in_offboard(&self) -> bool {
        self.vehicle.mode.kind == FlightMode::Offboard
    }

    fn set_state(&mut self, s: State, out: &mut Vec<Msg>) {
        self.set_state_why(s, "stale data", out);
    }

    /// [`Self::set_state`], with why for Holding.
    fn set_state_why(&mut self, s: State, why: &str, out: &mut Vec<Msg>) {
        if self.state == s {
            return;
        }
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
            State::Holding => format!("fieldpilot: holding, {why}"),
            State::Lost => "fieldpilot: autopilot heartbeat lost, not commanding".to_string(),
            State::Preempted => {
                format!(
                    "fieldpilot: preempted (mode {}), not commanding",
                    self.cmd.profile.mode_name(self.vehicle.mode)
                )
            }
            State::HandingBack => {
                let how = self.mission.handback.map_or("hold", |h| h.how.name());
                let why = if self.progress.gave_up { "no progress" } else { "mission complete" };
                format!("fieldpilot: {why}, handing back ({how})")
            }
        };
        let sev = match s {
            State::Holding | State::Lost | State::Preempted => m::MavSeverity::MAV_SEVERITY_WARNING,
            _ => m::MavSeverity::MAV_SEVERITY_INFO,
        };
        if sev == m::MavSeverity::MAV_SEVERITY_WARNING {
            tracing::warn!(target: "fieldpilot::bridge", system = self.cfg.target_system, state = ?s, "{text}");
        } else {
            tracing::info!(target: "fieldpilot::bridge", system = self.cfg.target_system, state = ?s, "{text}");
        }
        out.extend(statustext(sev, &text));
    }

    fn hold(&mut self, now_s: f64, out: &mut Vec<Msg>) {
        if self.vehicle.mode.kind != FlightMode::Hold && now_s - self.last_mode_request_s > 0.5 {
            self.last_mode_request_s = now_s;
            // The ACK that comes is Hold's, not a take-over's.
            self.offboard_asked_s = None;
            self.stats.holds += 1;
            out.extend(self.cmd.set_mode(FlightMode::Hold));
        }
    }

    fn autopilot_ms(&self) -> Option<u32> {
        self.estimate.as_ref().map(|e| e.boot_ms)
    }

    /// Handles a message from system `sys`, component `comp`, received at `now_s`. Returns
    /// after appending what to send (setpoints are answered at once, on the state's time).
    pub fn handle(&mut self, msg: &Msg, sys: u8, comp: u8, now_s: f64, out: &mut Vec<Msg>) {
        self.now_s = now_s;
        let from_autopilot = sys == self.cfg.target_system && comp == 1;
        // Proximity from the autopilot relaying a sensor, or from a sensor component of the
        // vehicle's own system (ArduPilot consumes proximity; it does not send it).
        let from_sensor = sys == self.cfg.target_system
            && (self.cfg.proximity_component == 0 || comp == self.cfg.proximity_component);
        let for_us = |target_component: u8| target_component == self.cfg.component_id;
        // A COMMAND_ACK answers this bridge only when addressed to it (or to nobody).
        let ack_for_us = |a: &m::COMMAND_ACK_DATA| {
            from_autopilot
                && (a.target_system == 0 || a.target_system == self.cfg.source_system)
                && (a.target_component == 0 || a.target_component == self.cfg.component_id)
        };
        match msg {
            Msg::Std(m::MavMessage::HEARTBEAT(h)) if from_autopilot => {
                self.on_heartbeat(h, now_s, out);
                if let Some(s) = &mut self.stop {
                    s.on_mode(self.vehicle.mode);
                }
            }
            Msg::Std(m::MavMessage::PARAM_VALUE(v)) if from_autopilot => {
                self.facts.on_param(v);
                if let Some(s) = &mut self.stop {
                    s.on_param(v.param_id.to_str().unwrap_or(""), v.param_value);
                }
            }
            Msg::Std(m::MavMessage::COMMAND_ACK(a))
                if ack_for_us(a) && a.command == m::MavCmd::MAV_CMD_DO_SET_MODE && self.stop.is_some() =>
            {
                if let Some(s) = &mut self.stop {
                    s.on_ack(a.result);
                }
            }
            Msg::Std(m::MavMessage::AUTOPILOT_VERSION(v)) if from_autopilot => {
                self.facts.on_version(v);
                self.choose_by_profile();
            }
            Msg::Std(m::MavMessage::OBSTACLE_DISTANCE(d)) if from_sensor => {
                let at = (self.cfg.obstacles == ObstacleSource::Scan).then_some(()).and(self.estimate.as_ref());
                self.obstacles.on_scan(d, at.map(|e| &e.state), self.cfg.apf.sensing_range_m, now_s);
                self.obstacles.heard_since_state = true;
            }
            Msg::Std(m::MavMessage::OBSTACLE_DISTANCE_3D(d))
                if from_sensor && self.cfg.obstacles == ObstacleSource::Closest3d =>
            {
                self.obstacles.on_closest_point(d, now_s);
                self.obstacles.heard_since_state = true;
            }
            Msg::Std(m::MavMessage::ATTITUDE_QUATERNION(a)) if from_autopilot => {
                if let Some(att) = inputs::attitude_of(a) {
                    self.att = Some(att);
                }
            }
            Msg::Std(m::MavMessage::LOCAL_POSITION_NED(l)) if from_autopilot => {
                // Without ODOMETRY (ArduPilot streams LOCAL_POSITION_NED + ATTITUDE_QUATERNION),
                // the estimate is their combination and LOCAL_POSITION_NED closes the tick.
                if self.odometry_rx_s.is_some_and(|t| now_s - t <= self.cfg.stale_s) {
                    return;
                }
                if let Some(st) = self.att.and_then(|att| inputs::state_of_local_position(l, att)) {
                    self.on_state(st, l.time_boot_ms, None, now_s, out);
                }
            }
            Msg::Std(m::MavMessage::ODOMETRY(o)) if from_autopilot => {
                let Some(st) = inputs::state_of_odometry(o) else { return };
                self.odometry_rx_s = Some(now_s);
                let std = inputs::position_std_of_odometry(o);
                self.on_state(st, (o.time_usec / 1000) as u32, std, now_s, out);
            }
            Msg::Std(m::MavMessage::EXTENDED_SYS_STATE(x)) if from_autopilot => {
                self.vehicle.landed = Some(x.landed_state);
                self.mission.on_landed(&self.vehicle, out);
            }
            Msg::Std(m::MavMessage::MISSION_CURRENT(c)) if from_autopilot => self.vehicle.current_item = Some(c.seq),
            Msg::Std(m::MavMessage::GLOBAL_POSITION_INT(g))
                if self.cfg.peer_radius_m > 0.0 && sys != self.cfg.target_system && comp == 1 =>
            {
                self.obstacles.on_peer(sys, g, now_s);
                if self.vehicle.home.is_none() && now_s - self.last_home_request_s > 1.0 {
                    self.last_home_request_s = now_s;
                    out.push(self.cmd.request_message(crate::wire::ids::HOME_POSITION));
                }
            }
            Msg::Std(m::MavMessage::HOME_POSITION(h)) if from_autopilot => {
                // Kept while a mission flies: PX4 SIH re-sends home with its altitude
                // wandering ±0.6 m (issue #14), which moved every waypoint with it.
                if let Some(home) = Vehicle::home_of(h)
                    && !(self.mission.flying() && self.vehicle.home.is_some())
                {
                    self.vehicle.home = Some(home);
                }
            }
            Msg::Std(m::MavMessage::MISSION_COUNT(c)) if from_autopilot && for_us(c.target_component) => {
                self.mission.on_count(c.count, &self.cmd, now_s, out);
            }
            Msg::Std(m::MavMessage::MISSION_ITEM_INT(it)) if from_autopilot && for_us(it.target_component) => {
                self.mission.on_item(it, &self.cmd, now_s, out);
            }
            Msg::Std(m::MavMessage::COMMAND_ACK(a))
                if ack_for_us(a) && self.mission.handback_ack(a.command, a.result, out) => {}
            Msg::Std(m::MavMessage::COMMAND_ACK(a))
                if ack_for_us(a)
                    && a.command == m::MavCmd::MAV_CMD_DO_SET_MODE
                    && a.result == m::MavResult::MAV_RESULT_ACCEPTED
                    && self.offboard_asked_s.is_some_and(|t| now_s - t < 2.0)
                    && matches!(self.state, State::Waiting | State::Flying | State::Reached) =>
            {
                self.offboard_asked_s = None;
                self.took_over = true;
                self.offboard_acked_s = Some(now_s);
                if let Some(cm) = self.cmd.profile.custom_mode(FlightMode::Offboard) {
                    self.vehicle.mode = self.cmd.profile.mode_of(cm);
                }
            }
            Msg::Std(m::MavMessage::COMMAND_ACK(a))
                if ack_for_us(a)
                    && a.command == m::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
                    && !self.streams_todo.is_empty() =>
            {
                let (id, hz) = self.streams_todo.remove(0);
                if a.result != m::MavResult::MAV_RESULT_ACCEPTED && id == self.cfg.obstacles.message_id() {
                    // Not an autopilot that relays proximity (PX4 has no OBSTACLE_DISTANCE_3D
                    // stream): the readings come from a sensor component, or not at all, and
                    // the liveness rule says which.
                    self.note(format!(
                        "the autopilot does not stream message {id} ({:?}): proximity from a sensor component only",
                        a.result
                    ));
                } else if a.result != m::MavResult::MAV_RESULT_ACCEPTED {
                    let text = format!("fieldpilot: autopilot refused message {id} at {hz} Hz ({:?})", a.result);
                    tracing::warn!(target: "fieldpilot::bridge", system = self.cfg.target_system, "{text}");
                    out.extend(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, &text));
                }
                if let Some(&(next, hz)) = self.streams_todo.first() {
                    out.push(self.cmd.set_interval(next, hz));
                }
            }
            Msg::Std(m::MavMessage::COMMAND_LONG(c))
                if for_us(c.target_component)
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
            Msg::Std(m::MavMessage::PARAM_REQUEST_LIST(m::PARAM_REQUEST_LIST_DATA { target_component, .. }))
            | Msg::Std(m::MavMessage::PARAM_REQUEST_READ(m::PARAM_REQUEST_READ_DATA { target_component, .. }))
            | Msg::Std(m::MavMessage::PARAM_SET(m::PARAM_SET_DATA { target_component, .. }))
                if for_us(*target_component) =>
            {
                let model = self.model.clone();
                let accept = |c: &BridgeConfig| {
                    ApfDrlController::try_new(DrlCascade::shipped(model.clone()), c.apf)
                        .map(|_| ())
                        .map_err(|e| e.to_string())
                };
                if let Some(c) = params::service(&self.cfg, msg, accept, out)
                    && let Ok(k) = ApfDrlController::try_new(DrlCascade::shipped(self.model.clone()), c.apf)
                {
                    if c.autopilot.is_some() && c.autopilot != self.cfg.autopilot {
                        // FP_AUTOPILOT forced now: its conventions from here on.
                        self.facts = Facts::new(c.autopilot);
                        self.cmd.profile = c.autopilot.unwrap_or_default();
                        self.streams_requested = false;
                    }
                    self.cfg = c;
                    self.ctrl = k;
                }
            }
            Msg::Std(m::MavMessage::SET_POSITION_TARGET_LOCAL_NED(t))
                if t.target_system == self.cfg.target_system
                    && for_us(t.target_component)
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

    fn on_heartbeat(&mut self, h: &m::HEARTBEAT_DATA, now_s: f64, out: &mut Vec<Msg>) {
        if self.facts.on_heartbeat(h.autopilot) {
            let p = self.facts.profile.unwrap_or_default();
            self.cmd.profile = p;
            let text = format!("fieldpilot: {} autopilot, system {}", p.name(), self.cfg.target_system);
            tracing::info!(target: "fieldpilot::bridge", system = self.cfg.target_system, autopilot = p.name(), "{text}");
            out.extend(statustext(m::MavSeverity::MAV_SEVERITY_INFO, &text));
        }
        if self.facts.profile.is_none() {
            // Not an autopilot the bridge knows the conventions of: say so, never command.
            self.say_blocker(out);
            return;
        }
        if self.stop.is_none() {
            // (A stopping bridge changes nothing more on the autopilot.)
            self.facts.ask(&self.cmd, &self.cfg, now_s, out);
            self.choose_by_profile();
            self.say_limits();
            self.say_setpoint_timeout(out);
        }
        // A heartbeat built just before the switch can come just after its ACK.
        let just_acked = self.offboard_acked_s.is_some_and(|t| now_s - t < 0.2);
        let v = &mut self.vehicle;
        v.heartbeat_rx_s = Some(now_s);
        let seen = self.cmd.profile.mode_of(h.custom_mode);
        if !(just_acked && seen.kind != FlightMode::Offboard) {
            v.mode = seen;
        }
        v.armed = h.base_mode.contains(m::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
        v.failsafe = h.system_status == m::MavState::MAV_STATE_CRITICAL;
        self.mission.on_landed(&self.vehicle, out);
        if self.state == State::HandingBack {
            let name = self.cmd.profile.mode_name(self.vehicle.mode);
            let end = self.mission.handback_progress(&self.vehicle, &name, &self.cmd, self.autopilot_ms(), now_s, out);
            if end.is_some() {
                self.goal = None;
                self.state = State::Idle;
            }
        }
        if matches!(self.state, State::Waiting | State::Flying | State::Reached) {
            if self.in_offboard() {
                self.took_over = true;
            } else if self.took_over {
                // Someone else chose the mode: never fight a pilot, a ground station or a
                // failsafe for the vehicle.
                self.took_over = false;
                self.goal = None;
                self.mission.drop_run();
                self.set_state(State::Preempted, out);
            }
        }
        if self.cfg.take_over_missions
            && self.vehicle.mode.kind == FlightMode::Mission
            && !self.mission.downloading()
            && !self.mission.flying()
        {
            self.start_download(now_s, out);
        }
        if !self.streams_requested {
            // The state closes a tick; the obstacles must come every tick too.
            self.streams_requested = true;
            // The proximity message is asked of the autopilot only when it may be the one
            // that sends it (FP_PRX_COMP 0 or 1): a sensor companion's never passes through
            // the autopilot's streams (PX4 refused 11037 at every start, issue #31).
            let from_autopilot = matches!(self.cfg.proximity_component, 0 | 1);
            self.streams_todo = self.cmd.profile.streams(from_autopilot.then(|| self.cfg.obstacles.message_id()));
        }
        if let Some(&(id, hz)) = self.streams_todo.first() {
            out.push(self.cmd.set_interval(id, hz));
        }
    }

    fn start_download(&mut self, now_s: f64, out: &mut Vec<Msg>) {
        self.mission.start_download(&self.cmd, now_s, out);
        if self.state == State::Preempted {
            // MISSION_START after a preemption: the mission may take over again.
            self.state = State::Idle;
        }
    }

    /// A state of time `boot_ms` closes a tick: answered with a setpoint unless it is old.
    fn on_state(&mut self, st: RigidBodyState, boot_ms: u32, std: Option<f64>, now_s: f64, out: &mut Vec<Msg>) {
        let dt = match inputs::arrival(self.estimate.as_ref(), boot_ms) {
            Arrival::New { dt_s } => dt_s,
            Arrival::Rebooted => {
                // Time went back by more than a second: the autopilot rebooted (or the
                // simulator restarted). Whatever was being flown is void.
                self.autopilot_rebooted(out);
                NOMINAL_DT_S
            }
            Arrival::Repeat => {
                // The same state again: a lockstep re-send because our answer was lost, or a
                // duplicate on the way. Answer it again, identically.
                if let Some((t, sp)) = &self.last_setpoint
                    && *t == boot_ms
                {
                    out.push(sp.clone());
                    self.stats.repeated += 1;
                }
                return;
            }
            // A late, reordered state: superseded.
            Arrival::Late => return,
        };
        self.state_dt_s = dt;
        if self.obstacles.heard_since_state {
            // The sensor spoke since the last state: its reading is of this state's time
            // (the autopilot sends a tick's proximity before the tick's state).
            self.obstacles.heard_since_state = false;
            self.obstacles.rx_boot_ms = Some(boot_ms);
        }
        let (p, q) = (st.position_m, st.attitude);
        self.estimate = Some(Estimate { state: st, boot_ms, rx_s: now_s, position_std_m: std });
        if self.cfg.obstacles == ObstacleSource::Closest3d {
            self.obstacles.place(boot_ms, p, q, self.cfg.obstacle_hold_s);
        }
        self.control(now_s, out);
    }

    /// The autopilot's clock restarted: forget the state, the goal and the mission, and say so
    /// (a restarted autopilot starts landed and disarmed; a new goal or MISSION_START is needed).
    fn autopilot_rebooted(&mut self, out: &mut Vec<Msg>) {
        self.estimate = None;
        self.goal = None;
        self.mission.abandon();
        self.obstacles.clear();
        self.last_setpoint = None;
        self.vehicle.home = None;
        self.streams_requested = false;
        self.streams_todo.clear();
        self.ctrl_reset();
        out.extend(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, "fieldpilot: autopilot rebooted, goal cleared"));
        self.state = State::Idle;
    }

    /// The first burst of a clean stop at the latest time seen ([`Bridge::begin_stop`]).
    pub fn release(&mut self, out: &mut Vec<Msg>) {
        self.begin_stop(self.now_s, out);
    }

    /// Periodic work (call at ≥ 10 Hz): own heartbeat at 1 Hz, status, heartbeat loss.
    pub fn tick(&mut self, now_s: f64, out: &mut Vec<Msg>) {
        self.now_s = now_s;
        out.append(&mut self.outbox);
        if self.vehicle.heartbeat_rx_s.is_some() && self.stop.is_none() {
            self.facts.ask(&self.cmd, &self.cfg, now_s, out);
            self.choose_by_profile();
            self.say_limits();
            self.say_setpoint_timeout(out);
        }
        if self.state == State::HandingBack {
            self.mission.handback_due(&self.vehicle, &self.cmd, self.autopilot_ms(), now_s, out);
        }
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
        if self.vehicle.heartbeat_rx_s.is_some_and(|t| now_s - t > self.cfg.heartbeat_timeout_s) {
            self.set_state(State::Lost, out);
        }
        self.mission.tick_download(&self.cmd, now_s, out);
        if let Some(why) = self.stale(now_s) {
            self.hold_on_stale(why, now_s, out);
        }
        if now_s - self.last_status_tx_s >= 1.0 / self.cfg.status_hz {
            self.last_status_tx_s = now_s;
            if let Some(s) = self.status_message() {
                out.push(s);
            }
        }
    }

    /// One mission step: the item's goal, and the hand-back at the end.
    fn mission_step(&mut self, e: &Estimate, now_s: f64, out: &mut Vec<Msg>) {
        let input = StepInput {
            vehicle: &self.vehicle,
            here: &e.state,
            goal: self.goal,
            reach_radius_m: self.cfg.reach_radius_m,
            waypoint_radius_m: self.facts.limits.waypoint_radius_m.filter(|_| self.cfg.by_profile),
            cmd: &self.cmd,
            now_s,
        };
        let action = self.mission.step(&input, out);
        if let Some(g) = action.goal {
            self.goal = Some(g);
            if self.state == State::Idle {
                self.set_state(State::Waiting, out);
            }
        }
        if let Some(how) = action.hand_back {
            // The goal stays: the bridge keeps answering every state with a setpoint that
            // holds it, and repeats the command, until the autopilot shows the mode asked for.
            self.mission.hand_back(how, &self.cmd, Some(e.boot_ms), now_s, out);
            self.set_state(State::HandingBack, out);
        }
    }

    fn control(&mut self, now_s: f64, out: &mut Vec<Msg>) {
        if self.stop.is_some() {
            self.stop_setpoint(out);
            return;
        }
        if self.mission.active()
            && let Some(e) = self.estimate.clone()
        {
            self.mission_step(&e, now_s, out);
            if self.mission.taking_off() {
                return;
            }
        }
        let Some((goal, yaw)) = self.goal else { return };
        if self.state == State::Lost {
            // The heartbeat came back (handled by `handle`): resume waiting, or the hand-back.
            if self.vehicle.heartbeat_rx_s.is_some_and(|t| now_s - t <= self.cfg.heartbeat_timeout_s) {
                let back = if self.mission.handback.is_some() { State::HandingBack } else { State::Waiting };
                self.set_state(back, out);
            } else {
                return;
            }
        }
        let handing_back = self.state == State::HandingBack;
        if handing_back && !self.in_offboard() {
            // The autopilot has the vehicle (or its failsafe has): nothing to stream.
            self.mission.handback_due(&self.vehicle, &self.cmd, self.autopilot_ms(), now_s, out);
            return;
        }
        if self.facts.blocker(&self.cfg).is_some() {
            self.say_blocker(out);
            return;
        }
        self.say_blocker(out);
        if self.waiting_for_proximity(now_s, out) {
            return;
        }
        if let Some(why) = self.stale(now_s) {
            self.hold_on_stale(why, now_s, out);
            return;
        }
        if self.state == State::Holding {
            // Fresh again: take over anew.
            self.ctrl_reset();
            self.set_state(State::Waiting, out);
        }
        let Some(e) = self.estimate.clone() else { return };
        if let Some(home) = self.vehicle.home
            && self.cfg.peer_radius_m > 0.0
        {
            let range = self.cfg.apf.sensing_range_m;
            self.obstacles.add_peers(&e.state, home, self.cfg.peer_radius_m, range, self.cfg.stale_s, now_s);
        }
        self.ctrl.sense(&self.obstacles.readings);
        let target = PositionTarget::hold(goal, yaw);
        let dt = self.state_dt_s;
        let sp = self.setpoint(&e, &target, dt);
        let Some(sp) = sp else {
            self.stats.withheld += 1;
            self.set_state_why(State::Holding, "no finite setpoint", out);
            self.hold(now_s, out);
            return;
        };
        self.last_setpoint = Some((e.boot_ms, sp.clone()));
        out.push(sp);
        self.stats.setpoints += 1;
        if handing_back {
            self.mission.handback_due(&self.vehicle, &self.cmd, self.autopilot_ms(), now_s, out);
            return;
        }
        if !self.in_offboard() {
            // Take over: PX4 enters OFFBOARD only with a fresh setpoint, which just went out.
            if now_s - self.last_mode_request_s > 0.5 {
                self.last_mode_request_s = now_s;
                self.offboard_asked_s = Some(now_s);
                out.extend(self.cmd.set_mode(FlightMode::Offboard));
            }
            return;
        }
        let d = (e.state.position_m - goal).norm();
        if d <= self.cfg.reach_radius_m {
            self.set_state(State::Reached, out);
        } else {
            if self.state != State::Reached {
                self.set_state(State::Flying, out);
            }
            // A mission's next goal comes while the state still says Reached.
            self.watch_progress(&e.state.position_m, &goal, e.boot_ms, now_s, out);
        }
    }

    fn status_message(&self) -> Option<Msg> {
        let e = self.estimate.as_ref()?;
        let o = self.ctrl.last_output()?;
        let (goal, _) = self.goal?;
        let n = self.obstacles.readings.len();
        let stalled_s = self.progress.stalled_s(e.boot_ms);
        Some(offboard::apf_status(e.boot_ms, goal, o, self.obstacles.nearest_m(), n, &self.cfg.apf, stalled_s))
    }
}

#[cfg(test)]
mod tests;
