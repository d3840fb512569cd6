//! The settings by profile (issue #31, item 4): once the bridge knows what it flies — PX4,
//! ArduPilot, or `fieldpilot sim` (AUTOPILOT_VERSION's `flight_custom_version` "fieldplt") —
//! it chooses what differs between them, and says what it chose and why, once, to its operator
//! ([`super::Bridge::take_notes`], printed by `fieldpilot bridge`) and in the log. With
//! `by_profile` off (an explicit `--output`, or a library user's [`super::BridgeConfig`]) the
//! settings are used as they are, and only what the autopilot was found to be is said.
//!
//! | setting | PX4 | ArduPilot | fieldpilot sim |
//! |---|---|---|---|
//! | output | position | position | attitude |
//! | kill-safe speed bound (position output) | COM_OF_LOSS_T, Hold at MPC_ACC_HOR | GUID_TIMEOUT, WPNAV_ACCEL, PSC_JERK_XY | off |
//! | acceleration feed-forward | on | on | off (the sim refuses it) |
//! | mission waypoints without param2 | NAV_ACC_RAD | WPNAV_RADIUS | FP_REACH_RAD |
//! | proximity stream asked of the autopilot | only the scan, and only with FP_PRX_COMP 0 or 1 | none | as PX4 |
//! | clean stop | Hold | BRAKE | Hold |

use super::config::Output;
use super::profile::Profile;
use super::{Bridge, BridgeConfig};

/// What the bridge flies, as far as the settings go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AutopilotKind {
    /// A real PX4 (or PX4 SITL, SIH).
    Px4,
    /// A real ArduPilot (or its SITL).
    ArduPilot,
    /// The bundled simulator: PX4's conventions, the CF2X's dynamics.
    FieldpilotSim,
}

impl AutopilotKind {
    /// The kind of a `profile` autopilot that is or is not `fieldpilot sim`.
    pub fn of(profile: Profile, fieldpilot_sim: bool) -> Self {
        match (profile, fieldpilot_sim) {
            (_, true) => Self::FieldpilotSim,
            (Profile::Px4, false) => Self::Px4,
            (Profile::ArduPilot, false) => Self::ArduPilot,
        }
    }

    /// Its name as the notes give it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Px4 => "PX4",
            Self::ArduPilot => "ArduPilot",
            Self::FieldpilotSim => "fieldpilot sim",
        }
    }

    /// The output chosen for it, and why.
    pub fn output(self) -> (Output, &'static str) {
        match self {
            Self::Px4 | Self::ArduPilot => (
                Output::Position,
                "its own position controller flies its airframe along the CF2X model the cascade flies, and a dead bridge leaves a target its loss reaction brakes from (an attitude setpoint coasts on ArduCopter and outlived COM_OF_LOSS_T on PX4 SIH)",
            ),
            Self::FieldpilotSim => {
                (Output::Attitude, "the CF2X the networks were trained on: the paper's cascade end to end")
            }
        }
    }

    /// Whether the acceleration feed-forward is sent with position targets.
    pub fn accel_feed_forward(self) -> bool {
        self != Self::FieldpilotSim
    }
}

/// The settings `cfg` gets for `kind` when they go by profile.
pub fn apply(cfg: &mut BridgeConfig, kind: AutopilotKind) {
    cfg.output = kind.output().0;
    cfg.accel_feed_forward = kind.accel_feed_forward();
}

impl Bridge {
    /// Once the autopilot's kind is known: the settings by profile (when asked for) and the
    /// notes that say them.
    pub(super) fn choose_by_profile(&mut self) {
        if self.facts.limits.chosen {
            return;
        }
        let (Some(p), Some(sim)) = (self.facts.profile, self.facts.fieldpilot_sim) else { return };
        let kind = AutopilotKind::of(p, sim);
        if self.cfg.by_profile {
            apply(&mut self.cfg, kind);
            let (output, why) = kind.output();
            self.note(format!("{}: output {} by profile: {why}", kind.name(), output.name()));
            if self.cfg.output == Output::Position {
                let ff = if self.cfg.accel_feed_forward { "with" } else { "without" };
                self.note(format!("{}: position targets {ff} the model's acceleration as feed-forward", kind.name()));
            }
        } else {
            self.note(format!("{}: output {} as configured", kind.name(), self.cfg.output.name()));
        }
        self.facts.limits.chosen = true;
    }

    /// Once the autopilot's loss reaction and waypoint radius are read (or known not to be
    /// wanted): what the kill-safe bound and the missions will fly by, said once.
    pub(super) fn say_limits(&mut self) {
        if !self.facts.limits.chosen || self.facts.limits.limits_said || self.facts.blocker(&self.cfg).is_some() {
            return;
        }
        self.facts.limits.limits_said = true;
        let name = self.facts.profile.map_or("autopilot", |p| p.name());
        match self.facts.loss_reaction(&self.cfg) {
            Some(Ok(r)) => self.note(format!(
                "{name}: kill-safe: speed bounded so that {:.2} s of the last setpoint then a stop at {:.1} m/s² (+{:.2} s to build up) ends {:.2} m short of what is seen ahead (1 m of room: {:.2} m/s)",
                r.delay_s,
                r.accel_mps2,
                r.ramp_s,
                self.cfg.kill_margin_m,
                r.max_speed_mps(1.0),
            )),
            Some(Err(why)) => {
                let text = format!("fieldpilot: NOT kill-safe: {why}");
                tracing::warn!(target: "fieldpilot::bridge", system = self.cfg.target_system, "{text}");
                self.note(format!("{name}: NOT kill-safe: {why}"));
            }
            None if self.cfg.output == Output::Position && self.cfg.kill_safe && self.facts.real_autopilot() => {}
            None => {
                let why = if !self.facts.real_autopilot() {
                    "off on fieldpilot sim"
                } else if self.cfg.output != Output::Position {
                    "only with the position output (an attitude setpoint left behind flies on)"
                } else {
                    "off (FP_KILL_SAFE 0)"
                };
                self.note(format!("{name}: kill-safe speed bound {why}"));
            }
        }
        if let Some(r) = self.facts.limits.waypoint_radius_m.filter(|_| self.cfg.by_profile) {
            self.note(format!(
                "{name}: mission waypoints without an acceptance radius are reached at {r:.2} m, as the autopilot would"
            ));
        }
    }

    /// A line for the operator (and the log).
    pub(super) fn note(&mut self, text: String) {
        tracing::info!(target: "fieldpilot::bridge", system = self.cfg.target_system, "{text}");
        self.notices.push(text);
    }

    /// The lines for the operator made since the last call: what the bridge found the
    /// autopilot to be and the settings it chose for it.
    pub fn take_notes(&mut self) -> Vec<String> {
        self.notices.take()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn real_autopilots_get_the_position_output_and_the_sim_keeps_attitude() {
        let mut c = BridgeConfig::new(1);
        apply(&mut c, AutopilotKind::of(Profile::Px4, false));
        assert_eq!((c.output, c.accel_feed_forward), (Output::Position, true));
        apply(&mut c, AutopilotKind::of(Profile::ArduPilot, false));
        assert_eq!(c.output, Output::Position);
        apply(&mut c, AutopilotKind::of(Profile::Px4, true));
        assert_eq!((c.output, c.accel_feed_forward), (Output::Attitude, false));
        assert_eq!(AutopilotKind::of(Profile::ArduPilot, true), AutopilotKind::FieldpilotSim);
    }
}
