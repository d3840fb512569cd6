//! The bridge's parameters: one table for the MAVLink parameter microservice (on the
//! bridge's own component) and for the TOML file (`fieldpilot bridge --config FILE`). Every
//! change goes through [`super::BridgeConfig::validate`]; a refused value keeps the old one.

use super::{BridgeConfig, ObstacleSource, Output};
use crate::control::apf::{ApfVariant, TargetVelocityMethod};
use serde::Deserialize;

/// Parameter names (≤ 16 characters), in PARAM_VALUE index order.
pub const NAMES: [&str; 16] = [
    "FP_LAMBDA",
    "FP_SENSE_RANGE",
    "FP_CLIP",
    "FP_V_BAR",
    "FP_V_TILDE",
    "FP_VARIANT",
    "FP_HESSIAN",
    "FP_VORTEX",
    "FP_GNRON_RAD",
    "FP_OUTPUT",
    "FP_STALE_S",
    "FP_HB_TIMEOUT",
    "FP_MAX_TILT",
    "FP_REACH_RAD",
    "FP_STATUS_HZ",
    "FP_OBS_HOLD",
];

/// True for integer parameters (sent bytewise, as PX4 does).
pub fn is_int(name: &str) -> bool {
    matches!(name, "FP_VARIANT" | "FP_HESSIAN" | "FP_OUTPUT")
}

/// Current value of `name`.
pub fn get(c: &BridgeConfig, name: &str) -> Option<f64> {
    let a = &c.apf;
    Some(match name {
        "FP_LAMBDA" => a.lambda,
        "FP_SENSE_RANGE" => a.sensing_range_m,
        "FP_CLIP" => a.clip_m,
        "FP_V_BAR" => a.v_bar_mps,
        "FP_V_TILDE" => a.v_tilde_mps,
        "FP_VARIANT" => match a.variant {
            ApfVariant::Full => 1.0,
            ApfVariant::NoRadialCancellation => 2.0,
            ApfVariant::NoVelocity => 3.0,
        },
        "FP_HESSIAN" => f64::from(u8::from(a.target_velocity == TargetVelocityMethod::Hessian)),
        "FP_VORTEX" => a.vortex_gain,
        "FP_GNRON_RAD" => a.gnron_radius_m,
        "FP_OUTPUT" => f64::from(u8::from(c.output == Output::Actuators)),
        "FP_STALE_S" => c.stale_s,
        "FP_HB_TIMEOUT" => c.heartbeat_timeout_s,
        "FP_MAX_TILT" => c.max_tilt_rad,
        "FP_REACH_RAD" => c.reach_radius_m,
        "FP_STATUS_HZ" => c.status_hz,
        "FP_OBS_HOLD" => c.obstacle_hold_s,
        _ => return None,
    })
}

/// `c` with `name` set to `value`, checked.
///
/// # Errors
/// Why the value is refused (unknown name, not an allowed value, or what validation says).
pub fn set(c: &BridgeConfig, name: &str, value: f64) -> Result<BridgeConfig, String> {
    let mut n = c.clone();
    let choice = |v: f64, k: u8| -> Result<u8, String> {
        if v.fract() == 0.0 && v >= 0.0 && v <= f64::from(k) {
            Ok(v as u8)
        } else {
            Err(format!("{name} must be an integer 0..{k} (got {v})"))
        }
    };
    match name {
        "FP_LAMBDA" => n.apf.lambda = value,
        "FP_SENSE_RANGE" => n.apf.sensing_range_m = value,
        "FP_CLIP" => n.apf.clip_m = value,
        "FP_V_BAR" => n.apf.v_bar_mps = value,
        "FP_V_TILDE" => n.apf.v_tilde_mps = value,
        "FP_VARIANT" => {
            n.apf.variant = match choice(value, 3)? {
                1 => ApfVariant::Full,
                2 => ApfVariant::NoRadialCancellation,
                3 => ApfVariant::NoVelocity,
                _ => return Err("FP_VARIANT must be 1, 2 or 3".into()),
            }
        }
        "FP_HESSIAN" => {
            n.apf.target_velocity = if choice(value, 1)? == 1 {
                TargetVelocityMethod::Hessian
            } else {
                TargetVelocityMethod::TimeDifference
            }
        }
        "FP_VORTEX" => n.apf.vortex_gain = value,
        "FP_GNRON_RAD" => n.apf.gnron_radius_m = value,
        "FP_OUTPUT" => n.output = if choice(value, 1)? == 1 { Output::Actuators } else { Output::Attitude },
        "FP_STALE_S" => n.stale_s = value,
        "FP_HB_TIMEOUT" => n.heartbeat_timeout_s = value,
        "FP_MAX_TILT" => n.max_tilt_rad = value,
        "FP_REACH_RAD" => n.reach_radius_m = value,
        "FP_STATUS_HZ" => n.status_hz = value,
        "FP_OBS_HOLD" => n.obstacle_hold_s = value,
        _ => return Err(format!("no parameter {name}")),
    }
    n.validate().map_err(|e| e.0)?;
    Ok(n)
}

/// The TOML file: every key optional, unknown keys refused.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ConfigFile {
    /// APF parameters.
    #[serde(default)]
    pub apf: ApfSection,
    /// Bridge behaviour.
    #[serde(default)]
    pub bridge: BridgeSection,
}

/// `[apf]` of the TOML file.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ApfSection {
    /// λ.
    pub lambda: Option<f64>,
    /// d (m).
    pub sensing_range_m: Option<f64>,
    /// d_c (m).
    pub clip_m: Option<f64>,
    /// v̄ (m/s).
    pub v_bar_mps: Option<f64>,
    /// ṽ (m/s).
    pub v_tilde_mps: Option<f64>,
    /// 1, 2 or 3.
    pub variant: Option<u8>,
    /// Hessian target velocity.
    pub hessian: Option<bool>,
    /// Vortex gain.
    pub vortex_gain: Option<f64>,
    /// GNRON damping radius (m).
    pub gnron_radius_m: Option<f64>,
}

/// `[bridge]` of the TOML file.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct BridgeSection {
    /// "attitude" or "actuators".
    pub output: Option<String>,
    /// "closest" or "scan".
    pub sensor: Option<String>,
    /// Stale limit (s).
    pub stale_s: Option<f64>,
    /// Heartbeat timeout (s).
    pub heartbeat_timeout_s: Option<f64>,
    /// Tilt limit (rad).
    pub max_tilt_rad: Option<f64>,
    /// Reach radius (m).
    pub reach_radius_m: Option<f64>,
    /// Status rate (Hz).
    pub status_hz: Option<f64>,
    /// Take over AUTO.MISSION.
    pub take_over_missions: Option<bool>,
    /// Obstacle reading hold (s).
    pub obstacle_hold_s: Option<f64>,
}

/// `base` with the file's settings applied, checked.
///
/// # Errors
/// Parse errors (with the key) and validation errors.
pub fn from_toml(base: &BridgeConfig, text: &str) -> Result<BridgeConfig, String> {
    let f: ConfigFile = toml::from_str(text).map_err(|e| e.to_string())?;
    let mut c = base.clone();
    let a = &f.apf;
    let set_f = |v: Option<f64>, dst: &mut f64| {
        if let Some(v) = v {
            *dst = v;
        }
    };
    set_f(a.lambda, &mut c.apf.lambda);
    set_f(a.sensing_range_m, &mut c.apf.sensing_range_m);
    set_f(a.clip_m, &mut c.apf.clip_m);
    set_f(a.v_bar_mps, &mut c.apf.v_bar_mps);
    set_f(a.v_tilde_mps, &mut c.apf.v_tilde_mps);
    set_f(a.vortex_gain, &mut c.apf.vortex_gain);
    set_f(a.gnron_radius_m, &mut c.apf.gnron_radius_m);
    if let Some(v) = a.variant {
        c = set(&c, "FP_VARIANT", f64::from(v))?;
    }
    if let Some(h) = a.hessian {
        c.apf.target_velocity = if h { TargetVelocityMethod::Hessian } else { TargetVelocityMethod::TimeDifference };
    }
    let b = &f.bridge;
    if let Some(o) = &b.output {
        c.output = match o.as_str() {
            "attitude" => Output::Attitude,
            "actuators" => Output::Actuators,
            _ => return Err(format!("bridge.output = {o:?}: expected \"attitude\" or \"actuators\"")),
        };
    }
    if let Some(o) = &b.sensor {
        c.obstacles = match o.as_str() {
            "closest" => ObstacleSource::Closest3d,
            "scan" => ObstacleSource::Scan,
            _ => return Err(format!("bridge.sensor = {o:?}: expected \"closest\" or \"scan\"")),
        };
    }
    set_f(b.stale_s, &mut c.stale_s);
    set_f(b.heartbeat_timeout_s, &mut c.heartbeat_timeout_s);
    set_f(b.max_tilt_rad, &mut c.max_tilt_rad);
    set_f(b.reach_radius_m, &mut c.reach_radius_m);
    set_f(b.status_hz, &mut c.status_hz);
    set_f(b.obstacle_hold_s, &mut c.obstacle_hold_s);
    if let Some(t) = b.take_over_missions {
        c.take_over_missions = t;
    }
    c.validate().map_err(|e| e.to_string())?;
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_parameter_round_trips_and_bad_values_are_refused_with_a_reason() {
        let c = BridgeConfig::new(1);
        for n in NAMES {
            assert!(n.len() <= 16);
            let v = get(&c, n).unwrap();
            assert_eq!(get(&set(&c, n, v).unwrap(), n), Some(v), "{n}");
        }
        assert_eq!(get(&set(&c, "FP_CLIP", 0.7).unwrap(), "FP_CLIP"), Some(0.7));
        assert!(set(&c, "FP_LAMBDA", -1.0).unwrap_err().contains("lambda"));
        assert!(set(&c, "FP_VARIANT", 4.0).is_err());
        assert!(set(&c, "FP_MAX_TILT", 2.0).unwrap_err().contains("max_tilt"));
        assert!(set(&c, "FP_STALE_S", f64::NAN).is_err());
        assert!(set(&c, "NOPE", 1.0).is_err());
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
    }
}
