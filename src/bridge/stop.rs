//! The bridge's clean stop as a handshake (issue #31): on every way out (SIGINT, SIGTERM,
//! `--duration`, a link given up) the bridge commands the stop its profile names (PX4: Hold;
//! ArduCopter: BRAKE, after a level hover setpoint; or the mission's hand-back), repeats it
//! every [`RESEND_S`] until the autopilot's COMMAND_ACK has accepted it, then asks for the
//! HEARTBEAT (MAV_CMD_REQUEST_MESSAGE, which PX4 and ArduPilot answer) until one shows the
//! mode, for at most `timeout_s`, and meanwhile answers each state with a setpoint
//! that stops the vehicle where it is (never the avoidance's); then it sets back every
//! parameter it changed and waits, as long again, for the PARAM_VALUE that shows it. The
//! report says what was confirmed.
//!
//! Before (issue #31's first defect): one setpoint and one BRAKE, and the process exited 2-16 ms
//! later. Over TCP ArduCopter read that BRAKE only when the next client connected; the vehicle
//! stayed in GUIDED and travelled 0.81 m.

use super::profile::{Commander, FlightMode, ModeSeen};
use crate::wire::Msg;
use crate::wire::dialect::std_msgs as m;

/// How often an unconfirmed stop command or parameter is sent again (s).
pub(super) const RESEND_S: f64 = 0.25;

/// A parameter to set back.
#[derive(Debug, Clone, PartialEq)]
struct Restore {
    name: String,
    value: f32,
    confirmed: bool,
}

/// What a stop did.
#[derive(Debug, Clone, PartialEq)]
pub struct StopReport {
    /// The mode commanded (its name as the autopilot's ground station shows it), or `None`
    /// when the bridge was not commanding the vehicle.
    pub commanded: Option<String>,
    /// The autopilot's COMMAND_ACK accepted it.
    pub acknowledged: bool,
    /// A HEARTBEAT showed it.
    pub confirmed: bool,
    /// Each parameter set back: name, value, whether a PARAM_VALUE showed it.
    pub restored: Vec<(String, f32, bool)>,
    /// From the stop's start to its end (s).
    pub elapsed_s: f64,
}

impl std::fmt::Display for StopReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.commanded {
            None => write!(f, "not commanding, nothing to stop")?,
            Some(mode) if self.acknowledged && self.confirmed => write!(f, "{mode} acknowledged and seen")?,
            Some(mode) => write!(
                f,
                "{mode} NOT confirmed ({}, {})",
                if self.acknowledged { "acknowledged" } else { "no ACK" },
                if self.confirmed { "seen" } else { "not seen in a HEARTBEAT" }
            )?,
        }
        for (name, value, ok) in &self.restored {
            write!(f, "; {name} set back to {value}{}", if *ok { "" } else { " (NOT confirmed)" })?;
        }
        write!(f, " in {:.2} s", self.elapsed_s)
    }
}

/// A stop under way.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Stop {
    started_s: f64,
    timeout_s: f64,
    /// The mode asked for and its name, when the bridge was commanding.
    want: Option<(FlightMode, String)>,
    acked: bool,
    seen: bool,
    last_sent_s: f64,
    restores: Vec<Restore>,
    /// When the parameters started being set back.
    restoring_since_s: Option<f64>,
}

impl Stop {
    /// A stop begun at `now_s`: `want` the mode to command (with its name), `restores` the
    /// parameters to set back (name, value). The first command goes out with
    /// [`Stop::due`].
    pub(super) fn new(
        now_s: f64,
        timeout_s: f64,
        want: Option<(FlightMode, String)>,
        restores: Vec<(String, f32)>,
    ) -> Self {
        Self {
            started_s: now_s,
            timeout_s,
            want,
            acked: false,
            seen: false,
            last_sent_s: f64::NEG_INFINITY,
            restores: restores.into_iter().map(|(name, value)| Restore { name, value, confirmed: false }).collect(),
            restoring_since_s: None,
        }
    }

    /// The mode being asked for, until it is confirmed.
    pub(super) fn wants(&self) -> Option<FlightMode> {
        self.want.as_ref().filter(|_| !(self.acked && self.seen)).map(|w| w.0)
    }

    /// A COMMAND_ACK of DO_SET_MODE addressed to the bridge.
    pub(super) fn on_ack(&mut self, result: m::MavResult) {
        if self.want.is_some() && result == m::MavResult::MAV_RESULT_ACCEPTED {
            self.acked = true;
        }
    }

    /// The mode a HEARTBEAT showed.
    pub(super) fn on_mode(&mut self, seen: ModeSeen) {
        if self.want.as_ref().is_some_and(|w| w.0 == seen.kind) {
            self.seen = true;
        }
    }

    /// A PARAM_VALUE from the autopilot.
    pub(super) fn on_param(&mut self, name: &str, value: f32) {
        for r in &mut self.restores {
            if r.name == name && (r.value - value).abs() <= 1e-3 * r.value.abs().max(1.0) {
                r.confirmed = true;
            }
        }
    }

    /// The stop's work at `now_s`: the mode command again while unconfirmed (for `timeout_s`),
    /// then the parameters (as long again); the report once everything is confirmed or the
    /// time is up.
    pub(super) fn due(&mut self, now_s: f64, cmd: &Commander, out: &mut Vec<Msg>) -> Option<StopReport> {
        let resend = now_s - self.last_sent_s >= RESEND_S;
        let mode_done = self.want.is_none() || (self.acked && self.seen) || now_s - self.started_s >= self.timeout_s;
        if !mode_done {
            if resend && let Some((mode, _)) = &self.want {
                self.last_sent_s = now_s;
                if self.acked {
                    // Accepted: the HEARTBEAT that shows it, now rather than within a second.
                    out.push(cmd.request_message(crate::wire::ids::HEARTBEAT));
                } else {
                    out.extend(cmd.set_mode(*mode));
                }
            }
            return None;
        }
        let since = *self.restoring_since_s.get_or_insert(now_s);
        let params_done = self.restores.iter().all(|r| r.confirmed) || now_s - since >= self.timeout_s;
        if !params_done {
            if resend || since == now_s {
                self.last_sent_s = now_s;
                for r in self.restores.iter().filter(|r| !r.confirmed) {
                    out.push(cmd.set_param(&r.name, r.value));
                }
            }
            return None;
        }
        Some(self.report(now_s))
    }

    /// What has been confirmed by `now_s`.
    fn report(&self, now_s: f64) -> StopReport {
        StopReport {
            commanded: self.want.as_ref().map(|w| w.1.clone()),
            acknowledged: self.acked,
            confirmed: self.seen,
            restored: self.restores.iter().map(|r| (r.name.clone(), r.value, r.confirmed)).collect(),
            elapsed_s: now_s - self.started_s,
        }
    }
}

impl super::Bridge {
    /// Begins the clean stop at `now_s`: when the bridge is commanding the vehicle, the mode
    /// its profile stops with (Hold / BRAKE, or the hand-back's), after a setpoint that stops
    /// the vehicle where it is; the parameters it changed go back once that mode is confirmed.
    /// Call [`Self::stop_step`] until it reports, passing what the autopilot answers to
    /// [`Self::handle`] meanwhile.
    pub fn begin_stop(&mut self, now_s: f64, out: &mut Vec<Msg>) {
        if self.stop.is_some() {
            return;
        }
        let commanding = self.in_offboard()
            && matches!(
                self.state,
                super::State::Flying
                    | super::State::Reached
                    | super::State::Waiting
                    | super::State::Holding
                    | super::State::HandingBack
            );
        let mode = match (self.state, self.mission.handback) {
            (super::State::HandingBack, Some(h)) => h.how.mode(),
            _ => FlightMode::Hold,
        };
        let want = commanding.then(|| {
            let custom = self.cmd.profile.custom_mode(mode).unwrap_or(0);
            (mode, self.cmd.profile.mode_name(self.cmd.profile.mode_of(custom)))
        });
        let restores = self.facts.changed();
        if let Some((_, name)) = &want {
            let text = format!("fieldpilot: bridge stopping, {name}");
            tracing::warn!(target: "fieldpilot::bridge", system = self.cfg.target_system, "{text}");
            out.extend(crate::wire::messages::statustext(m::MavSeverity::MAV_SEVERITY_WARNING, &text));
        }
        self.stop = Some(Stop::new(now_s, self.cfg.stop_timeout_s, want, restores));
        if commanding {
            self.stop_setpoint(out);
        }
        let _ = self.stop_step(now_s, out);
    }

    /// The parameters this bridge has changed on the autopilot and not set back, each with
    /// the value to set back: what a shell records (`--state-dir`) so that a bridge killed
    /// before its stop can be told by the next one ([`Self::left_behind`]).
    pub fn changed_params(&self) -> Vec<(String, f32)> {
        self.facts.changed()
    }

    /// An earlier bridge changed `name` from `original` and never set it back: this one sets
    /// it back when it stops, and says so when it reads the parameter.
    pub fn left_behind(&mut self, name: &str, original: f32) {
        self.facts.left_behind(name, f64::from(original));
    }

    /// The clean stop's work at `now_s` (the stop's own timing): `Some` once it is over.
    pub fn stop_step(&mut self, now_s: f64, out: &mut Vec<Msg>) -> Option<StopReport> {
        self.latest.now_s = now_s;
        let cmd = self.cmd;
        self.stop.as_mut()?.due(now_s, &cmd, out)?;
        self.end_stop(now_s)
    }

    /// Ends the clean stop at `now_s` with what was confirmed so far: the link closed, and
    /// nothing more can be sent or heard. `None` when no stop had begun.
    pub fn end_stop(&mut self, now_s: f64) -> Option<StopReport> {
        let r = self.stop.as_ref()?.report(now_s);
        for (name, _, ok) in &r.restored {
            if *ok {
                self.facts.restored(name);
            }
        }
        Some(r)
    }

    /// While the stop's mode is not confirmed, each state is answered with a setpoint that
    /// stops the vehicle where it is, never the avoidance's: the attitude output a level
    /// attitude at hover thrust, the position output the vehicle's position with no velocity.
    pub(super) fn stop_setpoint(&mut self, out: &mut Vec<Msg>) {
        if self.stop.as_ref().is_some_and(|s| s.wants().is_none()) {
            return;
        }
        let Some(e) = self.latest.estimate.clone() else { return };
        let yaw = e.state.attitude.euler_angles().2;
        let sp = match self.cfg.output {
            super::Output::Attitude => {
                let hover = self.facts.hover_thrust.unwrap_or(1.0 / self.pilot.model().params().rotor.thrust_to_weight);
                super::offboard::level_hover(yaw, hover, e.boot_ms, self.cfg.target_system)
            }
            super::Output::Position => super::offboard::position_target(
                &e.state.position_m,
                &crate::math::Vec3::zeros(),
                None,
                yaw,
                e.boot_ms,
                self.cfg.target_system,
            ),
            super::Output::Actuators => None,
        };
        out.extend(sp);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bridge::profile::Profile;

    fn modes(out: &[Msg]) -> usize {
        out.iter()
            .filter(|m| matches!(m, Msg::Std(m::MavMessage::COMMAND_LONG(c)) if c.command == m::MavCmd::MAV_CMD_DO_SET_MODE))
            .count()
    }

    #[test]
    fn the_stop_is_repeated_until_acknowledged_and_seen_then_the_parameters_until_shown() {
        // GIVEN a stop of an ArduCopter flying in GUIDED, whose GUID_TIMEOUT the bridge shortened
        let cmd = Commander { target_system: 1, profile: Profile::ArduPilot };
        let hold = Profile::ArduPilot.mode_of(17);
        let mut s = Stop::new(10.0, 1.5, Some((FlightMode::Hold, "BRAKE".into())), vec![("GUID_TIMEOUT".into(), 3.0)]);
        let mut out = Vec::new();
        // WHEN nothing answers THEN BRAKE goes out every 0.25 s
        for k in 0..4 {
            assert_eq!(s.due(10.0 + 0.25 * f64::from(k), &cmd, &mut out), None);
        }
        assert_eq!(modes(&out), 4);
        // An ACK alone is not enough; the HEARTBEAT's mode too, asked for at once.
        s.on_ack(m::MavResult::MAV_RESULT_ACCEPTED);
        out.clear();
        assert_eq!(s.due(11.0, &cmd, &mut out), None);
        assert_eq!(modes(&out), 0, "acknowledged: not asked again");
        assert!(
            matches!(&out[..], [Msg::Std(m::MavMessage::COMMAND_LONG(c))]
                if c.command == m::MavCmd::MAV_CMD_REQUEST_MESSAGE && c.param1 == 0.0),
            "the HEARTBEAT asked for: {out:?}"
        );
        s.on_mode(hold);
        out.clear();
        // THEN the parameter goes back, repeated until a PARAM_VALUE shows it
        assert_eq!(s.due(11.05, &cmd, &mut out), None);
        assert!(matches!(&out[..], [Msg::Std(m::MavMessage::PARAM_SET(p))] if p.param_value == 3.0), "{out:?}");
        s.on_param("GUID_TIMEOUT", 3.0);
        let r = s.due(11.1, &cmd, &mut out).expect("done");
        assert!((r.elapsed_s - 1.1).abs() < 1e-9);
        assert!(r.acknowledged && r.confirmed && r.restored == [("GUID_TIMEOUT".to_string(), 3.0, true)]);
        assert!(r.to_string().starts_with("BRAKE acknowledged and seen; GUID_TIMEOUT set back to 3"), "{r}");
    }

    #[test]
    fn an_autopilot_that_never_answers_ends_the_stop_at_its_timeouts_and_says_so() {
        let cmd = Commander { target_system: 1, profile: Profile::Px4 };
        let mut s = Stop::new(0.0, 1.0, Some((FlightMode::Hold, "Hold".into())), vec![("X".into(), 1.0)]);
        let mut out = Vec::new();
        let mut t = 0.0;
        let r = loop {
            if let Some(r) = s.due(t, &cmd, &mut out) {
                break r;
            }
            t += 0.05;
        };
        assert!(!r.acknowledged && !r.confirmed && !r.restored[0].2, "{r:?}");
        assert!((1.95..2.1).contains(&r.elapsed_s), "the mode's second, then the parameters': {}", r.elapsed_s);
        assert!(r.to_string().contains("NOT confirmed (no ACK, not seen in a HEARTBEAT)"), "{r}");
        // Not commanding and nothing changed: done at once.
        let mut idle = Stop::new(5.0, 1.0, None, Vec::new());
        assert_eq!(idle.due(5.0, &cmd, &mut out).map(|r| r.elapsed_s), Some(0.0));
    }
}
