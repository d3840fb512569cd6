//! Telemetry: PX4's default streams per link (onboard and GCS rates from PX4's
//! `mavlink_main.cpp`, SITL's raised GCS rates), changed by SET_MESSAGE_INTERVAL, and the
//! builders of every message the simulator sends. Rates above the 50 Hz control rate are
//! sent once per control period.

use super::messages::Event;
use crate::estimate::Estimate;
use crate::math::Vec3;
use crate::mission::Geo;
use crate::rng::ComponentRng;
use crate::sensors::{ScanConfig, scan};
use crate::sim::Sim;
use crate::wire::Msg;
use crate::wire::Px4Mode;
use crate::wire::dialect::std_msgs as m;

use crate::wire::ids as id;

mod build;
pub(super) use build::{View, build};

/// What telemetry reports of an autopilot, as the autopilot sees itself now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Status {
    /// Flight mode.
    pub(super) mode: Px4Mode,
    /// HEARTBEAT.base_mode.
    pub(super) base_mode: m::MavModeFlag,
    /// HEARTBEAT.system_status.
    pub(super) system_status: m::MavState,
    /// Pre-arm checks pass (SYS_STATUS PREARM_CHECK health bit).
    pub(super) armable: bool,
    /// Home, world ENU (m).
    pub(super) home: Vec3,
    /// MISSION_CURRENT.seq, .total and .mission_state.
    pub(super) mission_current: u16,
    pub(super) mission_count: u16,
    pub(super) mission_state: m::MissionState,
    /// EXTENDED_SYS_STATE.landed_state.
    pub(super) landed_state: m::MavLandedState,
    /// VFR_HUD throttle, 0..1.
    pub(super) throttle: f64,
    /// Battery (millivolts, percent).
    pub(super) battery: (u16, i8),
    /// Range noise of the simulated proximity sensor (m, 1 sigma).
    pub(super) proximity_noise_m: f64,
    /// The proximity sensor has failed (injected): OBSTACLE_DISTANCE(_3D) and DISTANCE_SENSOR
    /// are not sent.
    pub(super) proximity_failed: bool,
    /// The geofence: `None` when not in force, else whether the vehicle is inside it.
    pub(super) geofence: Option<bool>,
    /// Opaque ids of the mission, fence and rally lists (MISSION_CURRENT).
    pub(super) list_ids: [u32; 3],
}

/// (message id, onboard-link default Hz, GCS-link default Hz).
const DEFAULTS: [(u32, f32, f32); 18] = [
    (id::HEARTBEAT, 1.0, 1.0),
    (id::SYS_STATUS, 5.0, 1.0),
    (id::SYSTEM_TIME, 1.0, 1.0),
    (id::GPS_RAW_INT, 10.0, 5.0),
    (id::ATTITUDE, 100.0, 50.0),
    (id::ATTITUDE_QUATERNION, 50.0, 50.0),
    (id::LOCAL_POSITION_NED, 30.0, 50.0),
    (id::GLOBAL_POSITION_INT, 50.0, 50.0),
    (id::MISSION_CURRENT, 1.0, 1.0),
    (id::VFR_HUD, 10.0, 4.0),
    (id::DISTANCE_SENSOR, 0.0, 0.0),
    (id::BATTERY_STATUS, 0.5, 0.5),
    (id::HOME_POSITION, 0.5, 0.5),
    (id::EXTENDED_SYS_STATE, 5.0, 1.0),
    // "At the control rate by default" on the onboard link (issue #5); PX4 re-streams 10 Hz.
    (id::OBSTACLE_DISTANCE, 50.0, 1.0),
    (id::OBSTACLE_DISTANCE_3D, 0.0, 0.0),
    (id::FIELDPILOT_GROUND_TRUTH, 0.0, 0.0),
    // Last in the period: a companion computer that answers on ODOMETRY has every other
    // message of the same tick (obstacles included) already (see `bridge`).
    (id::ODOMETRY, 30.0, 0.0),
];

/// True for ids SET_MESSAGE_INTERVAL can change.
pub(super) fn streamable(msg_id: u32) -> bool {
    DEFAULTS.iter().any(|d| d.0 == msg_id)
}

#[derive(Debug, Clone)]
struct Stream {
    id: u32,
    default_hz: f32,
    interval_s: f64,
    /// Next due time in integer µs of simulated time: a sum of f64 intervals drifts, and
    /// after ~4300 s a 50 Hz stream skipped a control period (a 12-hour soak showed every
    /// vehicle's lockstep waiting for a setpoint to an ODOMETRY that was never sent).
    next_us: i64,
}

/// The streams of one link.
#[derive(Debug, Clone)]
pub(super) struct Streams {
    s: Vec<Stream>,
}

fn interval(hz: f32) -> f64 {
    if hz > 0.0 { 1.0 / f64::from(hz) } else { f64::INFINITY }
}

impl Streams {
    fn with(pick: impl Fn(&(u32, f32, f32)) -> f32) -> Self {
        Self {
            s: DEFAULTS
                .iter()
                .map(|d| Stream { id: d.0, default_hz: pick(d), interval_s: interval(pick(d)), next_us: 0 })
                .collect(),
        }
    }

    pub(super) fn onboard() -> Self {
        Self::with(|d| d.1)
    }

    pub(super) fn gcs() -> Self {
        Self::with(|d| d.2)
    }

    /// SET_MESSAGE_INTERVAL semantics: µs > 0 sets, 0 restores the default, −1 stops.
    pub(super) fn set_interval(&mut self, msg_id: u32, interval_us: f32, now_s: f64) {
        if let Some(st) = self.s.iter_mut().find(|s| s.id == msg_id) {
            st.interval_s = if interval_us < 0.0 {
                f64::INFINITY
            } else if interval_us == 0.0 {
                interval(st.default_hz)
            } else {
                f64::from(interval_us) * 1e-6
            };
            st.next_us = micros(now_s);
        }
    }

    /// Ids due at `now_s` (and schedules their next time).
    fn due(&mut self, now_s: f64, out: &mut Vec<u32>) {
        out.clear();
        for st in &mut self.s {
            let now_us = micros(now_s);
            if st.interval_s.is_finite() && now_us >= st.next_us {
                out.push(st.id);
                let iv = micros(st.interval_s).max(1);
                st.next_us = if now_us - st.next_us > iv { now_us + iv } else { st.next_us + iv };
            }
        }
    }
}

/// Seconds to whole microseconds (saturating; the times here are at most days).
fn micros(t_s: f64) -> i64 {
    (t_s * 1e6).round() as i64
}

pub(super) struct Ctx<'a> {
    pub origin: Geo,
    pub unix_boot_us: u64,
    pub time_s: f64,
    pub scan: &'a ScanConfig,
}

/// Vehicle `i` as its telemetry reads it: its status, the simulation, its estimate.
pub(super) struct Vehicle<'a> {
    pub status: &'a Status,
    pub i: usize,
    pub sim: &'a Sim,
    pub est: &'a Estimate,
}

/// Appends the telemetry due now on both links of vehicle `v`.
pub(super) fn due(
    streams: &mut [Streams; 2],
    mission_dirty: &mut bool,
    v: &Vehicle,
    ctx: &Ctx,
    rng: &mut ComponentRng,
    ev: &mut Vec<Event>,
) {
    let &Vehicle { status: p, i, sim, est } = v;
    let mut ids = Vec::new();
    let mut obstacle: Option<Vec<Msg>> = None;
    let noise = p.proximity_noise_m;
    for (kind, streams) in streams.iter_mut().enumerate() {
        streams.due(ctx.time_s, &mut ids);
        if *mission_dirty && !ids.contains(&id::MISSION_CURRENT) {
            ids.push(id::MISSION_CURRENT);
        }
        if p.proximity_failed {
            ids.retain(|&mid| !is_proximity(mid));
        }
        for &mid in &ids {
            let msgs = if mid == id::OBSTACLE_DISTANCE {
                // One scan per period, shared by both links.
                obstacle.get_or_insert_with(|| vec![obstacle_distance(i, sim, ctx, noise, rng)]).clone()
            } else {
                build(mid, &View::new(p, i, sim, est, ctx.origin, ctx.unix_boot_us, ctx.time_s)).unwrap_or_default()
            };
            for msg in msgs {
                ev.push(Event::Send { link: 2 * i + kind, msg });
            }
        }
    }
    *mission_dirty = false;
}

/// The messages of the proximity sensor (silenced by an injected sensor failure).
pub(super) fn is_proximity(msg_id: u32) -> bool {
    matches!(msg_id, id::OBSTACLE_DISTANCE | id::OBSTACLE_DISTANCE_3D | id::DISTANCE_SENSOR)
}

fn heading_cdeg(yaw_ned: f64) -> u16 {
    let d = yaw_ned.to_degrees().rem_euclid(360.0);
    ((d * 100.0).round() as u32 % 36000) as u16
}

fn deg_e7(d: f64) -> i32 {
    (d * 1e7).round() as i32
}

pub(super) fn obstacle_distance(i: usize, sim: &Sim, ctx: &Ctx, noise: f64, rng: &mut ComponentRng) -> Msg {
    let v = &sim.vehicles()[i];
    let st = v.state();
    let mut others = Vec::new();
    sim.others_2d(i, &mut others);
    let cfg = ScanConfig { noise_std_m: noise, ..ctx.scan.clone() };
    let yaw = st.attitude.euler_angles().2;
    let sc = scan(sim.world(), &st.position_m, yaw, &others, &cfg, rng);
    Msg::Std(m::MavMessage::OBSTACLE_DISTANCE(m::OBSTACLE_DISTANCE_DATA {
        time_usec: (ctx.time_s * 1e6).round() as u64,
        distances: sc.distances_cm,
        min_distance: sc.min_distance_cm,
        max_distance: sc.max_distance_cm,
        sensor_type: m::MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
        increment: sc.increment_deg.round() as u8,
        increment_f: sc.increment_deg as f32,
        angle_offset: sc.angle_offset_deg as f32,
        frame: m::MavFrame::MAV_FRAME_BODY_FRD,
    }))
}

/// OBSTACLE_DISTANCE_3D's `obstacle_id` of a reading: the world's static obstacles numbered
/// in file order — cylinders, then boxes, then prisms — from 0, other vehicles 1000 + their
/// index, a non-convex prism's other near faces and corners 2000 + 100 × its prism index +
/// the part; UINT16_MAX (unknown) past those ranges and for sensed clusters.
fn obstacle_id(id: crate::sensors::ObstacleId, w: &crate::world::World) -> u16 {
    use crate::sensors::ObstacleId as O;
    let k = match id {
        O::Cylinder(k) => k,
        O::Box(k) => w.cylinders.len() + k,
        O::Prism(k) => w.cylinders.len() + w.boxes.len() + k,
        O::Vehicle(k) => return u16::try_from(1000 + k).unwrap_or(u16::MAX),
        O::PrismPart(k, part) if part < 100 => return u16::try_from(2000 + 100 * k + part).unwrap_or(u16::MAX),
        O::PrismPart(..) => return u16::MAX,
        O::Sensed(_) => return u16::MAX,
    };
    if k < 1000 { k as u16 } else { u16::MAX }
}

#[cfg(test)]
mod realism_tests {
    use crate::estimate::{EstimateParams, EstimatePreset};
    use crate::sim::Realism;
    use crate::sitl::{Sitl, SitlConfig};
    use crate::vehicle::{Quadrotor, VehicleParams};
    use crate::wire::Msg;
    use crate::wire::dialect::{own, std_msgs as m};
    use crate::world::{VehicleSpec, World};

    fn sitl(realism: Realism) -> Sitl {
        let v = VehicleSpec {
            name: "a".into(),
            start_m: [0.0, 0.0, 2.5],
            start_yaw_rad: 0.0,
            target_m: [0.0, 0.0, 2.5],
            target_yaw_rad: 0.0,
        };
        let mut c = SitlConfig::new(World::new("t", vec![v], vec![]), Quadrotor::new(VehicleParams::cf2x()));
        c.realism = realism;
        c.start_on_ground = false;
        Sitl::try_new(c).unwrap()
    }

    /// (ODOMETRY, GROUND_TRUTH) of the onboard link after `ticks` steps (both streamed).
    fn run(s: &mut Sitl, ticks: usize) -> (m::ODOMETRY_DATA, own::FIELDPILOT_GROUND_TRUTH_DATA) {
        let mut out = Vec::new();
        let (mut odo, mut gt) = (None, None);
        for _ in 0..ticks {
            s.step(&mut out);
            for o in out.drain(..).filter(|o| o.link == 0) {
                match o.msg {
                    Msg::Std(m::MavMessage::ODOMETRY(x)) => odo = Some(x),
                    Msg::Own(own::MavMessage::FIELDPILOT_GROUND_TRUTH(x)) => gt = Some(x),
                    _ => {}
                }
            }
        }
        (odo.expect("ODOMETRY"), gt.expect("GROUND_TRUTH"))
    }

    fn stream_truth(s: &mut Sitl) {
        let mut out = Vec::new();
        // Both every period, so the last of each is of the same tick.
        for id in [crate::wire::ids::FIELDPILOT_GROUND_TRUTH, crate::wire::ids::ODOMETRY] {
            s.pilots[0].streams[0].set_interval(id, 20_000.0, 0.0);
        }
        s.step(&mut out);
    }

    #[test]
    fn the_sim_sends_its_estimate_with_its_covariance_and_the_truth_apart() {
        // GIVEN the truth: ODOMETRY is the ground truth and carries no covariance (NaN first)
        let mut t = sitl(Realism::OFF);
        stream_truth(&mut t);
        let (odo, gt) = run(&mut t, 60);
        assert!(odo.pose_covariance[0].is_nan());
        assert_eq!([odo.x, odo.y, odo.z], gt.position);
        // WHEN the sim flies on PX4 SIH's estimate
        let mut e = sitl(Realism { estimate: EstimateParams::preset(EstimatePreset::Px4Sih), wind: None });
        stream_truth(&mut e);
        let (odo, gt) = run(&mut e, 60);
        // THEN ODOMETRY is the estimate, a few cm to decimetres off the truth, with the filter's
        // variance on the diagonals (x north, y east, z down; about σ² of the 0.2 m fixes
        // filtered), GPS+INS as its estimator
        let off = ((odo.x - gt.position[0]).powi(2) + (odo.y - gt.position[1]).powi(2)).sqrt();
        assert!(off > 1e-4 && off < 0.5, "estimate {off} m off");
        let (vx, vy, vz) = (odo.pose_covariance[0], odo.pose_covariance[6], odo.pose_covariance[11]);
        assert!(vx > 1e-4 && vx < 0.04 && (vx - vy).abs() < 1e-6 && vz > 0.0, "{vx} {vy} {vz}");
        assert_eq!(odo.pose_covariance[1], 0.0);
        assert_eq!(odo.estimator_type, m::MavEstimatorType::MAV_ESTIMATOR_TYPE_GPS_INS);
    }

    #[test]
    fn sih_wind_parameters_start_a_wind_that_pushes_the_vehicle() {
        // PX4 SIH's SIH_WIND_E = 2: the wind blows from the east, the hovering vehicle drifts west.
        let mut s = sitl(Realism::OFF);
        assert_eq!(s.pilots[0].params.get("SIH_WIND_E"), 0.0);
        assert!(s.pilots[0].params.set("SIH_WIND_E", 2.0).is_ok());
        assert!(s.pilots[0].params.set("SIM_GUST", 0.0).is_ok());
        let mut out = Vec::new();
        s.step(&mut out);
        assert_eq!(s.sim().wind(0).map(|w| (w.speed_mps, w.from_deg)), Some((2.0, 90.0)));
        assert!((s.sim().air_velocity(0) - crate::math::Vec3::new(-2.0, 0.0, 0.0)).norm() < 1e-12);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regress_7_an_f64_schedule_skipped_a_50_hz_period_after_4300_s() {
        // Times as the sim computes them (physics steps × 2 ms); before the integer schedule
        // a 50 Hz stream skipped a period after about 4300 s.
        let mut st = Streams::onboard();
        st.set_interval(id::ODOMETRY, 20_000.0, 0.0);
        let mut ids = Vec::new();
        let mut missed = 0u64;
        for k in 0..(86_400 * 50u64) {
            let now = (k * 10) as f64 * 0.002;
            st.due(now, &mut ids);
            missed += u64::from(!ids.contains(&id::ODOMETRY));
        }
        assert_eq!(missed, 0);
        // 30 Hz on 50 Hz ticks: 30 per simulated second on average.
        let mut st = Streams::onboard();
        st.set_interval(id::ODOMETRY, 1e6 / 30.0, 0.0);
        let n = (0..50 * 600u64)
            .filter(|k| {
                st.due((k * 10) as f64 * 0.002, &mut ids);
                ids.contains(&id::ODOMETRY)
            })
            .count();
        assert!((n as i64 - 30 * 600).abs() <= 1, "{n}");
    }
}
