//! Kill-safe flight (issue #31, item 2): the bridge flies so that, if it dies at any instant,
//! the autopilot's own reaction to the lost setpoints stops the vehicle short of every obstacle
//! the bridge knew of — PX4's Collision Prevention bounds speed the same way by CP_DIST and
//! CP_DELAY.
//!
//! What the autopilot does when setpoints stop, read in its source:
//!
//! - **ArduCopter** GUIDED with a position + velocity target (`mode_guided.cpp`
//!   `posvelaccel_control_run`): the target moves on with its velocity until GUID_TIMEOUT, then
//!   its velocity is zeroed and the position controller's jerk-limited shaping stops it
//!   (`AC_PosControl::input_pos_vel_accel_NE_m`) at WPNAV_ACCEL (set by `pva_control_start`) and
//!   PSC_JERK_XY. A trapezoidal stop from `v` at acceleration `a` and jerk `j` runs
//!   v²/(2a) + v·a/(2j); with the jerk bounding the acceleration below `a` it runs less (v·√(v/j)
//!   ≤ that, by AM–GM), so the formula bounds both.
//! - **PX4** OFFBOARD holds the last `trajectory_setpoint` for COM_OF_LOSS_T
//!   (`commander/HealthAndArmingChecks/checks/offboardCheck.cpp`), then takes COM_OBL_RC_ACT (Hold = 5 here); Hold's
//!   loiter point is projected by the braking distance `Navigator::preproject_stop_point`
//!   computes, `computeBrakingDistanceFromVelocity(v, MPC_JERK_AUTO, MPC_ACC_HOR, 0.6 ·
//!   MPC_JERK_AUTO)` = v·(v/(2·MPC_ACC_HOR) + 0.6 s) (`navigator_main.cpp`, `TrajMath.hpp`).
//!
//! So both are `travel(v) = v·(delay + ramp) + v²/(2a)`: [`LossReaction::travel_m`]. The
//! bridge measures the room ahead of the setpoint it sends along that setpoint's velocity (where
//! the target goes when the bridge dies: ArduCopter moves it on, PX4 flies to it) against every
//! obstacle it sees ([`room_ahead_m`]), never more than the sensing range (an obstacle that
//! comes into view there must still be one the vehicle stops short of), and bounds the speed so
//! that `travel(v)` ≤ room − margin ([`LossReaction::max_speed_mps`]). The model the cascade flies is slowed by playing
//! its path back slower (`reference.rs`), so the path around the obstacles is the one the APF
//! chose and only its speed changes.
//!
//! Pure and deterministic.

use super::profile::Profile;
use crate::math::Vec3;
use crate::sensors::ProximityReading;

/// The smallest surface radius an obstacle is taken to have when its room is measured (m): a
/// corner (radius 0) or a clustered scan point is a disc this big tangent at its closest point,
/// on the far side — more than the point, so a ray that grazes it still meets it.
const MIN_SURFACE_RADIUS_M: f64 = 0.25;

/// How the autopilot stops a vehicle whose setpoints stopped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossReaction {
    /// How long the last setpoint stays in force (s): GUID_TIMEOUT, COM_OF_LOSS_T.
    pub delay_s: f64,
    /// The deceleration of the stop (m/s²): WPNAV_ACCEL, MPC_ACC_HOR.
    pub accel_mps2: f64,
    /// The time the deceleration takes to build up, as distance at the initial speed (s):
    /// WPNAV_ACCEL / (2 · PSC_JERK_XY), PX4's 0.6 s.
    pub ramp_s: f64,
}

impl LossReaction {
    /// Distance run from the instant the setpoints stop, from horizontal speed `v` (m/s).
    pub fn travel_m(&self, v_mps: f64) -> f64 {
        let v = v_mps.max(0.0);
        v * (self.delay_s + self.ramp_s) + v * v / (2.0 * self.accel_mps2)
    }

    /// The fastest horizontal speed whose [`Self::travel_m`] fits in `room_m` (m/s): the
    /// positive root of v²/(2a) + v·τ = room, τ = delay + ramp; 0 with no room, unbounded
    /// with infinite room.
    pub fn max_speed_mps(&self, room_m: f64) -> f64 {
        if room_m.is_nan() || room_m <= 0.0 {
            return 0.0;
        }
        if room_m.is_infinite() {
            return f64::INFINITY;
        }
        let (a, tau) = (self.accel_mps2, self.delay_s + self.ramp_s);
        // a(−τ + √(τ² + 2r/a)) written as 2r / (τ + √(τ² + 2r/a)): no cancellation at small r.
        2.0 * room_m / (tau + (tau * tau + 2.0 * room_m / a).sqrt())
    }

    /// Checks the numbers: finite, delay and ramp ≥ 0, deceleration > 0.
    pub fn is_valid(&self) -> bool {
        self.delay_s.is_finite()
            && self.delay_s >= 0.0
            && self.ramp_s.is_finite()
            && self.ramp_s >= 0.0
            && self.accel_mps2.is_finite()
            && self.accel_mps2 > 0.0
    }
}

/// Horizontal distance from `p` along the unit direction `dir` (its z ignored) to the first
/// obstacle of `readings` (each seen from `p`), or ∞ when the ray meets none. A reading with a
/// finite surface radius R is the disc of radius max(R, 0.25 m) tangent at its closest point; a
/// flat one (R = ∞) the half-plane beyond its closest point, facing `p`. A reading at distance 0
/// (inside, or touching) leaves no room.
pub fn room_ahead_m(readings: &[ProximityReading], p: &Vec3, dir: &Vec3) -> f64 {
    let u = Vec3::new(dir.x, dir.y, 0.0);
    let n_u = u.norm();
    if !(n_u.is_finite() && n_u > 1e-9) {
        return f64::INFINITY;
    }
    let u = u / n_u;
    let mut room = f64::INFINITY;
    for r in readings {
        let to = Vec3::new(r.closest_point_m.x - p.x, r.closest_point_m.y - p.y, 0.0);
        let d = to.norm();
        if r.horizontal_distance_m <= 0.0 || d <= 1e-9 {
            return 0.0;
        }
        let n = to / d;
        let hit = if r.surface_radius_m.is_infinite() {
            let c = u.dot(&n);
            if c > 1e-9 { d / c } else { f64::INFINITY }
        } else {
            let radius = r.surface_radius_m.max(MIN_SURFACE_RADIUS_M);
            let centre = to + n * radius;
            // |s·u − centre| = radius: s² − 2 s (u·centre) + |centre|² − radius² = 0.
            let b = u.dot(&centre);
            let c = centre.norm_squared() - radius * radius;
            let disc = b * b - c;
            if disc < 0.0 || b <= 0.0 { f64::INFINITY } else { (b - disc.sqrt()).max(0.0) }
        };
        room = room.min(hit);
    }
    room
}

/// The loss reaction's parameters as the bridge reads them from the autopilot (each `None`
/// until its PARAM_VALUE came).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct LossFacts {
    /// PX4 COM_OF_LOSS_T (s).
    offboard_loss_s: Option<f64>,
    /// PX4 COM_OBL_RC_ACT.
    offboard_loss_action: Option<i32>,
    /// PX4 MPC_ACC_HOR (m/s²).
    px4_accel: Option<f64>,
    /// ArduCopter WPNAV_ACCEL (m/s², read in cm/s²).
    wpnav_accel: Option<f64>,
    /// ArduCopter PSC_JERK_XY (m/s³).
    psc_jerk: Option<f64>,
}

/// PX4 COM_OBL_RC_ACT values whose reaction brakes the vehicle where it is
/// (`commander_params.c`, `failsafe.cpp` `fromOffboardLossActParam`): 4 Land (descends where it
/// stops) and 5 Hold. 0 Position, 1 Altitude and 2 Stabilized fly the sticks (SITL's resting
/// virtual sticks read as a descent), 3 Return flies home, 6 Terminate and 7 Disarm fall.
const PX4_STOPPING_ACTIONS: [i32; 2] = [4, 5];

impl LossFacts {
    /// The parameters to read for `profile`.
    pub(super) fn params(profile: Profile) -> &'static [&'static str] {
        match profile {
            Profile::Px4 => &["COM_OF_LOSS_T", "COM_OBL_RC_ACT", "MPC_ACC_HOR"],
            Profile::ArduPilot => &["WPNAV_ACCEL", "PSC_JERK_XY"],
        }
    }

    /// A PARAM_VALUE (its value decoded) of `profile`'s autopilot.
    pub(super) fn on_param(&mut self, profile: Profile, name: &str, value: f64) {
        if !value.is_finite() {
            return;
        }
        match (profile, name) {
            (Profile::Px4, "COM_OF_LOSS_T") if value >= 0.0 => self.offboard_loss_s = Some(value),
            (Profile::Px4, "COM_OBL_RC_ACT") => self.offboard_loss_action = Some(value as i32),
            (Profile::Px4, "MPC_ACC_HOR") if value > 0.0 => self.px4_accel = Some(value),
            (Profile::ArduPilot, "WPNAV_ACCEL") if value > 0.0 => self.wpnav_accel = Some(value / 100.0),
            (Profile::ArduPilot, "PSC_JERK_XY") if value > 0.0 => self.psc_jerk = Some(value),
            _ => {}
        }
    }

    /// The parameters of `profile` not read yet.
    pub(super) fn missing(&self, profile: Profile) -> Vec<&'static str> {
        let have = |name: &str| match name {
            "COM_OF_LOSS_T" => self.offboard_loss_s.is_some(),
            "COM_OBL_RC_ACT" => self.offboard_loss_action.is_some(),
            "MPC_ACC_HOR" => self.px4_accel.is_some(),
            "WPNAV_ACCEL" => self.wpnav_accel.is_some(),
            "PSC_JERK_XY" => self.psc_jerk.is_some(),
            _ => true,
        };
        Self::params(profile).iter().copied().filter(|n| !have(n)).collect()
    }

    /// The reaction of `profile`'s autopilot when its setpoints stop, with ArduCopter's
    /// GUID_TIMEOUT `guid_timeout_s` as last read: `Ok` once every parameter is known, `Err`
    /// with why the reaction does not stop the vehicle (a PX4 COM_OBL_RC_ACT that flies on).
    pub(super) fn reaction(
        &self,
        profile: Profile,
        guid_timeout_s: Option<f64>,
    ) -> Option<Result<LossReaction, String>> {
        match profile {
            Profile::Px4 => {
                let (delay, action, accel) = (self.offboard_loss_s?, self.offboard_loss_action?, self.px4_accel?);
                if !PX4_STOPPING_ACTIONS.contains(&action) {
                    return Some(Err(format!(
                        "COM_OBL_RC_ACT {action}: a lost offboard link does not brake (5 = Hold does)"
                    )));
                }
                Some(Ok(LossReaction { delay_s: delay, accel_mps2: accel, ramp_s: 0.6 }))
            }
            Profile::ArduPilot => {
                let (delay, accel, jerk) = (guid_timeout_s?, self.wpnav_accel?, self.psc_jerk?);
                Some(Ok(LossReaction { delay_s: delay, accel_mps2: accel, ramp_s: accel / (2.0 * jerk) }))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::ObstacleId;
    use proptest::prelude::*;

    fn px4() -> LossReaction {
        LossReaction { delay_s: 1.0, accel_mps2: 3.0, ramp_s: 0.6 }
    }

    fn reading(p: (f64, f64), radius: f64, from: (f64, f64)) -> ProximityReading {
        let d = (p.0 - from.0).hypot(p.1 - from.1);
        ProximityReading {
            id: ObstacleId::Cylinder(0),
            closest_point_m: Vec3::new(p.0, p.1, 2.0),
            horizontal_distance_m: d,
            surface_radius_m: radius,
        }
    }

    #[test]
    fn the_speed_bound_runs_exactly_the_room() {
        // ArduCopter's defaults with the bridge's GUID_TIMEOUT: 0.5 s, WPNAV_ACCEL 2.5 m/s²,
        // PSC_JERK_XY 5 m/s³ (ramp 0.25 s).
        let ac = LossReaction { delay_s: 0.5, accel_mps2: 2.5, ramp_s: 0.25 };
        for r in [px4(), ac] {
            for room in [0.01, 0.3, 1.0, 2.5, 10.0] {
                let v = r.max_speed_mps(room);
                assert!((r.travel_m(v) - room).abs() < 1e-9, "{r:?} room {room}: v {v}");
            }
            assert_eq!(r.max_speed_mps(0.0), 0.0);
            assert_eq!(r.max_speed_mps(-1.0), 0.0);
            assert_eq!(r.max_speed_mps(f64::NAN), 0.0);
            assert!(r.max_speed_mps(f64::INFINITY).is_infinite());
        }
        // PX4 with COM_OF_LOSS_T 1 s, 1 m of room: 0.59 m/s.
        assert!((px4().max_speed_mps(1.0) - 0.588).abs() < 1e-3, "{}", px4().max_speed_mps(1.0));
    }

    proptest! {
        #[test]
        fn travel_grows_with_speed_and_the_bound_is_its_inverse(
            delay in 0.0f64..3.0, accel in 0.2f64..10.0, ramp in 0.0f64..1.0, room in 1e-3f64..50.0,
        ) {
            let r = LossReaction { delay_s: delay, accel_mps2: accel, ramp_s: ramp };
            let v = r.max_speed_mps(room);
            prop_assert!(v > 0.0 && v.is_finite());
            prop_assert!((r.travel_m(v) - room).abs() <= 1e-9 * room.max(1.0));
            prop_assert!(r.travel_m(v * 1.01) > room);
        }

        #[test]
        fn the_room_is_where_the_ray_meets_the_disc(
            px in -3.0f64..3.0, py in -3.0f64..3.0, theta in 0.0f64..std::f64::consts::TAU,
            cx in -3.0f64..3.0, cy in -3.0f64..3.0, radius in 0.25f64..1.0,
        ) {
            let (dx, dy) = (px - cx, py - cy);
            let r_c = dx.hypot(dy);
            prop_assume!(r_c > radius + 0.01);
            // The reading a vehicle at p takes of the cylinder (c, radius).
            let o = (cx + dx / r_c * radius, cy + dy / r_c * radius);
            let rd = reading(o, radius, (px, py));
            let u = Vec3::new(theta.cos(), theta.sin(), 0.0);
            let room = room_ahead_m(&[rd], &Vec3::new(px, py, 2.0), &u);
            // Marching along the ray: outside the disc before `room`, on it at `room`.
            let at = |s: f64| (px + s * u.x - cx).hypot(py + s * u.y - cy);
            if room.is_finite() {
                prop_assert!((at(room) - radius).abs() < 1e-6, "on the surface at the room");
                for k in 0..100 {
                    prop_assert!(at(room * f64::from(k) / 100.0) >= radius - 1e-9);
                }
            } else {
                for k in 0..400 {
                    prop_assert!(at(f64::from(k) * 0.02) > radius - 1e-9, "never meets it");
                }
            }
        }
    }

    #[test]
    fn a_wall_ahead_a_wall_behind_and_a_corner() {
        let p = Vec3::new(0.0, 0.0, 2.0);
        // A face 1 m north (flat): 1 m straight at it, 2 m at 60° off, never along or away.
        let wall = reading((0.0, 1.0), f64::INFINITY, (0.0, 0.0));
        assert!((room_ahead_m(&[wall], &p, &Vec3::new(0.0, 1.0, 0.0)) - 1.0).abs() < 1e-12);
        let off = Vec3::new(60f64.to_radians().sin(), 60f64.to_radians().cos(), 0.0);
        assert!((room_ahead_m(&[wall], &p, &off) - 2.0).abs() < 1e-9);
        assert!(room_ahead_m(&[wall], &p, &Vec3::new(1.0, 0.0, 0.0)).is_infinite());
        assert!(room_ahead_m(&[wall], &p, &Vec3::new(0.0, -1.0, 0.0)).is_infinite());
        // A corner (radius 0) is a 0.25 m disc: a ray passing 0.2 m beside the point meets it.
        let corner = reading((1.0, 0.2), 0.0, (0.0, 0.0));
        assert!(room_ahead_m(&[corner], &p, &Vec3::new(1.0, 0.0, 0.0)).is_finite());
        // Touching: no room; no direction (hovering): all the room there is.
        let touching = ProximityReading { horizontal_distance_m: 0.0, ..wall };
        assert_eq!(room_ahead_m(&[wall, touching], &p, &Vec3::new(1.0, 0.0, 0.0)), 0.0);
        assert!(room_ahead_m(&[wall], &p, &Vec3::zeros()).is_infinite());
        assert!(room_ahead_m(&[], &p, &Vec3::new(0.0, 1.0, 0.0)).is_infinite());
    }

    #[test]
    fn the_reaction_is_read_from_the_autopilots_parameters() {
        let mut f = LossFacts::default();
        assert_eq!(f.missing(Profile::Px4), ["COM_OF_LOSS_T", "COM_OBL_RC_ACT", "MPC_ACC_HOR"]);
        f.on_param(Profile::Px4, "COM_OF_LOSS_T", 1.0);
        f.on_param(Profile::Px4, "MPC_ACC_HOR", 3.0);
        assert_eq!(f.reaction(Profile::Px4, None), None, "COM_OBL_RC_ACT still unknown");
        f.on_param(Profile::Px4, "COM_OBL_RC_ACT", 0.0);
        let err = f.reaction(Profile::Px4, None).unwrap().unwrap_err();
        assert!(err.contains("COM_OBL_RC_ACT 0"), "{err}");
        f.on_param(Profile::Px4, "COM_OBL_RC_ACT", 5.0);
        assert_eq!(f.reaction(Profile::Px4, None), Some(Ok(px4())));
        assert!(f.missing(Profile::Px4).is_empty());
        // ArduCopter: WPNAV_ACCEL in cm/s², the delay is GUID_TIMEOUT as read.
        let mut a = LossFacts::default();
        a.on_param(Profile::ArduPilot, "WPNAV_ACCEL", 250.0);
        a.on_param(Profile::ArduPilot, "PSC_JERK_XY", 5.0);
        a.on_param(Profile::ArduPilot, "WPNAV_ACCEL", f64::NAN);
        assert_eq!(a.reaction(Profile::ArduPilot, None), None);
        let r = a.reaction(Profile::ArduPilot, Some(0.5)).unwrap().unwrap();
        assert_eq!(r, LossReaction { delay_s: 0.5, accel_mps2: 2.5, ramp_s: 0.25 });
        assert!(r.is_valid() && !LossReaction { accel_mps2: 0.0, ..r }.is_valid());
    }
}
