//! The obstacles the APF sees, from whichever proximity message arrives: OBSTACLE_DISTANCE_3D
//! closest points (the paper's ideal sensor) placed in the local frame with the state of
//! their own time and held a little while ([`Obstacles::place`]); the OBSTACLE_DISTANCE scan
//! clustered into obstacles ([`crate::sensors::scan_obstacles`], the function `eval`
//! evaluates); and other vehicles from their telemetry ([`Obstacles::add_peers`]).

use crate::frames::frd_to_flu;
use crate::math::Vec3;
use crate::mission::Geo;
use crate::sensors::{ClusterParams, ObstacleId, ProximityReading, Scan, scan_obstacles};
use crate::vehicle::RigidBodyState;
use crate::wire::dialect::std_msgs as m;
use nalgebra::UnitQuaternion;
use std::collections::VecDeque;

/// Bound on obstacle readings waiting for their state and on obstacles placed.
pub const MAX_OBSTACLES: usize = 256;
/// States remembered to place late readings with.
const RECENT_STATES: usize = 16;

/// An OBSTACLE_DISTANCE_3D reading whose state has not arrived yet.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pending {
    boot_ms: u32,
    id: u16,
    /// Closest point from the vehicle, body FLU (m).
    body_m: Vec3,
    max_distance_m: f64,
}

/// The newest reading of one obstacle, placed in the local frame.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Placed {
    id: u16,
    boot_ms: u32,
    /// Closest point, local ENU (m).
    point_m: Vec3,
    max_distance_m: f64,
}

/// Another vehicle as its telemetry (GLOBAL_POSITION_INT) shows it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Peer {
    system_id: u8,
    geo: Geo,
    rx_s: f64,
}

/// A state the bridge had, to place readings of its time with.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pose {
    boot_ms: u32,
    position_m: Vec3,
    attitude: UnitQuaternion<f64>,
}

/// The obstacle picture of one vehicle.
#[derive(Debug, Clone, Default)]
pub(super) struct Obstacles {
    /// What the APF sees now.
    pub(super) readings: Vec<ProximityReading>,
    /// When the proximity sensor last spoke (bridge time, s).
    pub(super) rx_s: Option<f64>,
    /// The autopilot's time (time_boot_ms of the first state after it) when the sensor last spoke:
    /// in lockstep faster than real time the bridge's clock runs slow against the vehicle's,
    /// and a sensor silent for 0.5 s of wall time has been silent for 5 s of flight at 10x.
    pub(super) rx_boot_ms: Option<u32>,
    /// The sensor spoke since the last state arrived.
    pub(super) heard_since_state: bool,
    /// Readings dropped because more than [`MAX_OBSTACLES`] were waiting or placed.
    pub(super) dropped: u64,
    pending: Vec<Pending>,
    placed: Vec<Placed>,
    recent: VecDeque<Pose>,
    peers: Vec<Peer>,
}

/// OBSTACLE_DISTANCE as a [`Scan`]: `increment_f` when non-zero, else `increment`.
fn scan_of(d: &m::OBSTACLE_DISTANCE_DATA) -> Scan {
    let inc = if d.increment_f != 0.0 { f64::from(d.increment_f) } else { f64::from(d.increment) };
    Scan {
        distances_cm: d.distances,
        increment_deg: if inc.is_finite() && inc.abs() > 0.0 { inc } else { 5.0 },
        angle_offset_deg: if d.angle_offset.is_finite() { f64::from(d.angle_offset) } else { 0.0 },
        min_distance_cm: d.min_distance,
        max_distance_cm: d.max_distance,
    }
}

impl Obstacles {
    /// Forgets everything but the sensor's last wall time (an autopilot reboot).
    pub(super) fn clear(&mut self) {
        self.rx_boot_ms = None;
        self.heard_since_state = false;
        self.pending.clear();
        self.placed.clear();
        self.recent.clear();
    }

    /// An OBSTACLE_DISTANCE scan at `now_s`, clustered about the state `at` (its obstacles
    /// replace the last ones) when given; either way the sensor is alive.
    pub(super) fn on_scan(
        &mut self,
        d: &m::OBSTACLE_DISTANCE_DATA,
        at: Option<&RigidBodyState>,
        range_m: f64,
        now_s: f64,
    ) {
        if let Some(s) = at {
            let yaw = s.attitude.euler_angles().2;
            let frame_yaw = if d.frame == m::MavFrame::MAV_FRAME_BODY_FRD { yaw } else { std::f64::consts::FRAC_PI_2 };
            scan_obstacles(
                &scan_of(d),
                &s.position_m,
                frame_yaw,
                &ClusterParams::default(),
                range_m,
                &mut self.readings,
            );
        }
        self.rx_s = Some(now_s);
    }

    /// An OBSTACLE_DISTANCE_3D at `now_s`: kept until the state of the same time_boot_ms
    /// arrives (ArduPilot's batch rule); a duplicate replaces its copy.
    pub(super) fn on_closest_point(&mut self, d: &m::OBSTACLE_DISTANCE_3D_DATA, now_s: f64) {
        self.rx_s = Some(now_s);
        let body = frd_to_flu(&Vec3::new(f64::from(d.x), f64::from(d.y), f64::from(d.z)));
        if d.frame != m::MavFrame::MAV_FRAME_BODY_FRD
            || !body.iter().all(|x| x.is_finite())
            || !d.max_distance.is_finite()
        {
            return;
        }
        self.pending.retain(|p| !(p.boot_ms == d.time_boot_ms && p.id == d.obstacle_id));
        if self.pending.len() >= MAX_OBSTACLES {
            self.pending.remove(0);
            self.dropped += 1;
        }
        self.pending.push(Pending {
            boot_ms: d.time_boot_ms,
            id: d.obstacle_id,
            body_m: body,
            max_distance_m: f64::from(d.max_distance),
        });
    }

    /// The closest-point obstacles at time `boot_ms` for a vehicle at `p` with attitude `q`:
    /// every reading not newer than this state is placed in the local frame (with the state
    /// of its own time when that is known), the newest reading per obstacle is kept for
    /// `hold_s`, and those within their sensor's range of the vehicle now are what the APF
    /// sees.
    pub(super) fn place(&mut self, boot_ms: u32, p: Vec3, q: UnitQuaternion<f64>, hold_s: f64) {
        if self.recent.len() >= RECENT_STATES {
            self.recent.pop_front();
        }
        self.recent.push_back(Pose { boot_ms, position_m: p, attitude: q });
        let hold_ms = (hold_s * 1000.0).round() as u32;
        let (recent, placed, dropped) = (&self.recent, &mut self.placed, &mut self.dropped);
        self.pending.retain(|r| {
            if r.boot_ms > boot_ms {
                // A reading ahead of its (late) state: kept for that state, within reason.
                return r.boot_ms - boot_ms <= 1000;
            }
            if boot_ms - r.boot_ms > hold_ms {
                return false;
            }
            let (pt, qt) =
                recent.iter().rev().find(|s| s.boot_ms == r.boot_ms).map_or((p, q), |s| (s.position_m, s.attitude));
            let w = qt * r.body_m;
            let point = Vec3::new(pt.x + w.x, pt.y + w.y, pt.z);
            let new = Placed { id: r.id, boot_ms: r.boot_ms, point_m: point, max_distance_m: r.max_distance_m };
            match placed.iter_mut().find(|x| x.id == r.id) {
                Some(x) if x.boot_ms > r.boot_ms => {}
                Some(x) => *x = new,
                None => {
                    if placed.len() >= MAX_OBSTACLES {
                        placed.remove(0);
                        *dropped += 1;
                    }
                    placed.push(new);
                }
            }
            false
        });
        self.placed.retain(|x| boot_ms.saturating_sub(x.boot_ms) <= hold_ms);
        self.readings.clear();
        for o in &self.placed {
            let dist = (o.point_m.xy() - p.xy()).norm();
            if dist.is_finite() && dist <= o.max_distance_m {
                self.readings.push(ProximityReading {
                    id: ObstacleId::Sensed(usize::from(o.id)),
                    closest_point_m: Vec3::new(o.point_m.x, o.point_m.y, p.z),
                    horizontal_distance_m: dist,
                    surface_radius_m: f64::INFINITY,
                });
            }
        }
    }

    /// Another vehicle's GLOBAL_POSITION_INT at `now_s`.
    pub(super) fn on_peer(&mut self, system_id: u8, g: &m::GLOBAL_POSITION_INT_DATA, now_s: f64) {
        let geo =
            Geo { lat_deg: f64::from(g.lat) * 1e-7, lon_deg: f64::from(g.lon) * 1e-7, alt_m: f64::from(g.alt) * 1e-3 };
        self.peers.retain(|p| p.system_id != system_id);
        self.peers.push(Peer { system_id, geo, rx_s: now_s });
    }

    /// Other vehicles from telemetry (fresh within `stale_s`), as circles of `radius_m`
    /// about the autopilot's `home`, added to the readings within `range_m` unless a sensed
    /// obstacle is already where they are.
    pub(super) fn add_peers(
        &mut self,
        st: &RigidBodyState,
        home: (Geo, Vec3),
        radius_m: f64,
        range_m: f64,
        stale_s: f64,
        now_s: f64,
    ) {
        let (geo, home) = home;
        let r = radius_m;
        for peer in &self.peers {
            if now_s - peer.rx_s > stale_s {
                continue;
            }
            let c = home + geo.local_of(&peer.geo);
            let d = Vec3::new(st.position_m.x - c.x, st.position_m.y - c.y, 0.0);
            let dist = (d.norm() - r).max(0.0);
            if dist > range_m || d.norm() < 1e-9 {
                continue;
            }
            let closest = Vec3::new(c.x, c.y, st.position_m.z) + d / d.norm() * r;
            if self.readings.iter().any(|o| (o.closest_point_m - closest).xy().norm() < r + 0.2) {
                continue; // the sensor sees it already
            }
            self.readings.push(ProximityReading {
                id: ObstacleId::Vehicle(usize::from(peer.system_id)),
                closest_point_m: closest,
                horizontal_distance_m: dist,
                surface_radius_m: r,
            });
        }
    }

    /// The nearest obstacle's horizontal distance (m), or infinity.
    pub(super) fn nearest_m(&self) -> f64 {
        self.readings.iter().map(|r| r.horizontal_distance_m).fold(f64::INFINITY, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(boot_ms: u32, id: u16, x_frd: f32) -> m::OBSTACLE_DISTANCE_3D_DATA {
        m::OBSTACLE_DISTANCE_3D_DATA {
            time_boot_ms: boot_ms,
            x: x_frd,
            y: 0.0,
            z: 0.0,
            min_distance: 0.0,
            max_distance: 2.0,
            obstacle_id: id,
            sensor_type: m::MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
            frame: m::MavFrame::MAV_FRAME_BODY_FRD,
        }
    }

    #[test]
    fn a_reading_is_placed_with_the_state_of_its_own_time_and_held_then_dropped() {
        let mut o = Obstacles::default();
        let q = UnitQuaternion::identity();
        // GIVEN a state at t = 100 ms at the origin and a reading 1 m ahead at that time
        o.place(100, Vec3::zeros(), q, 0.1);
        o.on_closest_point(&reading(100, 7, 1.0), 0.0);
        // WHEN the next state (the vehicle moved 0.5 m east) places it
        o.place(120, Vec3::new(0.5, 0.0, 0.0), q, 0.1);
        // THEN it stands where it was seen from: 1 m east of the origin, 0.5 m from here.
        assert_eq!(o.readings.len(), 1);
        assert!((o.readings[0].closest_point_m.x - 1.0).abs() < 1e-12);
        assert!((o.readings[0].horizontal_distance_m - 0.5).abs() < 1e-12);
        // Held for 0.1 s of state time without a newer reading, then gone.
        o.place(200, Vec3::new(0.5, 0.0, 0.0), q, 0.1);
        assert_eq!(o.readings.len(), 1);
        o.place(220, Vec3::new(0.5, 0.0, 0.0), q, 0.1);
        assert!(o.readings.is_empty());
    }

    #[test]
    fn readings_are_bounded_and_a_bad_frame_is_ignored() {
        let mut o = Obstacles::default();
        for k in 0..300u16 {
            o.on_closest_point(&reading(10, k, 1.0), 0.0);
        }
        assert_eq!(o.dropped, 300 - MAX_OBSTACLES as u64);
        let mut bad = reading(10, 1, 1.0);
        bad.frame = m::MavFrame::MAV_FRAME_LOCAL_NED;
        let before = o.pending.len();
        o.on_closest_point(&bad, 0.0);
        assert_eq!(o.pending.len(), before);
        assert_eq!(o.rx_s, Some(0.0), "the sensor is alive either way");
    }
}
