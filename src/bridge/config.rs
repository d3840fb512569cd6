//! The bridge's settings, each checked ([`BridgeConfig::validate`]) before it is used; the
//! parameter table ([`super::params`]) and the TOML file change them through the same check.

use super::profile::Profile;
use crate::control::AvoidParams;
use crate::control::apf::ApfParams;
use crate::control::shaping::ShapingParams;
use crate::error::ConfigError;

/// MAV_COMP_ID_OBSTACLE_AVOIDANCE.
pub const BRIDGE_COMPID: u8 = 196;

/// What the bridge sends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// SET_ATTITUDE_TARGET (type_mask 7): attitude + thrust, scaled by the autopilot's hover
    /// thrust — PX4 OFFBOARD, ArduCopter GUIDED (with GUID_OPTIONS bit 3, checked).
    Attitude,
    /// FIELDPILOT_MOTOR_SETPOINT: the whole cascade runs here, per-motor 0..1 — `fieldpilot
    /// sim` only (refused, with the reason, on any other autopilot).
    Actuators,
    /// SET_POSITION_TARGET_LOCAL_NED (position, velocity, yaw): the cascade flies a model of
    /// the CF2X the networks were trained on and the autopilot's position controller tracks
    /// the model — for other airframes (PX4 OFFBOARD, ArduCopter GUIDED; issue #14;
    /// `reference.rs`).
    Position,
}

impl Output {
    /// Its name on the command line (`--output`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Attitude => "attitude",
            Self::Actuators => "actuators",
            Self::Position => "position",
        }
    }
}

/// Where obstacles come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObstacleSource {
    /// OBSTACLE_DISTANCE_3D closest points (what the paper's ideal sensor gives).
    Closest3d,
    /// The OBSTACLE_DISTANCE scan, clustered.
    Scan,
}

impl ObstacleSource {
    /// The MAVLink message it reads.
    pub fn message_id(self) -> u32 {
        match self {
            Self::Closest3d => crate::wire::ids::OBSTACLE_DISTANCE_3D,
            Self::Scan => crate::wire::ids::OBSTACLE_DISTANCE,
        }
    }
}

/// Bridge settings.
#[derive(Debug, Clone)]
pub struct BridgeConfig {
    /// System id of the vehicle this bridge flies.
    pub target_system: u8,
    /// The system id the bridge sends with (a companion computer shares its vehicle's;
    /// `fieldpilot fly` gives each bridge its own): COMMAND_ACKs addressed elsewhere are not
    /// the bridge's.
    pub source_system: u8,
    /// The bridge's component id (default MAV_COMP_ID_OBSTACLE_AVOIDANCE).
    pub component_id: u8,
    /// The autopilot's conventions: `None` = from its HEARTBEAT (`autopilot` field).
    pub autopilot: Option<Profile>,
    /// The component of the vehicle's system whose OBSTACLE_DISTANCE(_3D) the bridge reads:
    /// 0 = any (the autopilot relaying a sensor, or a sensor companion of its own).
    pub proximity_component: u8,
    /// Fly with no proximity data at all (nothing to avoid); otherwise a goal waits for it
    /// and says so.
    pub no_proximity_ok: bool,
    /// Fastest change of the commanded attitude (rad/s): the setpoint follows the controller's
    /// within this rate, so it does not chatter at the control rate. 0 = unbounded; negative
    /// (the default, -1) = the autopilot profile's ([`Profile::tilt_rate_radps`]).
    pub tilt_rate_radps: f64,
    /// How long an autopilot that holds the last setpoint (ArduCopter's GUID_TIMEOUT, 3 s by
    /// default) may keep it when the bridge falls silent (s): set on the autopilot when its
    /// own is longer; 0 = leave the autopilot's alone. 0.5 = `stale_s`, PX4's COM_OF_LOSS_T is 1.
    pub setpoint_timeout_s: f64,
    /// APF parameters and variant: fieldpilot's method (issue #15, `FP_VARIANT` 4) by default —
    /// it neither stalls in front of gaps nor collides as often as the paper's controller 1
    /// (docs/fieldpilot.md); the paper's controllers are `FP_VARIANT` 1, 2, 3.
    pub apf: ApfParams,
    /// fieldpilot's force shaping on top of the paper's APF (`None`: the paper's controller
    /// `apf.variant` as it is). FP_VARIANT 4.
    pub shaping: Option<ShapingParams>,
    /// The planning layer above the method (issue #29; `None`: off, the default for now).
    /// FP_PLAN.
    pub plan: Option<crate::control::planner::PlanParams>,
    /// No progress towards the goal for this long (s of the autopilot's time) is a stall:
    /// said in a STATUSTEXT and in FIELDPILOT_APF_STATUS, and fieldpilot's method escapes.
    /// 0 = not watched. Default 2.
    pub stall_t_s: f64,
    /// A stall this long (s) hands the vehicle back in Hold and says why; 0 = never.
    /// Default 60.
    pub stall_hold_t_s: f64,
    /// Output kind.
    pub output: Output,
    /// Choose the output, the kill-safe bound, the acceleration feed-forward and the missions'
    /// reach radius by the autopilot once it is known (`defaults.rs`): `fieldpilot bridge`'s
    /// default (`--output auto`); off, the settings are used as they are.
    pub by_profile: bool,
    /// `Output::Position` on PX4 and ArduPilot: bound the speed so that the autopilot's own
    /// reaction to lost setpoints stops the vehicle short of every obstacle seen
    /// (`kill_safe.rs`); never on `fieldpilot sim`.
    pub kill_safe: bool,
    /// The room the kill-safe bound keeps free beyond the reaction's travel (m).
    pub kill_margin_m: f64,
    /// `Output::Position`: send the model's acceleration as the feed-forward (PX4 and
    /// ArduCopter take it; `fieldpilot sim` refuses a target with acceleration).
    pub accel_feed_forward: bool,
    /// `Output::Position`: how far the vehicle may be from the model the cascade flies before
    /// the model starts again from the vehicle's state (m). Default 0.5.
    pub reference_resync_m: f64,
    /// `Output::Position`: the time constant (s) of the trim that takes out a steady offset
    /// between the model and the vehicle holding it (an autopilot's position loop settles
    /// off its target by its velocity estimate's bias over its gain); 0 = no trim. Default 2.
    pub reference_trim_s: f64,
    /// Obstacle source.
    pub obstacles: ObstacleSource,
    /// Data older than this is stale (s). Default 0.5 (PX4's and ArduPilot's proximity timeout).
    pub stale_s: f64,
    /// No autopilot heartbeat for this long → stop commanding (s). Default 3 (MAVSDK's).
    pub heartbeat_timeout_s: f64,
    /// How long a clean stop waits for the autopilot to confirm its mode (COMMAND_ACK and
    /// HEARTBEAT), and then as long again for the parameters it sets back (s). Default 1.5:
    /// a DO_SET_MODE retried every 0.25 s, then the HEARTBEAT asked for.
    pub stop_timeout_s: f64,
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
    /// How late the vehicle's estimate reaches the bridge (s): ODOMETRY's transport and the
    /// autopilot's own output delay. fieldpilot's method flies it forward (rule 8,
    /// `FP_PREDICT`). Default 0. FP_EST_DELAY.
    pub estimate_delay_s: f64,
}

impl BridgeConfig {
    /// The tilt rate bound (rad/s, 0 = unbounded) in force on an autopilot with `profile`.
    pub fn tilt_rate_radps_for(&self, profile: Profile) -> f64 {
        if self.tilt_rate_radps >= 0.0 { self.tilt_rate_radps } else { profile.tilt_rate_radps() }
    }

    /// The avoidance the bridge flies: the paper's APF and, for fieldpilot's method, its shaping.
    pub fn avoid(&self) -> AvoidParams {
        AvoidParams { apf: self.apf, shaping: self.shaping, plan: self.plan }
    }

    /// fieldpilot's method for system `sysid`, attitude output, closest-point obstacles.
    pub fn new(sysid: u8) -> Self {
        Self {
            target_system: sysid,
            source_system: sysid,
            component_id: BRIDGE_COMPID,
            autopilot: None,
            proximity_component: 0,
            no_proximity_ok: false,
            tilt_rate_radps: -1.0,
            setpoint_timeout_s: 0.5,
            apf: ApfParams::default(),
            shaping: Some(ShapingParams::default()),
            plan: None,
            stall_t_s: 2.0,
            stall_hold_t_s: 60.0,
            output: Output::Attitude,
            by_profile: false,
            kill_safe: true,
            kill_margin_m: 0.2,
            accel_feed_forward: false,
            obstacles: ObstacleSource::Closest3d,
            stale_s: 0.5,
            heartbeat_timeout_s: 3.0,
            stop_timeout_s: 1.5,
            max_tilt_rad: 0.6,
            reach_radius_m: 0.1,
            status_hz: 4.0,
            take_over_missions: false,
            peer_radius_m: 0.0,
            obstacle_hold_s: 0.1,
            reference_resync_m: 0.5,
            reference_trim_s: 2.0,
            estimate_delay_s: 0.0,
        }
    }

    /// Checks every value.
    ///
    /// # Errors
    /// [`ConfigError`] naming the bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.avoid().validate()?;
        for (n, v) in [
            ("stale_s", self.stale_s),
            ("heartbeat_timeout_s", self.heartbeat_timeout_s),
            ("stop_timeout_s", self.stop_timeout_s),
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
        if self.target_system == 0 || self.source_system == 0 {
            return Err(ConfigError("bridge system ids must be 1..255".into()));
        }
        if !(self.setpoint_timeout_s.is_finite()
            && (self.setpoint_timeout_s == 0.0 || (0.1..=5.0).contains(&self.setpoint_timeout_s)))
        {
            return Err(ConfigError(format!(
                "bridge.setpoint_timeout_s must be 0 (leave the autopilot's) or 0.1..5 s, GUID_TIMEOUT's range (got {})",
                self.setpoint_timeout_s
            )));
        }
        if !self.tilt_rate_radps.is_finite() {
            return Err(ConfigError(format!(
                "bridge.tilt_rate_radps must be finite: >= 0, or negative for the autopilot's default (got {})",
                self.tilt_rate_radps
            )));
        }
        if !(self.reference_resync_m.is_finite() && (0.05..=10.0).contains(&self.reference_resync_m)) {
            return Err(ConfigError(format!(
                "bridge.reference_resync_m must be within 0.05..10 m (got {})",
                self.reference_resync_m
            )));
        }
        if !(self.reference_trim_s == 0.0
            || (self.reference_trim_s.is_finite() && (0.2..=60.0).contains(&self.reference_trim_s)))
        {
            return Err(ConfigError(format!(
                "bridge.reference_trim_s must be 0 (off) or within 0.2..60 s (got {})",
                self.reference_trim_s
            )));
        }
        if !(self.obstacle_hold_s.is_finite() && (0.0..=self.stale_s).contains(&self.obstacle_hold_s)) {
            return Err(ConfigError(format!(
                "bridge.obstacle_hold_s must be within 0..stale_s (got {})",
                self.obstacle_hold_s
            )));
        }
        if !(self.kill_margin_m.is_finite() && (0.0..=5.0).contains(&self.kill_margin_m)) {
            return Err(ConfigError(format!(
                "bridge.kill_margin_m must be within 0..5 m (got {})",
                self.kill_margin_m
            )));
        }
        if !(self.estimate_delay_s.is_finite() && (0.0..=1.0).contains(&self.estimate_delay_s)) {
            return Err(ConfigError(format!(
                "bridge.estimate_delay_s must be within 0..1 s (got {})",
                self.estimate_delay_s
            )));
        }
        for (n, v) in [("stall_t_s", self.stall_t_s), ("stall_hold_t_s", self.stall_hold_t_s)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ConfigError(format!("bridge.{n} must be finite and >= 0 (got {v})")));
            }
        }
        if let Some(fp) = &self.shaping
            && fp.stall_time_s != self.stall_t_s
        {
            return Err(ConfigError("apf: fieldpilot's stall time must be bridge.stall_t_s".into()));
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
