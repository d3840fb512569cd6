//! What the bridge knows of its vehicle, from the autopilot's messages: the state estimate
//! (ODOMETRY, or LOCAL_POSITION_NED with ATTITUDE_QUATERNION), with the time it arrived and
//! whether a new one is new, repeated, late or from a rebooted autopilot; and the autopilot's
//! heartbeat, mode, arming, landed state, home and current mission item.
//!
//! MAVLink's LOCAL_NED / BODY_FRD become ENU / FLU here, through [`crate::frames`].

use super::profile::ModeSeen;
use crate::frames::{attitude_ned_frd_to_enu_flu, frd_to_flu, ned_to_enu};
use crate::math::Vec3;
use crate::mission::Geo;
use crate::vehicle::RigidBodyState;
use crate::wire::dialect::std_msgs as m;
use nalgebra::{Quaternion, UnitQuaternion};

/// The control period the state stream is expected at (PX4's 50 Hz ODOMETRY in the sim).
pub(super) const NOMINAL_DT_S: f64 = 0.02;
/// Longest time step the APF's time difference is taken over (a gap longer than this is a
/// restart, not a step).
const MAX_DT_S: f64 = 0.1;

/// A state estimate and when it was valid and arrived.
#[derive(Debug, Clone)]
pub(super) struct Estimate {
    /// Local ENU about the autopilot's home.
    pub(super) state: RigidBodyState,
    /// The autopilot's time of the state (ms since its boot).
    pub(super) boot_ms: u32,
    /// The bridge's time of arrival (s).
    pub(super) rx_s: f64,
    /// The autopilot's own horizontal position uncertainty (1 σ, m), from ODOMETRY's pose
    /// covariance when it gives one.
    pub(super) position_std_m: Option<f64>,
}

/// The latest of what the autopilot said of the vehicle's state, and the time.
#[derive(Debug, Clone)]
pub(super) struct Latest {
    pub(super) estimate: Option<Estimate>,
    /// Attitude and body rates from ATTITUDE_QUATERNION (for autopilots without ODOMETRY,
    /// e.g. ArduPilot).
    pub(super) attitude: Option<(UnitQuaternion<f64>, Vec3)>,
    /// When the last ODOMETRY came (s): while it comes, LOCAL_POSITION_NED closes no tick.
    pub(super) odometry_rx_s: Option<f64>,
    /// Time since the previous state (s), for the APF's time difference.
    pub(super) dt_s: f64,
    /// The latest time the shell passed in (s).
    pub(super) now_s: f64,
}

impl Default for Latest {
    fn default() -> Self {
        Self { estimate: None, attitude: None, odometry_rx_s: None, dt_s: NOMINAL_DT_S, now_s: 0.0 }
    }
}

/// The horizontal position σ (m) of an ODOMETRY's pose covariance (the upper triangle of its
/// 6 × 6 matrix, row by row: x variance at 0, y at 6), or `None` when unknown (NaN first, as
/// the MAVLink spec says) or not a variance.
pub(super) fn position_std_of_odometry(o: &m::ODOMETRY_DATA) -> Option<f64> {
    let (xx, yy) = (f64::from(o.pose_covariance[0]), f64::from(o.pose_covariance[6]));
    (xx.is_finite() && yy.is_finite() && xx >= 0.0 && yy >= 0.0).then(|| xx.max(yy).sqrt())
}

/// What a state of time `boot_ms` is, next to the last one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Arrival {
    /// Newer: a control tick, `dt_s` after the last one (bounded).
    New {
        /// Time since the last state (s).
        dt_s: f64,
    },
    /// The same time again: a lockstep re-send or a duplicate.
    Repeat,
    /// Older: reordered on the way, superseded.
    Late,
    /// More than a second older: the autopilot's clock restarted.
    Rebooted,
}

/// Classifies a state of time `boot_ms` against the last estimate.
pub(super) fn arrival(last: Option<&Estimate>, boot_ms: u32) -> Arrival {
    let Some(e) = last else { return Arrival::New { dt_s: NOMINAL_DT_S } };
    if boot_ms.saturating_add(1000) < e.boot_ms {
        Arrival::Rebooted
    } else if boot_ms == e.boot_ms {
        Arrival::Repeat
    } else if boot_ms < e.boot_ms {
        Arrival::Late
    } else {
        Arrival::New { dt_s: (f64::from(boot_ms - e.boot_ms) / 1000.0).min(MAX_DT_S) }
    }
}

/// The state in an ODOMETRY (LOCAL_NED / BODY_FRD child frame), as ENU/FLU, or None if any
/// value is not finite or the quaternion is not unit length.
pub(super) fn state_of_odometry(o: &m::ODOMETRY_DATA) -> Option<RigidBodyState> {
    let f = [o.x, o.y, o.z, o.vx, o.vy, o.vz, o.rollspeed, o.pitchspeed, o.yawspeed, o.q[0], o.q[1], o.q[2], o.q[3]];
    if !f.iter().all(|x| x.is_finite()) {
        return None;
    }
    let q = Quaternion::new(f64::from(o.q[0]), f64::from(o.q[1]), f64::from(o.q[2]), f64::from(o.q[3]));
    if (q.norm() - 1.0).abs() > 1e-3 {
        return None;
    }
    let q_ned = UnitQuaternion::from_quaternion(q);
    let v_body = Vec3::new(f64::from(o.vx), f64::from(o.vy), f64::from(o.vz));
    let v_ned = if o.child_frame_id == m::MavFrame::MAV_FRAME_BODY_FRD { q_ned * v_body } else { v_body };
    Some(RigidBodyState {
        position_m: ned_to_enu(&Vec3::new(f64::from(o.x), f64::from(o.y), f64::from(o.z))),
        velocity_mps: ned_to_enu(&v_ned),
        attitude: attitude_ned_frd_to_enu_flu(&q_ned),
        body_rate_radps: frd_to_flu(&Vec3::new(f64::from(o.rollspeed), f64::from(o.pitchspeed), f64::from(o.yawspeed))),
        rotor_rpm: [0.0; 4],
    })
}

/// Attitude (body FLU → ENU) and body rates (FLU) of an ATTITUDE_QUATERNION, or None.
pub(super) fn attitude_of(a: &m::ATTITUDE_QUATERNION_DATA) -> Option<(UnitQuaternion<f64>, Vec3)> {
    let q = Quaternion::new(f64::from(a.q1), f64::from(a.q2), f64::from(a.q3), f64::from(a.q4));
    let rates = Vec3::new(f64::from(a.rollspeed), f64::from(a.pitchspeed), f64::from(a.yawspeed));
    let ok =
        q.coords.iter().all(|x| x.is_finite()) && (q.norm() - 1.0).abs() < 1e-3 && rates.iter().all(|x| x.is_finite());
    ok.then(|| (attitude_ned_frd_to_enu_flu(&UnitQuaternion::from_quaternion(q)), frd_to_flu(&rates)))
}

/// The state of a LOCAL_POSITION_NED with the attitude of the last ATTITUDE_QUATERNION, or
/// None if a value is not finite.
pub(super) fn state_of_local_position(
    l: &m::LOCAL_POSITION_NED_DATA,
    (attitude, rates): (UnitQuaternion<f64>, Vec3),
) -> Option<RigidBodyState> {
    let v = [l.x, l.y, l.z, l.vx, l.vy, l.vz];
    v.iter().all(|x| x.is_finite()).then(|| RigidBodyState {
        position_m: ned_to_enu(&Vec3::new(f64::from(l.x), f64::from(l.y), f64::from(l.z))),
        velocity_mps: ned_to_enu(&Vec3::new(f64::from(l.vx), f64::from(l.vy), f64::from(l.vz))),
        attitude,
        body_rate_radps: rates,
        rotor_rpm: [0.0; 4],
    })
}

/// The autopilot as the bridge last heard it.
#[derive(Debug, Clone)]
pub(super) struct Vehicle {
    /// Last HEARTBEAT (bridge time, s).
    pub(super) heartbeat_rx_s: Option<f64>,
    /// Its flight mode.
    pub(super) mode: ModeSeen,
    /// Armed (HEARTBEAT base_mode SAFETY_ARMED).
    pub(super) armed: bool,
    /// HEARTBEAT.system_status is MAV_STATE_CRITICAL: PX4 reports it while a failsafe is
    /// active (`streams/HEARTBEAT.hpp`), which tells a failsafe's mode change from a pilot's.
    pub(super) failsafe: bool,
    /// EXTENDED_SYS_STATE.landed_state.
    pub(super) landed: Option<m::MavLandedState>,
    /// HOME_POSITION: geodetic and local ENU.
    pub(super) home: Option<(Geo, Vec3)>,
    /// MISSION_CURRENT.seq: a restarted bridge resumes there.
    pub(super) current_item: Option<u16>,
}

impl Vehicle {
    pub(super) fn new() -> Self {
        Self {
            heartbeat_rx_s: None,
            mode: ModeSeen::UNKNOWN,
            armed: false,
            failsafe: false,
            landed: None,
            home: None,
            current_item: None,
        }
    }

    /// EXTENDED_SYS_STATE says IN_AIR.
    pub(super) fn in_air(&self) -> bool {
        self.landed == Some(m::MavLandedState::MAV_LANDED_STATE_IN_AIR)
    }

    /// Home from a HOME_POSITION, if its values are usable.
    pub(super) fn home_of(h: &m::HOME_POSITION_DATA) -> Option<(Geo, Vec3)> {
        let geo = Geo {
            lat_deg: f64::from(h.latitude) * 1e-7,
            lon_deg: f64::from(h.longitude) * 1e-7,
            alt_m: f64::from(h.altitude) * 1e-3,
        };
        let local = ned_to_enu(&Vec3::new(f64::from(h.x), f64::from(h.y), f64::from(h.z)));
        (geo.lat_deg.is_finite() && geo.lon_deg.is_finite() && local.iter().all(|x| x.is_finite()))
            .then_some((geo, local))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn estimate(boot_ms: u32) -> Estimate {
        Estimate { state: RigidBodyState::at_rest(Vec3::zeros(), 0.0, 0.0), boot_ms, rx_s: 0.0, position_std_m: None }
    }

    #[test]
    fn a_state_is_new_repeated_late_or_from_a_rebooted_autopilot() {
        assert_eq!(arrival(None, 5), Arrival::New { dt_s: NOMINAL_DT_S });
        let e = estimate(10_000);
        assert_eq!(arrival(Some(&e), 10_020), Arrival::New { dt_s: 0.02 });
        assert_eq!(arrival(Some(&e), 15_000), Arrival::New { dt_s: MAX_DT_S }, "a gap is bounded");
        assert_eq!(arrival(Some(&e), 10_000), Arrival::Repeat);
        assert_eq!(arrival(Some(&e), 9_980), Arrival::Late);
        assert_eq!(arrival(Some(&e), 8_000), Arrival::Rebooted);
    }

    #[test]
    fn odometry_body_velocity_turns_into_the_world_frame() {
        // Heading east in NED (yaw 90°), moving forward at 1 m/s in FRD: east in the world.
        let h = std::f32::consts::FRAC_1_SQRT_2;
        let o = m::ODOMETRY_DATA {
            q: [h, 0.0, 0.0, h],
            vx: 1.0,
            child_frame_id: m::MavFrame::MAV_FRAME_BODY_FRD,
            ..m::ODOMETRY_DATA::default()
        };
        let s = state_of_odometry(&o).unwrap();
        assert!((s.velocity_mps - Vec3::new(1.0, 0.0, 0.0)).norm() < 1e-6, "{}", s.velocity_mps);
        assert!(state_of_odometry(&m::ODOMETRY_DATA { q: [0.5, 0.0, 0.0, 0.0], ..o }).is_none());
        assert!(state_of_odometry(&m::ODOMETRY_DATA { x: f32::NAN, ..o }).is_none());
    }
}
