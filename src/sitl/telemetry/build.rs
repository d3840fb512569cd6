//! The builders of every message the simulator streams or is asked for, one function per
//! message, each reading what it needs of a [`View`]: the vehicle's estimate (what the
//! autopilot believes, issue #28) in MAVLink's frames and units, and the truth the proximity
//! sensors and FIELDPILOT_GROUND_TRUTH measure.

use super::{Status, deg_e7, heading_cdeg, obstacle_id};
use crate::estimate::Estimate;
use crate::frames::{attitude_enu_flu_to_ned_frd, enu_to_ned, flu_to_frd};
use crate::math::{Vec3, euler_zyx};
use crate::mission::Geo;
use crate::sensors::{ScanConfig, ideal_proximity, scan};
use crate::sim::{Sim, SimVehicle};
use crate::vehicle::RigidBodyState;
use crate::wire::dialect::{own, std_msgs as m};
use crate::wire::ids as id;
use crate::wire::{Msg, Px4Mode};
use nalgebra::UnitQuaternion;

/// Vehicle `i` now, as every message reports it.
#[derive(Clone, Copy)]
pub(in crate::sitl) struct View<'a> {
    p: &'a Status,
    i: usize,
    sim: &'a Sim,
    est: &'a Estimate,
    /// Simulated time (s) and the wall clock at boot (µs since the Unix epoch).
    t: f64,
    unix_boot_us: u64,
    v: &'a SimVehicle,
    /// The true state; `st` the estimated one.
    truth: &'a RigidBodyState,
    st: &'a RigidBodyState,
    boot_ms: u32,
    /// The estimate relative to home (ENU), in NED, its velocity in NED.
    rel: Vec3,
    ned: Vec3,
    v_ned: Vec3,
    /// Attitude NED → FRD, its Euler angles, FRD body rates, the same as MAVLink's floats.
    q: UnitQuaternion<f64>,
    roll: f64,
    pitch: f64,
    yaw: f64,
    rates: Vec3,
    qv: [f32; 4],
    /// The estimate and home, geodetic.
    geo: Geo,
    home_geo: Geo,
}

impl<'a> View<'a> {
    /// Vehicle `i` of `sim` with autopilot status `p` and estimate `est` at time `t`.
    pub(in crate::sitl) fn new(
        p: &'a Status,
        i: usize,
        sim: &'a Sim,
        est: &'a Estimate,
        origin: Geo,
        unix_boot_us: u64,
        t: f64,
    ) -> Self {
        let v = &sim.vehicles()[i];
        let st = &est.state;
        let rel = st.position_m - p.home;
        let q = attitude_enu_flu_to_ned_frd(&st.attitude);
        let (roll, pitch, yaw) = euler_zyx(&q);
        Self {
            p,
            i,
            sim,
            est,
            t,
            unix_boot_us,
            v,
            truth: v.state(),
            st,
            boot_ms: (t * 1000.0).round() as u32,
            rel,
            ned: enu_to_ned(&rel),
            v_ned: enu_to_ned(&st.velocity_mps),
            q,
            roll,
            pitch,
            yaw,
            rates: flu_to_frd(&st.body_rate_radps),
            qv: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
            geo: origin.offset(&st.position_m),
            home_geo: origin.offset(&p.home),
        }
    }
}

/// Message `msg_id` for `view` (several for OBSTACLE_DISTANCE_3D and DISTANCE_SENSOR), or
/// `None` for ids this simulator does not produce.
pub(in crate::sitl) fn build(msg_id: u32, view: &View) -> Option<Vec<Msg>> {
    match msg_id {
        id::HEARTBEAT => heartbeat(view),
        id::SYS_STATUS => sys_status(view),
        id::SYSTEM_TIME => system_time(view),
        id::GPS_RAW_INT => gps_raw_int(view),
        id::ATTITUDE => attitude(view),
        id::ATTITUDE_QUATERNION => attitude_quaternion(view),
        id::LOCAL_POSITION_NED => local_position_ned(view),
        id::ODOMETRY => odometry(view),
        id::GLOBAL_POSITION_INT => global_position_int(view),
        id::MISSION_CURRENT => mission_current(view),
        id::VFR_HUD => vfr_hud(view),
        id::BATTERY_STATUS => battery_status(view),
        id::AUTOPILOT_VERSION => autopilot_version(view),
        id::HOME_POSITION => home_position(view),
        id::EXTENDED_SYS_STATE => extended_sys_state(view),
        id::OBSTACLE_DISTANCE_3D => obstacle_distance_3d(view),
        id::DISTANCE_SENSOR => distance_sensor(view),
        id::FIELDPILOT_GROUND_TRUTH => fieldpilot_ground_truth(view),
        _ => None,
    }
}

fn one(x: m::MavMessage) -> Option<Vec<Msg>> {
    Some(vec![Msg::Std(x)])
}

/// HEARTBEAT.
fn heartbeat(view: &View) -> Option<Vec<Msg>> {
    let View { p, .. } = *view;
    Some(vec![crate::wire::messages::px4_heartbeat(p.mode.custom_mode(), p.base_mode, p.system_status)])
}

/// SYS_STATUS.
fn sys_status(view: &View) -> Option<Vec<Msg>> {
    let View { p, .. } = *view;
    use m::MavSysStatusSensor as S;
    let sensors = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | S::MAV_SYS_STATUS_SENSOR_3D_MAG
        | S::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | S::MAV_SYS_STATUS_SENSOR_GPS
        | S::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
        | S::MAV_SYS_STATUS_SENSOR_YAW_POSITION
        | S::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        | S::MAV_SYS_STATUS_SENSOR_BATTERY
        | S::MAV_SYS_STATUS_SENSOR_PROXIMITY
        | S::MAV_SYS_STATUS_PREARM_CHECK;
    // PX4 (`streams/SYS_STATUS.hpp`) sets no GEOFENCE bit and no EXTENSION_USED. The
    // GEOFENCE health bit is set here unless the fence is breached, and present and
    // enabled while a fence is in force: MAVProxy's fence module reports "fence
    // breach" whenever that health bit is clear.
    let fence = p.geofence.map_or(S::empty(), |_| S::MAV_SYS_STATUS_GEOFENCE);
    let mut health = sensors;
    if p.geofence != Some(false) {
        health |= S::MAV_SYS_STATUS_GEOFENCE;
    }
    if !p.armable {
        health.remove(S::MAV_SYS_STATUS_PREARM_CHECK | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS);
    }
    let (mv, pct) = p.battery;
    one(m::MavMessage::SYS_STATUS(m::SYS_STATUS_DATA {
        onboard_control_sensors_present: sensors | fence,
        onboard_control_sensors_enabled: sensors | fence,
        onboard_control_sensors_health: health,
        load: 0,
        voltage_battery: mv,
        current_battery: -1,
        drop_rate_comm: 0,
        errors_comm: 0,
        errors_count1: 0,
        errors_count2: 0,
        errors_count3: 0,
        errors_count4: 0,
        battery_remaining: pct,
        onboard_control_sensors_present_extended: m::MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_enabled_extended: m::MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_health_extended: m::MavSysStatusSensorExtended::empty(),
    }))
}

/// SYSTEM_TIME.
fn system_time(view: &View) -> Option<Vec<Msg>> {
    let View { t, unix_boot_us, boot_ms, .. } = *view;
    one(m::MavMessage::SYSTEM_TIME(m::SYSTEM_TIME_DATA {
        time_unix_usec: unix_boot_us + (t * 1e6).round() as u64,
        time_boot_ms: boot_ms,
    }))
}

/// GPS_RAW_INT.
fn gps_raw_int(view: &View) -> Option<Vec<Msg>> {
    let View { t, st, v_ned, geo, .. } = *view;
    one(m::MavMessage::GPS_RAW_INT(m::GPS_RAW_INT_DATA {
        time_usec: (t * 1e6).round() as u64,
        lat: deg_e7(geo.lat_deg),
        lon: deg_e7(geo.lon_deg),
        alt: (geo.alt_m * 1000.0).round() as i32,
        eph: 50,
        epv: 80,
        vel: (st.velocity_mps.xy().norm() * 100.0).round() as u16,
        cog: heading_cdeg(v_ned.y.atan2(v_ned.x)),
        fix_type: m::GpsFixType::GPS_FIX_TYPE_3D_FIX,
        satellites_visible: 12,
        alt_ellipsoid: (geo.alt_m * 1000.0).round() as i32,
        h_acc: 300,
        v_acc: 500,
        vel_acc: 100,
        hdg_acc: 0,
        yaw: 0,
    }))
}

/// ATTITUDE.
fn attitude(view: &View) -> Option<Vec<Msg>> {
    let View { boot_ms, roll, pitch, yaw, rates, .. } = *view;
    one(m::MavMessage::ATTITUDE(m::ATTITUDE_DATA {
        time_boot_ms: boot_ms,
        roll: roll as f32,
        pitch: pitch as f32,
        yaw: yaw as f32,
        rollspeed: rates.x as f32,
        pitchspeed: rates.y as f32,
        yawspeed: rates.z as f32,
    }))
}

/// ATTITUDE_QUATERNION.
fn attitude_quaternion(view: &View) -> Option<Vec<Msg>> {
    let View { boot_ms, rates, qv, .. } = *view;
    one(m::MavMessage::ATTITUDE_QUATERNION(m::ATTITUDE_QUATERNION_DATA {
        time_boot_ms: boot_ms,
        q1: qv[0],
        q2: qv[1],
        q3: qv[2],
        q4: qv[3],
        rollspeed: rates.x as f32,
        pitchspeed: rates.y as f32,
        yawspeed: rates.z as f32,
        repr_offset_q: [0.0; 4],
    }))
}

/// LOCAL_POSITION_NED.
fn local_position_ned(view: &View) -> Option<Vec<Msg>> {
    let View { boot_ms, ned, v_ned, .. } = *view;
    one(m::MavMessage::LOCAL_POSITION_NED(m::LOCAL_POSITION_NED_DATA {
        time_boot_ms: boot_ms,
        x: ned.x as f32,
        y: ned.y as f32,
        z: ned.z as f32,
        vx: v_ned.x as f32,
        vy: v_ned.y as f32,
        vz: v_ned.z as f32,
    }))
}

/// ODOMETRY.
fn odometry(view: &View) -> Option<Vec<Msg>> {
    let View { est, t, ned, v_ned, q, rates, qv, .. } = *view;
    // Velocity in the child frame (body FRD), as PX4 sends it.
    let v_body = q.inverse() * v_ned;
    let mut msg = crate::wire::messages::odometry(
        (t * 1e6).round() as u64,
        [ned.x as f32, ned.y as f32, ned.z as f32],
        qv,
        [v_body.x as f32, v_body.y as f32, v_body.z as f32],
        [rates.x as f32, rates.y as f32, rates.z as f32],
    );
    if est.position_var_m2 != Vec3::zeros()
        && let Msg::Std(m::MavMessage::ODOMETRY(o)) = &mut msg
    {
        use crate::estimate::EstimatePreset as E;
        use m::MavEstimatorType as T;
        let kind = match est.source {
            E::Mocap => T::MAV_ESTIMATOR_TYPE_MOCAP,
            E::Px4Sih => T::MAV_ESTIMATOR_TYPE_GPS_INS,
            E::Uwb | E::Truth => T::MAV_ESTIMATOR_TYPE_UNKNOWN,
        };
        crate::wire::messages::odometry_covariance(
            o,
            enu_to_ned(&est.position_var_m2).abs(),
            enu_to_ned(&est.velocity_var_m2ps2).abs(),
            (est.attitude_var_rad2, est.rate_var_radps2),
            kind,
        );
    }
    Some(vec![msg])
}

/// GLOBAL_POSITION_INT.
fn global_position_int(view: &View) -> Option<Vec<Msg>> {
    let View { boot_ms, rel, v_ned, yaw, geo, .. } = *view;
    one(m::MavMessage::GLOBAL_POSITION_INT(m::GLOBAL_POSITION_INT_DATA {
        time_boot_ms: boot_ms,
        lat: deg_e7(geo.lat_deg),
        lon: deg_e7(geo.lon_deg),
        alt: (geo.alt_m * 1000.0).round() as i32,
        relative_alt: (rel.z * 1000.0).round() as i32,
        vx: (v_ned.x * 100.0).round() as i16,
        vy: (v_ned.y * 100.0).round() as i16,
        vz: (v_ned.z * 100.0).round() as i16,
        hdg: heading_cdeg(yaw),
    }))
}

/// MISSION_CURRENT.
fn mission_current(view: &View) -> Option<Vec<Msg>> {
    let View { p, .. } = *view;
    one(m::MavMessage::MISSION_CURRENT(m::MISSION_CURRENT_DATA {
        seq: p.mission_current,
        total: p.mission_count,
        mission_state: p.mission_state,
        mission_mode: u8::from(p.mode == Px4Mode::Mission),
        mission_id: p.list_ids[0],
        fence_id: p.list_ids[1],
        rally_points_id: p.list_ids[2],
    }))
}

/// VFR_HUD.
fn vfr_hud(view: &View) -> Option<Vec<Msg>> {
    let View { p, st, yaw, geo, .. } = *view;
    one(m::MavMessage::VFR_HUD(m::VFR_HUD_DATA {
        airspeed: st.velocity_mps.norm() as f32,
        groundspeed: st.velocity_mps.xy().norm() as f32,
        alt: geo.alt_m as f32,
        climb: st.velocity_mps.z as f32,
        heading: (f64::from(heading_cdeg(yaw)) / 100.0).round() as i16,
        throttle: (p.throttle * 100.0).round() as u16,
    }))
}

/// BATTERY_STATUS.
fn battery_status(view: &View) -> Option<Vec<Msg>> {
    let View { p, .. } = *view;
    let (mv, pct) = p.battery;
    let mut voltages = [u16::MAX; 10];
    voltages[0] = mv;
    one(m::MavMessage::BATTERY_STATUS(m::BATTERY_STATUS_DATA {
        current_consumed: -1,
        energy_consumed: -1,
        temperature: i16::MAX,
        voltages,
        current_battery: -1,
        id: 0,
        battery_function: m::MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
        mavtype: m::MavBatteryType::MAV_BATTERY_TYPE_LIPO,
        battery_remaining: pct,
        time_remaining: 0,
        charge_state: m::MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_OK,
        voltages_ext: [0; 4],
        mode: m::MavBatteryMode::MAV_BATTERY_MODE_UNKNOWN,
        fault_bitmask: m::MavBatteryFault::empty(),
    }))
}

/// AUTOPILOT_VERSION.
fn autopilot_version(view: &View) -> Option<Vec<Msg>> {
    let View { i, .. } = *view;
    use m::MavProtocolCapability as C;
    let caps = C::MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        | C::MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | C::MAV_PROTOCOL_CAPABILITY_MAVLINK2;
    let mut custom = [0u8; 8];
    custom[..8].copy_from_slice(b"fieldplt");
    one(m::MavMessage::AUTOPILOT_VERSION(m::AUTOPILOT_VERSION_DATA {
        capabilities: caps,
        uid: 0x4650_0000_0000_0000 | (i as u64 + 1),
        // 0.1.0, release (type byte 255), PX4's encoding.
        flight_sw_version: (1 << 16) | 255,
        middleware_sw_version: 0,
        os_sw_version: 0,
        board_version: 0,
        vendor_id: 0,
        product_id: 0,
        flight_custom_version: custom,
        middleware_custom_version: [0; 8],
        os_custom_version: [0; 8],
        uid2: [0; 18],
    }))
}

/// HOME_POSITION.
fn home_position(view: &View) -> Option<Vec<Msg>> {
    let View { t, home_geo, .. } = *view;
    one(m::MavMessage::HOME_POSITION(m::HOME_POSITION_DATA {
        latitude: deg_e7(home_geo.lat_deg),
        longitude: deg_e7(home_geo.lon_deg),
        altitude: (home_geo.alt_m * 1000.0).round() as i32,
        x: 0.0,
        y: 0.0,
        z: 0.0,
        q: [1.0, 0.0, 0.0, 0.0],
        approach_x: 0.0,
        approach_y: 0.0,
        approach_z: 0.0,
        time_usec: (t * 1e6).round() as u64,
    }))
}

/// EXTENDED_SYS_STATE.
fn extended_sys_state(view: &View) -> Option<Vec<Msg>> {
    let View { p, .. } = *view;
    one(m::MavMessage::EXTENDED_SYS_STATE(m::EXTENDED_SYS_STATE_DATA {
        vtol_state: m::MavVtolState::MAV_VTOL_STATE_UNDEFINED,
        landed_state: p.landed_state,
    }))
}

/// OBSTACLE_DISTANCE_3D.
fn obstacle_distance_3d(view: &View) -> Option<Vec<Msg>> {
    let View { i, sim, truth, boot_ms, .. } = *view;
    // The sensor measures from the true pose, in the body frame.
    let mut others = Vec::new();
    sim.others_2d(i, &mut others);
    let mut readings = Vec::new();
    ideal_proximity(sim.world(), &truth.position_m, &others, 2.0, &mut readings);
    let out = readings
        .iter()
        .map(|r| {
            let d_world = r.closest_point_m - truth.position_m;
            let d_body = flu_to_frd(&(truth.attitude.inverse() * d_world));
            let oid = obstacle_id(r.id, sim.world());
            Msg::Std(m::MavMessage::OBSTACLE_DISTANCE_3D(m::OBSTACLE_DISTANCE_3D_DATA {
                time_boot_ms: boot_ms,
                x: d_body.x as f32,
                y: d_body.y as f32,
                z: d_body.z as f32,
                min_distance: 0.0,
                max_distance: 2.0,
                obstacle_id: oid,
                sensor_type: m::MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
                frame: m::MavFrame::MAV_FRAME_BODY_FRD,
            }))
        })
        .collect();
    Some(out)
}

/// DISTANCE_SENSOR.
fn distance_sensor(view: &View) -> Option<Vec<Msg>> {
    let View { i, sim, truth, boot_ms, .. } = *view;
    // Eight rangefinders, 45° apart, each the closest return within ±22.5° of its
    // axis; orientation k = rotation yaw k·45° about body z (FRD, clockwise from
    // above: YAW_90 faces right).
    let mut others = Vec::new();
    sim.others_2d(i, &mut others);
    let yaw_enu = truth.attitude.euler_angles().2;
    let sc = scan(
        sim.world(),
        &truth.position_m,
        yaw_enu,
        &others,
        &ScanConfig::default(),
        &mut crate::rng::component_rng(0, "unused"),
    );
    use m::MavSensorOrientation as O;
    let orient = [
        O::MAV_SENSOR_ROTATION_NONE,
        O::MAV_SENSOR_ROTATION_YAW_45,
        O::MAV_SENSOR_ROTATION_YAW_90,
        O::MAV_SENSOR_ROTATION_YAW_135,
        O::MAV_SENSOR_ROTATION_YAW_180,
        O::MAV_SENSOR_ROTATION_YAW_225,
        O::MAV_SENSOR_ROTATION_YAW_270,
        O::MAV_SENSOR_ROTATION_YAW_315,
    ];
    let out = (0..8)
        .map(|k| {
            let centre = k * 9; // 9 sectors of 5° per 45°
            let d = (-4i32..=4)
                .filter_map(|o| sc.range_m(((centre as i32 + o).rem_euclid(72)) as usize))
                .fold(f64::INFINITY, f64::min);
            let cm = if d.is_finite() { (d * 100.0) as u16 } else { 201 };
            Msg::Std(m::MavMessage::DISTANCE_SENSOR(m::DISTANCE_SENSOR_DATA {
                time_boot_ms: boot_ms,
                min_distance: 0,
                max_distance: 200,
                current_distance: cm,
                mavtype: m::MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
                id: k as u8,
                orientation: orient[k],
                covariance: 255,
                horizontal_fov: 45f32.to_radians(),
                vertical_fov: 0.0,
                quaternion: [0.0; 4],
                signal_quality: 100,
            }))
        })
        .collect();
    Some(out)
}

/// FIELDPILOT_GROUND_TRUTH.
fn fieldpilot_ground_truth(view: &View) -> Option<Vec<Msg>> {
    let View { p, sim, v, truth, boot_ms, .. } = *view;
    let st = truth;
    let clearance = {
        let r = v.model().params().body.collision_radius_m;
        let cyl = sim.world().cylinders.iter().map(|c| crate::world::horizontal_clearance(&st.position_m, c) - r);
        crate::world::shape_clearance_below(sim.world(), &st.position_m, r, cyl.fold(f64::INFINITY, f64::min))
    };
    let (ned, v_ned) = (enu_to_ned(&(st.position_m - p.home)), enu_to_ned(&st.velocity_mps));
    let q = attitude_enu_flu_to_ned_frd(&st.attitude);
    let rates = flu_to_frd(&st.body_rate_radps);
    Some(vec![Msg::Own(own::MavMessage::FIELDPILOT_GROUND_TRUTH(own::FIELDPILOT_GROUND_TRUTH_DATA {
        time_boot_ms: boot_ms,
        position: [ned.x as f32, ned.y as f32, ned.z as f32],
        velocity: [v_ned.x as f32, v_ned.y as f32, v_ned.z as f32],
        q: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
        body_rates: [rates.x as f32, rates.y as f32, rates.z as f32],
        rotor_rpm: st.rotor_rpm.map(|w| w as f32),
        min_clearance: clearance as f32,
    }))])
}
