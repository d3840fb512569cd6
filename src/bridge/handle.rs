//! What the bridge does with each message it hears: [`Bridge::handle`] is the dispatch, one
//! function per message (or per family: the acknowledgements, the parameter service), each
//! short enough to read at once (issue #30, item 2). Where the message comes from decides
//! whether it counts: the autopilot is component 1 of the target system; proximity comes
//! from it or from the sensor component FP_PRX_COMP names.

use super::config::{BridgeConfig, ObstacleSource};
use super::profile::FlightMode;
use super::{Bridge, State, inputs, params};
use crate::control::{ApfDrlController, DrlCascade};
use crate::frames::ned_to_enu;
use crate::math::Vec3;
use crate::wire::Msg;
use crate::wire::dialect::std_msgs as m;
use crate::wire::messages::statustext;

/// Who sent a message, as the bridge judges it.
#[derive(Debug, Clone, Copy)]
struct From {
    /// Component 1 of the vehicle's system.
    autopilot: bool,
    /// The autopilot relaying a sensor, or a sensor component of the vehicle's own system
    /// (ArduPilot consumes proximity; it does not send it).
    sensor: bool,
    sys: u8,
    comp: u8,
}

impl Bridge {
    /// Handles a message from system `sys`, component `comp`, received at `now_s`. Returns
    /// after appending what to send (setpoints are answered at once, on the state's time).
    pub fn handle(&mut self, msg: &Msg, sys: u8, comp: u8, now_s: f64, out: &mut Vec<Msg>) {
        self.latest.now_s = now_s;
        let from = From {
            autopilot: sys == self.cfg.target_system && comp == 1,
            sensor: sys == self.cfg.target_system
                && (self.cfg.proximity_component == 0 || comp == self.cfg.proximity_component),
            sys,
            comp,
        };
        let for_us = |target_component: u8| target_component == self.cfg.component_id;
        let Msg::Std(std) = msg else { return };
        match std {
            m::MavMessage::HEARTBEAT(h) if from.autopilot => {
                self.on_heartbeat(h, now_s, out);
                if let Some(s) = &mut self.stop {
                    s.on_mode(self.vehicle.mode);
                }
            }
            m::MavMessage::PARAM_VALUE(v) if from.autopilot => {
                self.facts.on_param(v);
                if let Some(s) = &mut self.stop {
                    s.on_param(v.param_id.to_str().unwrap_or(""), v.param_value);
                }
            }
            m::MavMessage::COMMAND_ACK(a) if self.ack_for_us(a, from) => self.on_command_ack(a, now_s, out),
            m::MavMessage::AUTOPILOT_VERSION(v) if from.autopilot => {
                self.facts.on_version(v);
                self.choose_by_profile();
            }
            m::MavMessage::OBSTACLE_DISTANCE(d) if from.sensor => {
                let at = (self.cfg.obstacles == ObstacleSource::Scan).then_some(()).and(self.latest.estimate.as_ref());
                self.obstacles.on_scan(d, at.map(|e| &e.state), self.cfg.apf.sensing_range_m, now_s);
                self.obstacles.heard_since_state = true;
            }
            m::MavMessage::OBSTACLE_DISTANCE_3D(d)
                if from.sensor && self.cfg.obstacles == ObstacleSource::Closest3d =>
            {
                self.obstacles.on_closest_point(d, now_s);
                self.obstacles.heard_since_state = true;
            }
            m::MavMessage::ATTITUDE_QUATERNION(a) if from.autopilot => {
                if let Some(att) = inputs::attitude_of(a) {
                    self.latest.attitude = Some(att);
                }
            }
            m::MavMessage::LOCAL_POSITION_NED(l) if from.autopilot => self.on_local_position(l, now_s, out),
            m::MavMessage::ODOMETRY(o) if from.autopilot => {
                let Some(st) = inputs::state_of_odometry(o) else { return };
                self.latest.odometry_rx_s = Some(now_s);
                let std = inputs::position_std_of_odometry(o);
                self.on_state(st, (o.time_usec / 1000) as u32, std, now_s, out);
            }
            m::MavMessage::EXTENDED_SYS_STATE(x) if from.autopilot => {
                self.vehicle.landed = Some(x.landed_state);
                self.mission.on_landed(&self.vehicle, out);
            }
            m::MavMessage::MISSION_CURRENT(c) if from.autopilot => self.vehicle.current_item = Some(c.seq),
            m::MavMessage::GLOBAL_POSITION_INT(g)
                if self.cfg.peer_radius_m > 0.0 && sys != self.cfg.target_system && comp == 1 =>
            {
                self.on_peer(sys, g, now_s, out);
            }
            m::MavMessage::HOME_POSITION(h) if from.autopilot => self.on_home(h),
            m::MavMessage::MISSION_COUNT(c) if from.autopilot && for_us(c.target_component) => {
                self.mission.on_count(c.count, &self.cmd, now_s, out);
            }
            m::MavMessage::MISSION_ITEM_INT(it) if from.autopilot && for_us(it.target_component) => {
                self.mission.on_item(it, &self.cmd, now_s, out);
            }
            m::MavMessage::COMMAND_LONG(c)
                if for_us(c.target_component)
                    && (c.target_system == self.cfg.target_system || c.target_system == 0) =>
            {
                self.on_command_long(c, from, now_s, out);
            }
            m::MavMessage::PARAM_REQUEST_LIST(m::PARAM_REQUEST_LIST_DATA { target_component, .. })
            | m::MavMessage::PARAM_REQUEST_READ(m::PARAM_REQUEST_READ_DATA { target_component, .. })
            | m::MavMessage::PARAM_SET(m::PARAM_SET_DATA { target_component, .. })
                if for_us(*target_component) =>
            {
                self.on_param_service(msg, out);
            }
            m::MavMessage::SET_POSITION_TARGET_LOCAL_NED(t)
                if t.target_system == self.cfg.target_system
                    && for_us(t.target_component)
                    && t.coordinate_frame == m::MavFrame::MAV_FRAME_LOCAL_NED =>
            {
                self.on_position_target(t, out);
            }
            _ => {}
        }
    }

    /// A COMMAND_ACK answers this bridge only when the autopilot sent it to the bridge (or to
    /// nobody).
    fn ack_for_us(&self, a: &m::COMMAND_ACK_DATA, from: From) -> bool {
        from.autopilot
            && (a.target_system == 0 || a.target_system == self.cfg.source_system)
            && (a.target_component == 0 || a.target_component == self.cfg.component_id)
    }

    /// The acknowledgements, by what they answer: a stopping bridge's mode change, the
    /// mission's hand-back, the take-over to OFFBOARD, a stream request.
    fn on_command_ack(&mut self, a: &m::COMMAND_ACK_DATA, now_s: f64, out: &mut Vec<Msg>) {
        let set_mode = a.command == m::MavCmd::MAV_CMD_DO_SET_MODE;
        if set_mode && let Some(s) = &mut self.stop {
            s.on_ack(a.result);
        } else if self.mission.handback_ack(a.command, a.result, out) {
        } else if set_mode
            && a.result == m::MavResult::MAV_RESULT_ACCEPTED
            && matches!(self.state, State::Waiting | State::Flying | State::Reached)
            && self.takeover.on_accepted(now_s)
        {
            if let Some(cm) = self.cmd.profile.custom_mode(FlightMode::Offboard) {
                self.vehicle.mode = self.cmd.profile.mode_of(cm);
            }
        } else if a.command == m::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL && self.requests.waiting() {
            self.on_stream_ack(a.result, out);
        }
    }

    /// The answer to the first stream request still waiting; the next one goes out.
    fn on_stream_ack(&mut self, result: m::MavResult, out: &mut Vec<Msg>) {
        let Some(((id, hz), next)) = self.requests.on_answer() else { return };
        if result != m::MavResult::MAV_RESULT_ACCEPTED && id == self.cfg.obstacles.message_id() {
            // Not an autopilot that relays proximity (PX4 has no OBSTACLE_DISTANCE_3D
            // stream): the readings come from a sensor component, or not at all, and
            // the liveness rule says which.
            self.note(format!(
                "the autopilot does not stream message {id} ({result:?}): proximity from a sensor component only"
            ));
        } else if result != m::MavResult::MAV_RESULT_ACCEPTED {
            let text = format!("fieldpilot: autopilot refused message {id} at {hz} Hz ({result:?})");
            tracing::warn!(target: "fieldpilot::bridge", system = self.cfg.target_system, "{text}");
            out.extend(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, &text));
        }
        if let Some((next, hz)) = next {
            out.push(self.cmd.set_interval(next, hz));
        }
    }

    /// Without ODOMETRY (ArduPilot streams LOCAL_POSITION_NED + ATTITUDE_QUATERNION), the
    /// estimate is their combination and LOCAL_POSITION_NED closes the tick.
    fn on_local_position(&mut self, l: &m::LOCAL_POSITION_NED_DATA, now_s: f64, out: &mut Vec<Msg>) {
        if self.latest.odometry_rx_s.is_some_and(|t| now_s - t <= self.cfg.stale_s) {
            return;
        }
        if let Some(st) = self.latest.attitude.and_then(|att| inputs::state_of_local_position(l, att)) {
            self.on_state(st, l.time_boot_ms, None, now_s, out);
        }
    }

    /// Another vehicle's position, for the peers the avoidance keeps clear of (its home is
    /// needed to place it).
    fn on_peer(&mut self, sys: u8, g: &m::GLOBAL_POSITION_INT_DATA, now_s: f64, out: &mut Vec<Msg>) {
        self.obstacles.on_peer(sys, g, now_s);
        if self.vehicle.home.is_none() && self.requests.ask_home(now_s) {
            out.push(self.cmd.request_message(crate::wire::ids::HOME_POSITION));
        }
    }

    /// Home, kept while a mission flies: PX4 SIH re-sends home with its altitude wandering
    /// ±0.6 m (issue #14), which moved every waypoint with it.
    fn on_home(&mut self, h: &m::HOME_POSITION_DATA) {
        if let Some(home) = super::Vehicle::home_of(h)
            && !(self.mission.flying() && self.vehicle.home.is_some())
        {
            self.vehicle.home = Some(home);
        }
    }

    /// A command to the bridge: MISSION_START flies the autopilot's mission; anything else is
    /// UNSUPPORTED. Every command is acknowledged.
    fn on_command_long(&mut self, c: &m::COMMAND_LONG_DATA, from: From, now_s: f64, out: &mut Vec<Msg>) {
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
            target_system: from.sys,
            target_component: from.comp,
        })));
    }

    /// The parameter protocol on the bridge's own component: a change is taken only when the
    /// controller it makes is valid.
    fn on_param_service(&mut self, msg: &Msg, out: &mut Vec<Msg>) {
        let model = self.pilot.model().clone();
        let accept = |c: &BridgeConfig| {
            ApfDrlController::try_new(DrlCascade::shipped(model.clone()), c.avoid())
                .map(|_| ())
                .map_err(|e| e.to_string())
        };
        if let Some(c) = params::service(&self.cfg, msg, accept, out)
            && let Ok(k) = ApfDrlController::try_new(DrlCascade::shipped(self.pilot.model().clone()), c.avoid())
        {
            if c.autopilot.is_some() && c.autopilot != self.cfg.autopilot {
                // FP_AUTOPILOT forced now: its conventions from here on.
                self.facts = super::Facts::new(c.autopilot);
                self.cmd.profile = c.autopilot.unwrap_or_default();
                self.requests.list_again();
            }
            self.cfg = c;
            self.pilot.ctrl = k;
        }
    }

    /// A goal from a ground station, in the local NED frame; a non-finite one is ignored.
    fn on_position_target(&mut self, t: &m::SET_POSITION_TARGET_LOCAL_NED_DATA, out: &mut Vec<Msg>) {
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

    /// A heartbeat of the autopilot: what it is (once), the mode it shows, whether someone
    /// else took the vehicle, and the stream requests once it is known.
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
        self.see_mode(h, now_s, out);
        if self.state == State::HandingBack {
            let name = self.cmd.profile.mode_name(self.vehicle.mode);
            let end = self.mission.handback_progress(&self.vehicle, &name, &self.cmd, self.autopilot_ms(), now_s, out);
            if end.is_some() {
                self.goal = None;
                self.state = State::Idle;
            }
        }
        self.see_take_over(out);
        if self.cfg.take_over_missions
            && self.vehicle.mode.kind == FlightMode::Mission
            && !self.mission.downloading()
            && !self.mission.flying()
        {
            self.start_download(now_s, out);
        }
        self.request_streams(out);
    }

    /// The mode, arming and failsafe a heartbeat shows. A heartbeat built just before the
    /// switch to OFFBOARD can come just after its ACK: it does not undo the ACK.
    fn see_mode(&mut self, h: &m::HEARTBEAT_DATA, now_s: f64, out: &mut Vec<Msg>) {
        let v = &mut self.vehicle;
        v.heartbeat_rx_s = Some(now_s);
        let seen = self.cmd.profile.mode_of(h.custom_mode);
        if self.takeover.believe(seen.kind == FlightMode::Offboard, now_s) {
            v.mode = seen;
        }
        v.armed = h.base_mode.contains(m::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
        v.failsafe = h.system_status == m::MavState::MAV_STATE_CRITICAL;
        self.mission.on_landed(&self.vehicle, out);
    }

    /// In OFFBOARD the bridge has the vehicle; out of it after having had it, someone else
    /// chose the mode: never fight a pilot, a ground station or a failsafe for the vehicle.
    fn see_take_over(&mut self, out: &mut Vec<Msg>) {
        if matches!(self.state, State::Waiting | State::Flying | State::Reached)
            && self.takeover.see(self.in_offboard()) == super::takeover::Seen::Preempted
        {
            self.goal = None;
            self.mission.drop_run();
            self.set_state(State::Preempted, out);
        }
    }

    /// The streams the profile needs, asked once the autopilot is known, one request at a
    /// time (the next goes out with the answer to the last, or with the next heartbeat).
    fn request_streams(&mut self, out: &mut Vec<Msg>) {
        // The state closes a tick; the obstacles must come every tick too. The proximity
        // message is asked of the autopilot only when it may be the one that sends it
        // (FP_PRX_COMP 0 or 1): a sensor companion's never passes through the autopilot's
        // streams (PX4 refused 11037 at every start, issue #31).
        let from_autopilot = matches!(self.cfg.proximity_component, 0 | 1);
        let (profile, proximity) = (self.cmd.profile, self.cfg.obstacles.message_id());
        if let Some((id, hz)) = self.requests.on_heartbeat(|| profile.streams(from_autopilot.then_some(proximity))) {
            out.push(self.cmd.set_interval(id, hz));
        }
    }

    /// MISSION_START, or a mission the autopilot flies: the mission is downloaded and flown
    /// with avoidance.
    pub(super) fn start_download(&mut self, now_s: f64, out: &mut Vec<Msg>) {
        self.mission.start_download(&self.cmd, now_s, out);
        if self.state == State::Preempted {
            // MISSION_START after a preemption: the mission may take over again.
            self.state = State::Idle;
        }
    }
}
