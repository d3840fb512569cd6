//! What the bridge learns of the autopilot it flies — its conventions ([`Profile`], from the
//! HEARTBEAT's `autopilot` field unless forced), its hover thrust, ArduCopter's GUID_OPTIONS,
//! whether it is `fieldpilot sim` (AUTOPILOT_VERSION) — asked for over the parameter and
//! command protocols until answered, and whether that lets the bridge command it: a reason
//! it may not ([`Blocker`]) is said once as a STATUSTEXT and a log line, never silently.

use super::config::{BridgeConfig, Output};
use super::kill_safe::{LossFacts, LossReaction};
use super::profile::{Commander, GUID_OPTIONS_THRUST, Profile};
use crate::wire::Msg;
use crate::wire::dialect::std_msgs as m;
use crate::wire::ids;

/// How often an unanswered question is asked again (s).
const ASK_AGAIN_S: f64 = 1.0;

/// Why the bridge may not command the autopilot yet, or at all.
#[derive(Debug, Clone, PartialEq)]
pub enum Blocker {
    /// No HEARTBEAT from the autopilot yet.
    NoAutopilot,
    /// The HEARTBEAT's `autopilot` is neither PX4 nor ArduPilot, and none was forced.
    UnknownAutopilot(m::MavAutopilot),
    /// Waiting for an answer (a parameter, AUTOPILOT_VERSION).
    Asking(&'static str),
    /// ArduCopter would read SET_ATTITUDE_TARGET's thrust as a climb rate.
    GuidOptions(u32),
    /// `--output actuators` on an autopilot that takes no FIELDPILOT_MOTOR_SETPOINT.
    NoActuators(Profile),
}

impl Blocker {
    /// What to tell the user.
    pub fn text(&self) -> String {
        match self {
            Self::NoAutopilot => "fieldpilot: no autopilot heartbeat yet".into(),
            Self::UnknownAutopilot(a) => {
                format!("fieldpilot: autopilot type {a:?} unknown: not commanding (--autopilot-type px4|ardupilot)")
            }
            Self::Asking(what) => format!("fieldpilot: asking the autopilot for {what}"),
            Self::GuidOptions(v) => format!(
                "fieldpilot: GUID_OPTIONS is {v}: ArduCopter reads attitude thrust as a climb rate; set bit 3 (add 8) to fly"
            ),
            Self::NoActuators(p) => format!(
                "fieldpilot: --output actuators needs fieldpilot sim (FIELDPILOT_MOTOR_SETPOINT); {} takes attitude",
                p.name()
            ),
        }
    }

    /// A blocker that will not go away by waiting.
    pub fn is_final(&self) -> bool {
        matches!(self, Self::UnknownAutopilot(_) | Self::GuidOptions(_) | Self::NoActuators(_))
    }
}

/// The autopilot as the bridge has learned it.
#[derive(Debug, Clone, Default)]
pub(super) struct Facts {
    /// Its conventions (forced, or from the HEARTBEAT).
    pub(super) profile: Option<Profile>,
    /// The HEARTBEAT's `autopilot` when it was none the bridge knows.
    pub(super) unknown: Option<m::MavAutopilot>,
    /// Hover thrust (0..1) from MPC_THR_HOVER / MOT_THST_HOVER.
    pub(super) hover_thrust: Option<f64>,
    /// ArduCopter's GUID_OPTIONS.
    pub(super) guid_options: Option<u32>,
    /// AUTOPILOT_VERSION says `fieldpilot sim` (flight_custom_version "fieldplt").
    pub(super) fieldpilot_sim: Option<bool>,
    /// ArduCopter's GUID_TIMEOUT (s), as last read.
    pub(super) guid_timeout_s: Option<f64>,
    /// What GUID_TIMEOUT was before the bridge shortened it (said once), to set back at the
    /// stop: found here, or told by an earlier bridge that left it changed ([`Facts::left_behind`]).
    pub(super) guid_timeout_was_s: Option<f64>,
    /// GUID_TIMEOUT is back at `guid_timeout_was_s` (the stop restored it).
    guid_timeout_restored: bool,
    /// The GUID_TIMEOUT change was said.
    pub(super) guid_timeout_said: bool,
    /// `guid_timeout_was_s` came from an earlier bridge's record, not from this one's change.
    pub(super) left_behind_by_earlier: bool,
    /// The GUID_TIMEOUT wanted (s; 0 = none), from the configuration at the last [`Facts::ask`].
    guid_timeout_want_s: f64,
    last_ask_s: Option<f64>,
    /// What the autopilot does when setpoints stop, and its waypoint radius.
    pub(super) limits: Limits,
}

/// What the autopilot flies by when left alone: its reaction to lost setpoints
/// (`kill_safe.rs`) and the radius at which it counts a waypoint reached (PX4 NAV_ACC_RAD,
/// ArduCopter WPNAV_RADIUS in cm).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Limits {
    pub(super) loss: LossFacts,
    pub(super) waypoint_radius_m: Option<f64>,
    /// AUTOPILOT_VERSION asked for this many times without an answer.
    pub(super) version_asks: u32,
    /// The settings by profile were chosen and said (`defaults.rs`).
    pub(super) chosen: bool,
    /// What the kill-safe bound and the missions fly by was said.
    pub(super) limits_said: bool,
}

/// AUTOPILOT_VERSION asked for this many times (once a second) without an answer: the
/// autopilot is taken not to be `fieldpilot sim` (which always answers), and said so.
const VERSION_ASKS: u32 = 5;

/// The waypoint radius parameter of `profile`, and its unit in metres.
fn waypoint_radius_param(profile: Profile) -> (&'static str, f64) {
    match profile {
        Profile::Px4 => ("NAV_ACC_RAD", 1.0),
        Profile::ArduPilot => ("WPNAV_RADIUS", 0.01),
    }
}

impl Facts {
    /// Facts with the profile forced (or not).
    pub(super) fn new(forced: Option<Profile>) -> Self {
        Self { profile: forced, ..Self::default() }
    }

    /// A HEARTBEAT's `autopilot` field: the profile, if not known already. True when it just
    /// became known.
    pub(super) fn on_heartbeat(&mut self, a: m::MavAutopilot) -> bool {
        if self.profile.is_some() {
            return false;
        }
        match Profile::of_autopilot(a) {
            Some(p) => {
                self.profile = Some(p);
                true
            }
            None => {
                self.unknown = Some(a);
                false
            }
        }
    }

    /// A PARAM_VALUE from the autopilot.
    pub(super) fn on_param(&mut self, v: &m::PARAM_VALUE_DATA) {
        let Some(p) = self.profile else { return };
        let name = v.param_id.to_str().unwrap_or("");
        let int =
            !matches!(v.param_type, m::MavParamType::MAV_PARAM_TYPE_REAL32 | m::MavParamType::MAV_PARAM_TYPE_REAL64);
        // PX4 sends integers bytewise (their bits in the float); ArduPilot as float values.
        let value = if int && p == Profile::Px4 {
            f64::from(v.param_value.to_bits().cast_signed())
        } else {
            f64::from(v.param_value)
        };
        if name == p.hover_param() && value.is_finite() && value > 0.05 && value < 0.95 {
            self.hover_thrust = Some(value);
        } else if name == "GUID_OPTIONS" && p == Profile::ArduPilot && value.is_finite() && value >= 0.0 {
            self.guid_options = Some(value as u32);
        } else if name == "GUID_TIMEOUT" && p == Profile::ArduPilot && value.is_finite() && value >= 0.0 {
            self.guid_timeout_s = Some(value);
            if value > self.guid_timeout_want_s + 1e-3 && self.guid_timeout_want_s > 0.0 {
                // Set it at the next ask, not a second later.
                self.last_ask_s = None;
            }
        } else if name == waypoint_radius_param(p).0 && value.is_finite() && value > 0.0 {
            self.limits.waypoint_radius_m = Some(value * waypoint_radius_param(p).1);
        } else {
            self.limits.loss.on_param(p, name, value);
        }
    }

    /// The autopilot is a real PX4 or ArduPilot (AUTOPILOT_VERSION answered, not `fieldpilot
    /// sim`, or never answered).
    pub(super) fn real_autopilot(&self) -> bool {
        self.fieldpilot_sim == Some(false)
    }

    /// The kill-safe bound is wanted with `cfg` and this autopilot (known to be real).
    pub(super) fn kill_safe_wanted(&self, cfg: &BridgeConfig) -> bool {
        cfg.kill_safe && cfg.output == Output::Position && self.profile.is_some()
    }

    /// The autopilot's reaction to lost setpoints once read (`None`: not wanted, or not
    /// known; `Some(Err)`: it does not brake, and why).
    pub(super) fn loss_reaction(&self, cfg: &BridgeConfig) -> Option<Result<LossReaction, String>> {
        let p = self.profile?;
        if !(self.kill_safe_wanted(cfg) && self.real_autopilot()) {
            return None;
        }
        self.limits.loss.reaction(p, self.guid_timeout_s)
    }

    /// The parameters the bridge changed, each with the value to set back (what it found).
    pub(super) fn changed(&self) -> Vec<(String, f32)> {
        match (self.guid_timeout_was_s, self.guid_timeout_s) {
            (Some(was), Some(now)) if !self.guid_timeout_restored && (was - now).abs() > 1e-3 => {
                vec![("GUID_TIMEOUT".into(), was as f32)]
            }
            _ => Vec::new(),
        }
    }

    /// `name` was set back (the stop confirmed it).
    pub(super) fn restored(&mut self, name: &str) {
        if name == "GUID_TIMEOUT" {
            self.guid_timeout_restored = true;
        }
    }

    /// An earlier bridge changed `name` from `original` and did not set it back (it was
    /// killed): the value to set back at this bridge's stop.
    pub(super) fn left_behind(&mut self, name: &str, original: f64) {
        if name == "GUID_TIMEOUT" {
            self.guid_timeout_was_s = Some(original);
            self.left_behind_by_earlier = true;
        }
    }

    /// AUTOPILOT_VERSION from the autopilot.
    pub(super) fn on_version(&mut self, v: &m::AUTOPILOT_VERSION_DATA) {
        self.fieldpilot_sim = Some(&v.flight_custom_version == b"fieldplt");
    }

    /// What is still unknown and needed by `cfg`, asked again every [`ASK_AGAIN_S`]; on
    /// ArduCopter, GUID_TIMEOUT set to `cfg.setpoint_timeout_s` when it is longer (0 = left
    /// alone): how long the last attitude setpoint stays in force when the bridge dies (issue
    /// #14: 3 s of a tilted setpoint, 1.3 m of altitude lost after a SIGKILL in ArduCopter
    /// SITL). AUTOPILOT_VERSION when the settings depend on whether this is `fieldpilot sim`;
    /// on a real autopilot, the parameters of its loss reaction (kill-safe) and its waypoint
    /// radius (the settings by profile).
    pub(super) fn ask(&mut self, c: &Commander, cfg: &BridgeConfig, now_s: f64, out: &mut Vec<Msg>) {
        let Some(p) = self.profile else { return };
        let (output, setpoint_timeout_s) = (cfg.output, cfg.setpoint_timeout_s);
        // ArduCopter holds an attitude target, and moves a position target on with its
        // velocity, for GUID_TIMEOUT after the last one (`mode_guided.cpp`
        // `angle_control_run`, `posvelaccel_control_run`).
        let held = matches!(output, Output::Attitude | Output::Position);
        self.guid_timeout_want_s = if held { setpoint_timeout_s } else { 0.0 };
        if self.last_ask_s.is_some_and(|t| now_s - t < ASK_AGAIN_S) {
            return;
        }
        let mut asked = false;
        if p == Profile::ArduPilot && setpoint_timeout_s > 0.0 && held {
            match self.guid_timeout_s {
                None => {
                    out.push(c.read_param("GUID_TIMEOUT"));
                    asked = true;
                }
                Some(t) if t > setpoint_timeout_s + 1e-3 => {
                    if self.guid_timeout_was_s.is_none() {
                        self.guid_timeout_was_s = Some(t);
                    }
                    out.push(c.set_param("GUID_TIMEOUT", setpoint_timeout_s as f32));
                    asked = true;
                }
                Some(_) => {}
            }
        }
        if self.hover_thrust.is_none() {
            out.push(c.read_param(p.hover_param()));
            asked = true;
        }
        if p == Profile::ArduPilot && self.guid_options.is_none() && output == Output::Attitude {
            out.push(c.read_param("GUID_OPTIONS"));
            asked = true;
        }
        let version_needed = output == Output::Actuators || cfg.by_profile || self.kill_safe_wanted(cfg);
        if self.fieldpilot_sim.is_none() && version_needed {
            if self.limits.version_asks >= VERSION_ASKS {
                // PX4 and ArduPilot answer it, and so does `fieldpilot sim`: an autopilot that
                // does not is not the sim.
                self.fieldpilot_sim = Some(false);
            } else {
                self.limits.version_asks += 1;
                out.push(c.request_message(ids::AUTOPILOT_VERSION));
                asked = true;
            }
        }
        if self.real_autopilot() {
            if self.kill_safe_wanted(cfg) {
                for name in self.limits.loss.missing(p) {
                    out.push(c.read_param(name));
                    asked = true;
                }
            }
            if cfg.by_profile && self.limits.waypoint_radius_m.is_none() {
                out.push(c.read_param(waypoint_radius_param(p).0));
                asked = true;
            }
        }
        if asked {
            self.last_ask_s = Some(now_s);
        }
    }

    /// GUID_TIMEOUT is wanted shorter and is not known to be yet.
    fn guid_timeout_short_of_wanted(&self) -> bool {
        self.guid_timeout_want_s > 0.0 && self.guid_timeout_s.is_none_or(|t| t > self.guid_timeout_want_s + 1e-3)
    }

    /// Why the bridge may not command with `cfg`, or `None` when it may.
    pub(super) fn blocker(&self, cfg: &BridgeConfig) -> Option<Blocker> {
        let Some(p) = self.profile else {
            return Some(self.unknown.map_or(Blocker::NoAutopilot, Blocker::UnknownAutopilot));
        };
        let unchosen = cfg.by_profile && !self.limits.chosen;
        if unchosen || (self.kill_safe_wanted(cfg) && self.fieldpilot_sim.is_none()) {
            return Some(Blocker::Asking("AUTOPILOT_VERSION"));
        }
        if self.kill_safe_wanted(cfg) && self.real_autopilot() {
            if let Some(&name) = self.limits.loss.missing(p).first() {
                return Some(Blocker::Asking(name));
            }
            if p == Profile::ArduPilot && self.guid_timeout_s.is_none() {
                return Some(Blocker::Asking("GUID_TIMEOUT"));
            }
        }
        if cfg.by_profile && self.real_autopilot() && self.limits.waypoint_radius_m.is_none() {
            return Some(Blocker::Asking(waypoint_radius_param(p).0));
        }
        match cfg.output {
            Output::Actuators => match self.fieldpilot_sim {
                None => Some(Blocker::Asking("AUTOPILOT_VERSION")),
                Some(false) => Some(Blocker::NoActuators(p)),
                Some(true) => None,
            },
            Output::Attitude if p == Profile::ArduPilot => match self.guid_options {
                None => Some(Blocker::Asking("GUID_OPTIONS")),
                Some(v) if v & GUID_OPTIONS_THRUST == 0 => Some(Blocker::GuidOptions(v)),
                // Not before a dead bridge's last setpoint is bounded as configured.
                Some(_) if self.guid_timeout_short_of_wanted() => Some(Blocker::Asking("GUID_TIMEOUT")),
                Some(_) => None,
            },
            Output::Position if p == Profile::ArduPilot && self.guid_timeout_short_of_wanted() => {
                Some(Blocker::Asking("GUID_TIMEOUT"))
            }
            Output::Attitude | Output::Position => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The configuration of the older tests: `output`, no kill-safe bound, nothing by profile.
    fn out(output: Output) -> BridgeConfig {
        BridgeConfig { output, kill_safe: false, ..BridgeConfig::new(1) }
    }

    fn param(name: &str, value: f32, ty: m::MavParamType) -> m::PARAM_VALUE_DATA {
        let mut id = [0u8; 16];
        id[..name.len()].copy_from_slice(name.as_bytes());
        m::PARAM_VALUE_DATA { param_value: value, param_count: 1, param_index: 0, param_id: id.into(), param_type: ty }
    }

    #[test]
    fn regress_14_ardupilot_thrust_semantics_are_checked_before_flying() {
        // Issue #14: with GUID_OPTIONS = 0 (the default) ArduCopter read the bridge's thrust
        // as a climb rate: bang-bang 0.22 / 0.67, ±0.35 m in altitude.
        let mut f = Facts::new(None);
        assert_eq!(f.blocker(&out(Output::Attitude)), Some(Blocker::NoAutopilot));
        assert!(f.on_heartbeat(m::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA));
        let c = Commander { target_system: 1, profile: Profile::ArduPilot };
        let mut sent = Vec::new();
        f.ask(&c, &BridgeConfig { setpoint_timeout_s: 0.0, ..out(Output::Attitude) }, 0.0, &mut sent);
        assert_eq!(sent.len(), 2, "MOT_THST_HOVER and GUID_OPTIONS");
        assert_eq!(f.blocker(&out(Output::Attitude)), Some(Blocker::Asking("GUID_OPTIONS")));
        f.on_param(&param("GUID_OPTIONS", 0.0, m::MavParamType::MAV_PARAM_TYPE_INT32));
        let b = f.blocker(&out(Output::Attitude)).unwrap();
        assert!(b.is_final() && b.text().contains("add 8"), "{}", b.text());
        f.on_param(&param("GUID_OPTIONS", 8.0, m::MavParamType::MAV_PARAM_TYPE_INT32));
        f.on_param(&param("MOT_THST_HOVER", 0.39, m::MavParamType::MAV_PARAM_TYPE_REAL32));
        assert_eq!(f.blocker(&out(Output::Attitude)), None);
        assert!((f.hover_thrust.unwrap() - 0.39).abs() < 1e-6);
        // --output actuators: only on fieldpilot sim.
        assert_eq!(f.blocker(&out(Output::Actuators)), Some(Blocker::Asking("AUTOPILOT_VERSION")));
        f.fieldpilot_sim = Some(false);
        assert_eq!(f.blocker(&out(Output::Actuators)), Some(Blocker::NoActuators(Profile::ArduPilot)));
        // PX4 sends integers bytewise.
        let mut p = Facts::new(Some(Profile::Px4));
        p.on_param(&param("MPC_THR_HOVER", 0.5, m::MavParamType::MAV_PARAM_TYPE_REAL32));
        assert_eq!(p.hover_thrust, Some(0.5));
        let mut u = Facts::new(None);
        assert!(!u.on_heartbeat(m::MavAutopilot::MAV_AUTOPILOT_GENERIC));
        assert!(u.blocker(&out(Output::Attitude)).unwrap().is_final());
    }

    #[test]
    fn position_output_on_ardupilot_needs_no_guid_options_but_a_short_guid_timeout() {
        let mut f = Facts::new(Some(Profile::ArduPilot));
        let c = Commander { target_system: 1, profile: Profile::ArduPilot };
        let mut sent = Vec::new();
        f.ask(&c, &out(Output::Position), 0.0, &mut sent);
        let asked: Vec<String> = sent
            .iter()
            .filter_map(|m| match m {
                Msg::Std(m::MavMessage::PARAM_REQUEST_READ(r)) => r.param_id.to_str().ok().map(str::to_owned),
                _ => None,
            })
            .collect();
        assert_eq!(asked, ["GUID_TIMEOUT", "MOT_THST_HOVER"], "GUID_OPTIONS is not asked");
        assert_eq!(f.blocker(&out(Output::Position)), Some(Blocker::Asking("GUID_TIMEOUT")));
        f.on_param(&param("GUID_TIMEOUT", 0.5, m::MavParamType::MAV_PARAM_TYPE_REAL32));
        assert_eq!(f.blocker(&out(Output::Position)), None);
        assert_eq!(Facts::new(Some(Profile::Px4)).blocker(&out(Output::Position)), None);
    }

    fn reads(sent: &[Msg]) -> Vec<String> {
        sent.iter()
            .filter_map(|m| match m {
                Msg::Std(m::MavMessage::PARAM_REQUEST_READ(r)) => r.param_id.to_str().ok().map(str::to_owned),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn the_kill_safe_bound_waits_for_the_autopilots_loss_reaction_and_never_asks_the_sim() {
        // GIVEN the position output with the bound on (the default) on PX4
        let cfg = BridgeConfig { output: Output::Position, ..BridgeConfig::new(1) };
        let c = Commander { target_system: 1, profile: Profile::Px4 };
        let mut f = Facts::new(Some(Profile::Px4));
        let mut sent = Vec::new();
        f.ask(&c, &cfg, 0.0, &mut sent);
        // THEN it asks what the autopilot is first, and waits for it
        assert!(sent.iter().any(|m| matches!(m, Msg::Std(m::MavMessage::COMMAND_LONG(c)) if c.param1 == 148.0)));
        assert_eq!(f.blocker(&cfg), Some(Blocker::Asking("AUTOPILOT_VERSION")));
        // WHEN it is fieldpilot sim THEN nothing more is asked and the bridge flies
        let mut sim = f.clone();
        sim.fieldpilot_sim = Some(true);
        sent.clear();
        sim.ask(&c, &cfg, 2.0, &mut sent);
        assert!(reads(&sent).iter().all(|n| n == "MPC_THR_HOVER"), "{:?}", reads(&sent));
        assert_eq!(sim.blocker(&cfg), None);
        assert_eq!(sim.loss_reaction(&cfg), None, "no bound on the sim");
        // WHEN it is a real PX4 THEN COM_OF_LOSS_T, COM_OBL_RC_ACT, MPC_ACC_HOR are read first
        f.fieldpilot_sim = Some(false);
        sent.clear();
        f.ask(&c, &cfg, 2.0, &mut sent);
        assert_eq!(reads(&sent), ["MPC_THR_HOVER", "COM_OF_LOSS_T", "COM_OBL_RC_ACT", "MPC_ACC_HOR"]);
        assert_eq!(f.blocker(&cfg), Some(Blocker::Asking("COM_OF_LOSS_T")));
        f.limits.loss.on_param(Profile::Px4, "COM_OF_LOSS_T", 1.0);
        f.limits.loss.on_param(Profile::Px4, "COM_OBL_RC_ACT", 5.0);
        f.limits.loss.on_param(Profile::Px4, "MPC_ACC_HOR", 3.0);
        assert_eq!(f.blocker(&cfg), None);
        assert!(matches!(f.loss_reaction(&cfg), Some(Ok(r)) if r.delay_s == 1.0 && r.accel_mps2 == 3.0));
        // An autopilot that never answers AUTOPILOT_VERSION is not the sim (after 5 asks).
        let mut quiet = Facts::new(Some(Profile::ArduPilot));
        for k in 0..6 {
            quiet.ask(&c, &cfg, f64::from(k) * 1.5, &mut sent);
        }
        assert_eq!(quiet.fieldpilot_sim, Some(false));
    }
}
