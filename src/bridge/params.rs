//! The bridge's parameters: one descriptor table ([`PARAMS`]) from which the MAVLink
//! parameter microservice (on the bridge's own component), the TOML file (`fieldpilot bridge
//! --config FILE`), `--param NAME=VALUE` and `fieldpilot bridge --list-params` are all
//! derived, as PX4 derives its parameters from `*_params.yaml`. Every change goes through
//! [`BridgeConfig::validate`]; a refused value keeps the old one.

use super::config::{BridgeConfig, ObstacleSource, Output};
use super::profile::Profile;
use crate::control::apf::{ApfVariant, TargetVelocityMethod};
use crate::control::shaping::ShapingParams;
use crate::wire::Msg;
use crate::wire::dialect::std_msgs as m;
use crate::wire::messages::statustext;

/// How a parameter's value is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A real number (MAV_PARAM_TYPE_REAL32).
    Real,
    /// One of the named choices, numbered from `first` (MAV_PARAM_TYPE_INT32, bytewise).
    Choice {
        /// The TOML spellings.
        names: &'static [&'static str],
        /// The number of the first choice.
        first: u8,
    },
    /// Off (0) or on (1) (MAV_PARAM_TYPE_INT32, bytewise; a TOML boolean).
    Bool,
    /// An integer in `min..=max` (MAV_PARAM_TYPE_INT32, bytewise).
    Int {
        /// Smallest value.
        min: u8,
        /// Largest value.
        max: u8,
    },
}

/// One parameter.
#[derive(Debug, Clone, Copy)]
pub struct Param {
    /// MAVLink name (≤ 16 characters).
    pub name: &'static str,
    /// TOML table and key.
    pub toml: (&'static str, &'static str),
    /// Value kind.
    pub kind: Kind,
    /// Unit of the value ("" for none).
    pub unit: &'static str,
    /// What it does, its typical value and why.
    pub help: &'static str,
    /// Reads it.
    pub get: fn(&BridgeConfig) -> f64,
    /// Writes it (the caller validates the whole configuration after).
    pub set: fn(&mut BridgeConfig, f64),
}

impl Param {
    /// True for the parameters sent as MAV_PARAM_TYPE_INT32.
    pub fn is_int(&self) -> bool {
        !matches!(self.kind, Kind::Real)
    }

    /// Checks that `v` is a value of this kind.
    fn check(&self, v: f64) -> Result<(), String> {
        let range = match self.kind {
            Kind::Real => {
                return if v.is_finite() { Ok(()) } else { Err(format!("{} must be finite (got {v})", self.name)) };
            }
            Kind::Choice { names, first } => (f64::from(first), f64::from(first) + names.len() as f64 - 1.0),
            Kind::Bool => (0.0, 1.0),
            Kind::Int { min, max } => (f64::from(min), f64::from(max)),
        };
        if v.fract() == 0.0 && v >= range.0 && v <= range.1 {
            Ok(())
        } else {
            Err(format!("{} must be an integer {}..{} (got {v})", self.name, range.0, range.1))
        }
    }
}

const OUTPUTS: &[&str] = &["attitude", "actuators", "position", "auto"];
const SENSORS: &[&str] = &["closest", "scan"];
const AUTOPILOTS: &[&str] = &["auto", "px4", "ardupilot"];

/// A real-valued parameter that is one field of the configuration.
macro_rules! real {
    ($name:literal, $toml:expr, $unit:literal, $($field:ident).+, $help:literal) => {
        Param {
            name: $name,
            toml: $toml,
            kind: Kind::Real,
            unit: $unit,
            help: $help,
            get: |c| c.$($field).+,
            set: |c, v| c.$($field).+ = v,
        }
    };
}

/// A knob of the planning layer: read as its default while the planner is off (FP_PLAN 0),
/// where a value set is not kept; turn the planner on first.
macro_rules! plan {
    ($name:literal, $key:literal, $unit:literal, $($field:ident).+, $help:literal) => {
        Param {
            name: $name,
            toml: ("plan", $key),
            kind: Kind::Real,
            unit: $unit,
            help: $help,
            get: |c| c.plan.unwrap_or_default().$($field).+,
            set: |c, v| {
                if let Some(p) = c.plan.as_mut() {
                    p.$($field).+ = v;
                }
            },
        }
    };
}

/// Every bridge parameter, in PARAM_VALUE index order.
#[rustfmt::skip]
pub const PARAMS: &[Param] = &[
    real!("FP_LAMBDA", ("apf", "lambda"), "m^3", apf.lambda, "lambda of Eq. (23), the repulsion's scale; the paper's 0.18"),
    real!("FP_SENSE_RANGE", ("apf", "sensing_range_m"), "m", apf.sensing_range_m, "sensing range d of Eq. (23): farther obstacles do not repel; the paper's 2"),
    real!("FP_CLIP", ("apf", "clip_m"), "m", apf.clip_m, "clipping bound d_c of the radial error, Eq. (19)/(21); the paper's 0.5"),
    real!("FP_V_BAR", ("apf", "v_bar_mps"), "m/s", apf.v_bar_mps, "v-bar, the test-time velocity bound of Eq. (18); the paper's 2"),
    real!("FP_V_TILDE", ("apf", "v_tilde_mps"), "m/s", apf.v_tilde_mps, "v-tilde of Eq. (18), the networks' natural velocity; the paper's 1.5"),
    Param { name: "FP_VARIANT", toml: ("apf", "variant"), kind: Kind::Choice { names: &["1", "2", "3", "fieldpilot"], first: 1 }, unit: "", help: "the controller: the paper's 1 full, 2 no radial cancellation, 3 no velocity terms; 4 fieldpilot's method, the default (1 with the force shaped against stalls and rebounds)", get: |c| match c.apf.variant { _ if c.shaping.is_some() => 4.0, ApfVariant::Full => 1.0, ApfVariant::NoRadialCancellation => 2.0, ApfVariant::NoVelocity => 3.0, }, set: |c, v| { c.apf.variant = match v as u8 { 2 => ApfVariant::NoRadialCancellation, 3 => ApfVariant::NoVelocity, _ => ApfVariant::Full, }; c.shaping = (v as u8 == 4).then(|| ShapingParams { stall_time_s: c.stall_t_s, ..c.shaping.unwrap_or_default() }) }, },
    Param { name: "FP_STALL_T", toml: ("bridge", "stall_t_s"), kind: Kind::Real, unit: "s", help: "no progress towards the goal for this long is a stall: said, and fieldpilot's method escapes to the freer side; 0 = not watched; 2", get: |c| c.stall_t_s, set: |c, v| { c.stall_t_s = v; if let Some(fp) = c.shaping.as_mut() { fp.stall_time_s = v } } },
    real!("FP_STALL_HOLD_T", ("bridge", "stall_hold_t_s"), "s", stall_hold_t_s, "a stall this long hands the vehicle back in Hold and says why; 0 = never; 60"),
    Param { name: "FP_HESSIAN", toml: ("apf", "hessian"), kind: Kind::Bool, unit: "", help: "target velocity (Eq. 22) by the analytic Hessian instead of the time difference; use with the scan", get: |c| f64::from(u8::from(c.apf.target_velocity == TargetVelocityMethod::Hessian)), set: |c, v| { c.apf.target_velocity = if v >= 0.5 { TargetVelocityMethod::Hessian } else { TargetVelocityMethod::TimeDifference } }, },
    real!("FP_VORTEX", ("apf", "vortex_gain"), "", apf.vortex_gain, "beyond the paper: vortex gain, each push-back also turned 90 deg; 0 = off"),
    real!("FP_GNRON_RAD", ("apf", "gnron_radius_m"), "m", apf.gnron_radius_m, "beyond the paper: damp the repulsion within this distance of the goal; 0 = off"),
    Param { name: "FP_OUTPUT", toml: ("bridge", "output"), kind: Kind::Choice { names: OUTPUTS, first: 0 }, unit: "", help: "what is sent: 0 attitude (SET_ATTITUDE_TARGET), 1 actuators (FIELDPILOT_MOTOR_SETPOINT), 2 position (SET_POSITION_TARGET_LOCAL_NED: the autopilot tracks a CF2X model the cascade flies), 3 auto (by the autopilot found: position on PX4 and ArduPilot, attitude on fieldpilot sim)", get: |c| if c.by_profile { 3.0 } else { match c.output { Output::Attitude => 0.0, Output::Actuators => 1.0, Output::Position => 2.0 } }, set: |c, v| { let k = v.round() as u8; c.by_profile = k == 3; if k != 3 { c.output = match k { 1 => Output::Actuators, 2 => Output::Position, _ => Output::Attitude } } }, },
    Param { name: "FP_PLAN", toml: ("bridge", "plan"), kind: Kind::Bool, unit: "", help: "the planning layer above the method (issue #29): a local map of what proximity showed, and a detour over it when the field stalls; off by default for now", get: |c| f64::from(u8::from(c.plan.is_some())), set: |c, v| c.plan = (v >= 0.5).then(crate::control::planner::PlanParams::default), },
    Param { name: "FP_KILL_SAFE", toml: ("bridge", "kill_safe"), kind: Kind::Bool, unit: "", help: "position output on PX4 and ArduPilot: bound the speed so that the autopilot's own reaction to lost setpoints (read from it) stops short of what is seen ahead; never on fieldpilot sim", get: |c| f64::from(u8::from(c.kill_safe)), set: |c, v| c.kill_safe = v >= 0.5, },
    real!("FP_KILL_MARGIN", ("bridge", "kill_margin_m"), "m", kill_margin_m, "the room the kill-safe bound keeps beyond the loss reaction's travel; 0.2"),
    Param { name: "FP_ACCEL_FF", toml: ("bridge", "accel_feed_forward"), kind: Kind::Bool, unit: "", help: "position output: send the model's acceleration as feed-forward (PX4, ArduCopter; fieldpilot sim refuses it); by profile with FP_OUTPUT 3", get: |c| f64::from(u8::from(c.accel_feed_forward)), set: |c, v| c.accel_feed_forward = v >= 0.5, },
    Param { name: "FP_REF_RESYNC", toml: ("bridge", "reference_resync_m"), kind: Kind::Real, unit: "m", help: "output position: the model the cascade flies starts again from the vehicle when they are this far apart", get: |c| c.reference_resync_m, set: |c, v| c.reference_resync_m = v, },
    Param { name: "FP_REF_TRIM_T", toml: ("bridge", "reference_trim_s"), kind: Kind::Real, unit: "s", help: "output position: time constant of the trim that takes out a steady offset between the model and the vehicle holding it; 0 = off", get: |c| c.reference_trim_s, set: |c, v| c.reference_trim_s = v, },
    real!("FP_STALE_S", ("bridge", "stale_s"), "s", stale_s, "state or proximity older than this is stale and the vehicle is told to Hold; 0.5 = PX4's and ArduPilot's proximity timeout"),
    real!("FP_HB_TIMEOUT", ("bridge", "heartbeat_timeout_s"), "s", heartbeat_timeout_s, "no autopilot heartbeat for this long: stop commanding; 3 = MAVSDK's"),
    real!("FP_MAX_TILT", ("bridge", "max_tilt_rad"), "rad", max_tilt_rad, "largest commanded tilt; 0.6"),
    real!("FP_REACH_RAD", ("bridge", "reach_radius_m"), "m", reach_radius_m, "distance that counts as reaching the goal; the paper's 0.1"),
    real!("FP_STATUS_HZ", ("bridge", "status_hz"), "Hz", status_hz, "FIELDPILOT_APF_STATUS rate; 4"),
    real!("FP_OBS_HOLD", ("bridge", "obstacle_hold_s"), "s", obstacle_hold_s, "a closest-point reading stays in use this long without a newer one (autopilot time); 0.1 = 5 ticks at 50 Hz"),
    Param { name: "FP_SENSOR", toml: ("bridge", "sensor"), kind: Kind::Choice { names: SENSORS, first: 0 }, unit: "", help: "where obstacles come from: 0 closest (OBSTACLE_DISTANCE_3D), 1 scan (OBSTACLE_DISTANCE, clustered)", get: |c| f64::from(u8::from(c.obstacles == ObstacleSource::Scan)), set: |c, v| c.obstacles = if v >= 0.5 { ObstacleSource::Scan } else { ObstacleSource::Closest3d }, },
    Param { name: "FP_AUTOPILOT", toml: ("bridge", "autopilot"), kind: Kind::Choice { names: AUTOPILOTS, first: 0 }, unit: "", help: "the autopilot's conventions: 0 auto (HEARTBEAT.autopilot), 1 PX4, 2 ArduPilot", get: |c| match c.autopilot { None => 0.0, Some(Profile::Px4) => 1.0, Some(Profile::ArduPilot) => 2.0 }, set: |c, v| c.autopilot = match v as u8 { 1 => Some(Profile::Px4), 2 => Some(Profile::ArduPilot), _ => None }, },
    Param { name: "FP_PRX_COMP", toml: ("bridge", "proximity_component"), kind: Kind::Int { min: 0, max: 255 }, unit: "", help: "component of the vehicle's system whose OBSTACLE_DISTANCE(_3D) is read; 0 = any (the autopilot or a sensor companion)", get: |c| f64::from(c.proximity_component), set: |c, v| c.proximity_component = v as u8, },
    Param { name: "FP_PRX_NONE_OK", toml: ("bridge", "no_proximity_ok"), kind: Kind::Bool, unit: "", help: "fly with no proximity data at all (nothing is avoided); off: a goal waits for proximity and says so", get: |c| f64::from(u8::from(c.no_proximity_ok)), set: |c, v| c.no_proximity_ok = v >= 0.5, },
    real!("FP_TILT_RATE", ("bridge", "tilt_rate_radps"), "rad/s", tilt_rate_radps, "fastest change of the commanded attitude, so setpoints do not chatter at the control rate; 0 = unbounded, -1 = the autopilot's default (ArduPilot: 2.5, PX4: unbounded)"),
    real!("FP_AP_SP_TIMEOUT", ("bridge", "setpoint_timeout_s"), "s", setpoint_timeout_s, "ArduCopter's GUID_TIMEOUT is set to this when longer, so a dead bridge's last setpoint holds no longer; 0 = leave it; 0.5"),
    real!("FP_STOP_TIMEOUT", ("bridge", "stop_timeout_s"), "s", stop_timeout_s, "the clean stop repeats its Hold / BRAKE until acknowledged and seen for at most this long, then the parameters it set back as long again; 1.5"),
    Param { name: "FP_TAKE_OVER", toml: ("bridge", "take_over_missions"), kind: Kind::Bool, unit: "", help: "also take over (download and fly with avoidance) when the autopilot enters its mission mode", get: |c| f64::from(u8::from(c.take_over_missions)), set: |c, v| c.take_over_missions = v >= 0.5, },
    Param { name: "FP_CRUISE", toml: ("bridge", "cruise_clip_m"), kind: Kind::Real, unit: "m", help: "fieldpilot's method, rule 7: where the lane to the target is free, the radial error clips at up to this instead of d_c, so the vehicle flies faster; 0 = off", get: |c| c.shaping.map_or(0.0, |s| s.cruise_clip_m), set: |c, v| { if let Some(fp) = c.shaping.as_mut() { fp.cruise_clip_m = v } } },
    Param { name: "FP_PREDICT", toml: ("bridge", "predict"), kind: Kind::Bool, unit: "", help: "fieldpilot's method, rule 8: fly the estimate forward by FP_EST_DELAY through the vehicle's model with the commands sent since", get: |c| f64::from(u8::from(c.shaping.is_some_and(|s| s.predict))), set: |c, v| { if let Some(fp) = c.shaping.as_mut() { fp.predict = v >= 0.5 } } },
    Param { name: "FP_EST_DELAY", toml: ("bridge", "estimate_delay_s"), kind: Kind::Real, unit: "s", help: "how late the vehicle's estimate (ODOMETRY) reaches the bridge, for rule 8; 0 = on time", get: |c| c.estimate_delay_s, set: |c, v| c.estimate_delay_s = v },
    Param { name: "FP_OBSERVE", toml: ("bridge", "observe_s"), kind: Kind::Real, unit: "s", help: "fieldpilot's method, rule 9: time constant of the disturbance observer the cascade's force leans against (wind); 0 = off", get: |c| c.shaping.map_or(0.0, |s| s.observe_s), set: |c, v| { if let Some(fp) = c.shaping.as_mut() { fp.observe_s = v } } },
    plan!("FP_PLAN_STALL", "stall_s", "s", stall_s, "with FP_PLAN 1: the field has stalled when the goal is no 0.25 m nearer for this long, and a detour is searched; 4"),
    plan!("FP_PLAN_INFLATE", "inflate_m", "m", inflate_m, "with FP_PLAN 1: the clearance a detour keeps from what the map holds, beyond 2 sigma of the estimate; 0.3"),
    plan!("FP_PLAN_CELL", "cell_m", "m", cell_m, "with FP_PLAN 1: the detour search's cell edge; 0.2"),
    plan!("FP_PLAN_AHEAD", "lookahead_m", "m", lookahead_m, "with FP_PLAN 1: how far along the detour the subgoal may be; 1.5"),
    plan!("FP_PLAN_FLAT", "flat_half_m", "m", map.flat_half_m, "with FP_PLAN 1: a flat reading (a wall, a scan cluster) is mapped as a segment this far either side; 0.5"),
];

/// The parameter called `name`.
pub fn find(name: &str) -> Option<(usize, &'static Param)> {
    PARAMS.iter().enumerate().find(|(_, p)| p.name == name)
}

/// Current value of `name`.
pub fn get(c: &BridgeConfig, name: &str) -> Option<f64> {
    find(name).map(|(_, p)| (p.get)(c))
}

/// `c` with `name` set to `value`, checked.
///
/// # Errors
/// Why the value is refused (unknown name, not a value of the parameter's kind, or what
/// validation says).
pub fn set(c: &BridgeConfig, name: &str, value: f64) -> Result<BridgeConfig, String> {
    let (_, p) = find(name).ok_or_else(|| format!("no parameter {name}"))?;
    p.check(value)?;
    let mut n = c.clone();
    (p.set)(&mut n, value);
    n.validate().map_err(|e| e.0)?;
    Ok(n)
}

/// `c` with `NAME=VALUE` applied (the `--param` option).
///
/// # Errors
/// A malformed assignment, or what [`set`] says.
pub fn assign(c: &BridgeConfig, assignment: &str) -> Result<BridgeConfig, String> {
    let (name, value) = assignment.split_once('=').ok_or_else(|| format!("{assignment}: expected NAME=VALUE"))?;
    let (_, p) = find(name.trim()).ok_or_else(|| format!("no parameter {}", name.trim()))?;
    let value = value.trim();
    let v = match p.kind {
        Kind::Choice { names, first } if names.contains(&value) => {
            f64::from(first) + names.iter().position(|n| *n == value).unwrap_or(0) as f64
        }
        Kind::Bool if value == "true" || value == "false" => f64::from(u8::from(value == "true")),
        _ => value.parse::<f64>().map_err(|_| format!("{name}: {value} is not a value"))?,
    };
    set(c, p.name, v)
}

/// The value a PARAM_SET carries for `p`: integers bytewise (PX4 and MAVSDK), or a plain float
/// that is already a small integer (a C-cast sender).
pub fn from_wire(p: &Param, v: f32) -> f64 {
    if p.is_int() && !(v.is_finite() && v.abs() >= 1e-30) { f64::from(v.to_bits().cast_signed()) } else { f64::from(v) }
}

/// PARAM_VALUE of parameter `i`.
pub fn value_message(c: &BridgeConfig, i: usize) -> Msg {
    let p = &PARAMS[i];
    let v = (p.get)(c);
    let id = crate::wire::messages::param_id(p.name);
    let (value, ty) = if p.is_int() {
        (f32::from_bits((v as i32).cast_unsigned()), m::MavParamType::MAV_PARAM_TYPE_INT32)
    } else {
        (v as f32, m::MavParamType::MAV_PARAM_TYPE_REAL32)
    };
    Msg::Std(m::MavMessage::PARAM_VALUE(m::PARAM_VALUE_DATA {
        param_value: value,
        param_count: PARAMS.len() as u16,
        param_index: i as u16,
        param_id: id.into(),
        param_type: ty,
    }))
}

/// The parameter microservice on the bridge's component: PARAM_REQUEST_LIST,
/// PARAM_REQUEST_READ and PARAM_SET answered into `out`. A set that `accept` (the whole new
/// configuration, e.g. the controller built from it) takes is returned to be applied; one it
/// refuses is said in a STATUSTEXT, and the value in force is sent either way.
pub fn service(
    c: &BridgeConfig,
    msg: &Msg,
    accept: impl Fn(&BridgeConfig) -> Result<(), String>,
    out: &mut Vec<Msg>,
) -> Option<BridgeConfig> {
    match msg {
        Msg::Std(m::MavMessage::PARAM_REQUEST_LIST(_)) => {
            out.extend((0..PARAMS.len()).map(|i| value_message(c, i)));
            None
        }
        Msg::Std(m::MavMessage::PARAM_REQUEST_READ(r)) => {
            let i = if r.param_index >= 0 {
                Some(r.param_index as usize).filter(|i| *i < PARAMS.len())
            } else {
                r.param_id.to_str().ok().and_then(|n| find(n).map(|(i, _)| i))
            };
            if let Some(i) = i {
                out.push(value_message(c, i));
            }
            None
        }
        Msg::Std(m::MavMessage::PARAM_SET(s)) => {
            let name = s.param_id.to_str().unwrap_or("").to_string();
            let Some((i, p)) = find(&name) else {
                out.extend(statustext(
                    m::MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("fieldpilot: no parameter {name}"),
                ));
                return None;
            };
            match set(c, p.name, from_wire(p, s.param_value)).and_then(|n| accept(&n).map(|()| n)) {
                Ok(n) => {
                    out.push(value_message(&n, i));
                    Some(n)
                }
                Err(e) => {
                    // STATUSTEXT holds 50 characters: the name and the reason, nothing else.
                    out.extend(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, &format!("{name}: {e}")));
                    out.push(value_message(c, i));
                    None
                }
            }
        }
        _ => None,
    }
}

/// `base` with a TOML file's settings applied, checked: `[apf]` and `[bridge]` tables whose
/// keys are the parameters' TOML names; unknown tables or keys are refused.
///
/// # Errors
/// Parse errors, unknown keys, values of the wrong kind, and validation errors.
pub fn from_toml(base: &BridgeConfig, text: &str) -> Result<BridgeConfig, String> {
    let doc: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
    let mut c = base.clone();
    for (section, table) in &doc {
        let table = table.as_table().ok_or_else(|| format!("{section}: expected a table ([apf] or [bridge])"))?;
        for (key, value) in table {
            let p = PARAMS
                .iter()
                .find(|p| p.toml == (section.as_str(), key.as_str()))
                .ok_or_else(|| format!("unknown key {section}.{key}"))?;
            let v = match (p.kind, value) {
                (Kind::Real, toml::Value::Float(x)) => *x,
                (Kind::Real | Kind::Choice { .. } | Kind::Int { .. }, toml::Value::Integer(x)) => *x as f64,
                (Kind::Bool, toml::Value::Boolean(b)) => f64::from(u8::from(*b)),
                (Kind::Choice { names, first }, toml::Value::String(s)) => {
                    let k = names.iter().position(|n| n == s).ok_or_else(|| {
                        format!(
                            "{section}.{key} = {s:?}: expected one of {}",
                            names.iter().map(|n| format!("{n:?}")).collect::<Vec<_>>().join(", ")
                        )
                    })?;
                    f64::from(first) + k as f64
                }
                _ => return Err(format!("{section}.{key}: {} is not a value of this key", value)),
            };
            p.check(v)?;
            (p.set)(&mut c, v);
        }
    }
    c.validate().map_err(|e| e.to_string())?;
    Ok(c)
}

/// The table as text (`fieldpilot bridge --list-params`): name, TOML key, value in `c`,
/// unit, help.
pub fn describe(c: &BridgeConfig) -> String {
    let mut s = format!("{:<15} {:<27} {:>9} {:<5} {}\n", "name", "toml key", "value", "unit", "meaning");
    for p in PARAMS {
        let v = (p.get)(c);
        let value = match p.kind {
            Kind::Choice { names, first } => {
                names.get((v as usize).wrapping_sub(usize::from(first))).map_or(v.to_string(), |n| (*n).to_string())
            }
            Kind::Bool => (v >= 0.5).to_string(),
            Kind::Real | Kind::Int { .. } => format!("{v}"),
        };
        s.push_str(&format!(
            "{:<15} {:<27} {:>9} {:<5} {}\n",
            p.name,
            format!("{}.{}", p.toml.0, p.toml.1),
            value,
            p.unit,
            p.help
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_parameter_round_trips_and_bad_values_are_refused_with_a_reason() {
        let c = BridgeConfig::new(1);
        for p in PARAMS {
            assert!(p.name.len() <= 16);
            let v = get(&c, p.name).unwrap();
            assert_eq!(get(&set(&c, p.name, v).unwrap(), p.name), Some(v), "{}", p.name);
        }
        assert_eq!(get(&set(&c, "FP_CLIP", 0.7).unwrap(), "FP_CLIP"), Some(0.7));
        assert!(set(&c, "FP_LAMBDA", -1.0).unwrap_err().contains("lambda"));
        // fieldpilot's method is 4 (the default); the paper's 1..3 switch its shaping off.
        assert_eq!(get(&c, "FP_VARIANT"), Some(4.0));
        assert!(c.shaping.is_some());
        let paper = set(&c, "FP_VARIANT", 1.0).unwrap();
        assert!(paper.shaping.is_none());
        let ours = set(&paper, "FP_VARIANT", 4.0).unwrap();
        assert!(ours.shaping.is_some());
        let paper = set(&ours, "FP_VARIANT", 1.0).unwrap();
        assert!(paper.shaping.is_none());
        let back = set(&set(&paper, "FP_STALL_T", 3.0).unwrap(), "FP_VARIANT", 4.0).unwrap();
        assert_eq!(back.shaping.map(|f| f.stall_time_s), Some(3.0), "FP_STALL_T kept for the method");
        assert!(set(&c, "FP_VARIANT", 5.0).is_err());
        let planned = set(&c, "FP_PLAN", 1.0).unwrap();
        assert!(planned.plan.is_some() && planned.avoid().plan.is_some(), "FP_PLAN 1 flies the planner");
        assert!(set(&planned, "FP_PLAN", 0.0).unwrap().plan.is_none());
        // The planner's knobs: taken with the planner on, read as defaults and not kept off;
        // a value the planner refuses is refused.
        let stall = set(&planned, "FP_PLAN_STALL", 2.5).unwrap();
        assert_eq!((stall.plan.map(|p| p.stall_s), get(&stall, "FP_PLAN_STALL")), (Some(2.5), Some(2.5)));
        assert_eq!(set(&planned, "FP_PLAN_FLAT", 0.8).unwrap().plan.map(|p| p.map.flat_half_m), Some(0.8));
        let off = set(&c, "FP_PLAN_STALL", 2.5).unwrap();
        assert_eq!((off.plan, get(&off, "FP_PLAN_STALL")), (None, Some(4.0)));
        assert!(set(&planned, "FP_PLAN_CELL", -0.2).is_err());
        assert!(set(&c, "FP_STALL_T", -1.0).is_err());
        assert!(set(&c, "FP_MAX_TILT", 2.0).unwrap_err().contains("max_tilt"));
        assert!(set(&c, "FP_STALE_S", f64::NAN).is_err());
        assert!(set(&c, "NOPE", 1.0).is_err());
        let names: std::collections::BTreeSet<_> = PARAMS.iter().map(|p| p.name).collect();
        assert_eq!(names.len(), PARAMS.len(), "names are unique");
    }

    #[test]
    fn toml_files_set_what_they_name_and_refuse_unknown_keys() {
        let c =
            from_toml(&BridgeConfig::new(1), "[apf]\nclip_m = 0.7\nhessian = true\n[bridge]\noutput = \"actuators\"\n")
                .unwrap();
        assert_eq!(c.apf.clip_m, 0.7);
        assert_eq!(c.apf.target_velocity, TargetVelocityMethod::Hessian);
        assert_eq!(c.output, Output::Actuators);
        assert!(from_toml(&BridgeConfig::new(1), "[apf]\nclipp = 0.7\n").unwrap_err().contains("clipp"));
        assert!(from_toml(&BridgeConfig::new(1), "[apf]\nclip_m = -1\n").is_err());
        assert!(from_toml(&BridgeConfig::new(1), "[bridge]\noutput = \"motors\"\n").is_err());
        assert!(from_toml(&BridgeConfig::new(1), "[apf]\nvariant = 2\n[bridge]\nsensor = \"scan\"\n").is_ok());
    }

    #[test]
    fn assignments_take_numbers_and_the_toml_spellings() {
        let c = BridgeConfig::new(1);
        assert_eq!(assign(&c, "FP_OUTPUT=actuators").unwrap().output, Output::Actuators);
        assert_eq!(assign(&c, "FP_CLIP = 0.6").unwrap().apf.clip_m, 0.6);
        assert!(assign(&c, "FP_TAKE_OVER=true").unwrap().take_over_missions);
        assert!(assign(&c, "FP_CLIP").is_err());
        assert!(assign(&c, "FP_CLIP=abc").is_err());
        assert!(describe(&c).contains("apf.clip_m"));
    }
}
