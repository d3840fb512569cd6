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
mod handle;
mod inputs;
pub mod kill_safe;
mod liveness;
mod mission;
mod notices;
mod obstacles;
mod offboard;
pub mod params;
mod pilot;
pub mod profile;
mod progress;
mod reference;
mod requests;
mod stop;
mod takeover;

pub use autopilot::Blocker;
pub use config::{BRIDGE_COMPID, BridgeConfig, ObstacleSource, Output};
pub use mission::Handover;
pub use obstacles::MAX_OBSTACLES;
pub use stop::StopReport;

use crate::control::{ApfDrlController, Controller, DrlCascade, PositionTarget};
use crate::error::ConfigError;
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

/// One vehicle's bridge: a dispatch over the parts that own their state.
#[derive(Debug)]
pub struct Bridge {
    cfg: BridgeConfig,
    /// The APF + DRL controller and the model it flies.
    pilot: pilot::Pilot,
    /// The autopilot's addressing and conventions, for every command.
    cmd: Commander,
    /// What the autopilot's heartbeats and status say of the vehicle.
    vehicle: Vehicle,
    /// The latest state estimate, and the time.
    latest: inputs::Latest,
    obstacles: Obstacles,
    /// What went out, for what comes next, and the counters.
    sent: offboard::Sent,
    goal: Option<(Vec3, f64)>,
    state: State,
    /// Taking the vehicle over, and seeing it taken back.
    takeover: takeover::TakeOver,
    /// Streams and home asked of the autopilot.
    requests: requests::Requests,
    mission: MissionClient,
    /// What the bridge has learned of the autopilot (conventions, hover thrust, settings).
    facts: Facts,
    /// What has been said to the operator, each thing once.
    notices: notices::Notices,
    /// Progress towards the goal (no-progress detection).
    progress: progress::Progress,
    /// The clean stop under way ([`Bridge::begin_stop`]).
    stop: Option<stop::Stop>,
}

impl Bridge {
    /// A bridge with validated settings.
    ///
    /// # Errors
    /// [`ConfigError`] for bad settings.
    pub fn try_new(cfg: BridgeConfig, model: Quadrotor) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let ctrl = ApfDrlController::try_new(DrlCascade::shipped(model), cfg.avoid())?;
        let cmd = Commander { target_system: cfg.target_system, profile: cfg.autopilot.unwrap_or(Profile::Px4) };
        let facts = Facts::new(cfg.autopilot);
        Ok(Self {
            cfg,
            pilot: pilot::Pilot::new(ctrl),
            cmd,
            vehicle: Vehicle::new(),
            latest: inputs::Latest::default(),
            obstacles: Obstacles::default(),
            sent: offboard::Sent::default(),
            goal: None,
            state: State::Idle,
            takeover: takeover::TakeOver::default(),
            requests: requests::Requests::default(),
            mission: MissionClient::new(),
            facts,
            notices: notices::Notices::default(),
            progress: progress::Progress::default(),
            stop: None,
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
        self.sent.outbox.extend(msgs);
    }

    /// What it is doing.
    pub fn state(&self) -> State {
        self.state
    }

    /// Counters.
    pub fn stats(&self) -> BridgeStats {
        BridgeStats {
            obstacles_dropped: self.obstacles.dropped,
            reference_resyncs: self.pilot.reference.resyncs,
            ..self.sent.stats
        }
    }

    /// The last state estimate (local ENU about the autopilot's home).
    pub fn estimate(&self) -> Option<&RigidBodyState> {
        self.latest.estimate.as_ref().map(|e| &e.state)
    }

    /// The current settings.
    pub fn config(&self) -> &BridgeConfig {
        &self.cfg
    }

    /// Sets the goal: a position in the autopilot's local frame as ENU (m) and a heading.
    pub fn set_goal(&mut self, position_enu_m: Vec3, yaw_rad: f64, out: &mut Vec<Msg>) {
        self.goal = Some((position_enu_m, yaw_rad));
        self.takeover.restart();
        self.notices.restart();
        self.mission.handback = None;
        self.pilot.restart();
        self.set_state(State::Waiting, out);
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
            self.takeover.restart();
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
        if self.vehicle.mode.kind != FlightMode::Hold && self.takeover.ask_hold(now_s) {
            self.sent.stats.holds += 1;
            out.extend(self.cmd.set_mode(FlightMode::Hold));
        }
    }

    fn autopilot_ms(&self) -> Option<u32> {
        self.latest.estimate.as_ref().map(|e| e.boot_ms)
    }

    /// A state of time `boot_ms` closes a tick: answered with a setpoint unless it is old.
    fn on_state(&mut self, st: RigidBodyState, boot_ms: u32, std: Option<f64>, now_s: f64, out: &mut Vec<Msg>) {
        let dt = match inputs::arrival(self.latest.estimate.as_ref(), boot_ms) {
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
                if let Some((t, sp)) = &self.sent.setpoint
                    && *t == boot_ms
                {
                    out.push(sp.clone());
                    self.sent.stats.repeated += 1;
                }
                return;
            }
            // A late, reordered state: superseded.
            Arrival::Late => return,
        };
        self.latest.dt_s = dt;
        if self.obstacles.heard_since_state {
            // The sensor spoke since the last state: its reading is of this state's time
            // (the autopilot sends a tick's proximity before the tick's state).
            self.obstacles.heard_since_state = false;
            self.obstacles.rx_boot_ms = Some(boot_ms);
        }
        let (p, q) = (st.position_m, st.attitude);
        self.latest.estimate = Some(Estimate { state: st, boot_ms, rx_s: now_s, position_std_m: std });
        if self.cfg.obstacles == ObstacleSource::Closest3d {
            self.obstacles.place(boot_ms, p, q, self.cfg.obstacle_hold_s);
        }
        self.control(now_s, out);
    }

    /// The autopilot's clock restarted: forget the state, the goal and the mission, and say so
    /// (a restarted autopilot starts landed and disarmed; a new goal or MISSION_START is needed).
    fn autopilot_rebooted(&mut self, out: &mut Vec<Msg>) {
        self.latest.estimate = None;
        self.goal = None;
        self.mission.abandon();
        self.obstacles.clear();
        self.sent.setpoint = None;
        self.vehicle.home = None;
        self.requests.forget();
        self.pilot.reset();
        out.extend(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, "fieldpilot: autopilot rebooted, goal cleared"));
        self.state = State::Idle;
    }

    /// The first burst of a clean stop at the latest time seen ([`Bridge::begin_stop`]).
    pub fn release(&mut self, out: &mut Vec<Msg>) {
        self.begin_stop(self.latest.now_s, out);
    }

    /// Periodic work (call at ≥ 10 Hz): own heartbeat at 1 Hz, status, heartbeat loss.
    pub fn tick(&mut self, now_s: f64, out: &mut Vec<Msg>) {
        self.latest.now_s = now_s;
        out.append(&mut self.sent.outbox);
        if self.vehicle.heartbeat_rx_s.is_some() && self.stop.is_none() {
            self.facts.ask(&self.cmd, &self.cfg, now_s, out);
            self.choose_by_profile();
            self.say_limits();
            self.say_setpoint_timeout(out);
        }
        if self.state == State::HandingBack {
            self.mission.handback_due(&self.vehicle, &self.cmd, self.autopilot_ms(), now_s, out);
        }
        if now_s - self.sent.heartbeat_s >= 1.0 {
            self.sent.heartbeat_s = now_s;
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
        if now_s - self.sent.status_s >= 1.0 / self.cfg.status_hz {
            self.sent.status_s = now_s;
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
            && let Some(e) = self.latest.estimate.clone()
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
            self.pilot.restart();
            self.set_state(State::Waiting, out);
        }
        let Some(e) = self.latest.estimate.clone() else { return };
        if let Some(home) = self.vehicle.home
            && self.cfg.peer_radius_m > 0.0
        {
            let range = self.cfg.apf.sensing_range_m;
            self.obstacles.add_peers(&e.state, home, self.cfg.peer_radius_m, range, self.cfg.stale_s, now_s);
        }
        self.pilot.ctrl.sense(&self.obstacles.readings);
        self.pilot.ctrl.set_position_std(e.position_std_m.unwrap_or(0.0));
        let target = PositionTarget::hold(goal, yaw);
        let dt = self.latest.dt_s;
        // Rule 8 flies a late estimate forward; position output flies the cascade on its own
        // model, which is never late.
        let late_s = if matches!(self.cfg.output, config::Output::Position) { 0.0 } else { self.cfg.estimate_delay_s };
        self.pilot.ctrl.set_estimate_delay(late_s, dt);
        let sp = self.setpoint(&e, &target, dt);
        let Some(sp) = sp else {
            self.sent.stats.withheld += 1;
            self.set_state_why(State::Holding, "no finite setpoint", out);
            self.hold(now_s, out);
            return;
        };
        self.sent.setpoint = Some((e.boot_ms, sp.clone()));
        out.push(sp);
        self.sent.stats.setpoints += 1;
        if handing_back {
            self.mission.handback_due(&self.vehicle, &self.cmd, self.autopilot_ms(), now_s, out);
            return;
        }
        if !self.in_offboard() {
            // Take over: PX4 enters OFFBOARD only with a fresh setpoint, which just went out.
            if self.takeover.ask_offboard(now_s) {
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
        let e = self.latest.estimate.as_ref()?;
        let o = self.pilot.ctrl.last_output()?;
        let (goal, _) = self.goal?;
        let n = self.obstacles.readings.len();
        let stalled_s = self.progress.stalled_s(e.boot_ms);
        let mut msg =
            offboard::apf_status(e.boot_ms, goal, o, self.obstacles.nearest_m(), n, &self.cfg.avoid(), stalled_s);
        if let (Some(plan), Msg::Own(crate::wire::dialect::own::MavMessage::FIELDPILOT_APF_STATUS(d))) =
            (self.pilot.ctrl.plan_info(), &mut msg)
        {
            offboard::plan_status(d, plan, o);
        }
        Some(msg)
    }
}

#[cfg(test)]
mod tests;
