//! Unit tests of the bridge as a whole: messages in, messages out.

use super::*;
use crate::mission::Geo;
use crate::vehicle::VehicleParams;
use crate::wire::dialect::own;

fn hb(main: u8, armed: bool) -> Msg {
    let mut base = m::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if armed {
        base |= m::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    crate::wire::messages::px4_heartbeat(u32::from(main) << 16, base, m::MavState::MAV_STATE_ACTIVE)
}

fn odometry(t_ms: u32, z: f32) -> Msg {
    crate::wire::messages::odometry(u64::from(t_ms) * 1000, [0.0, 0.0, z], [1.0, 0.0, 0.0, 0.0], [0.0; 3], [0.0; 3])
}

fn scan_msg() -> Msg {
    Msg::Std(m::MavMessage::OBSTACLE_DISTANCE(m::OBSTACLE_DISTANCE_DATA {
        time_usec: 0,
        distances: [201; 72],
        min_distance: 0,
        max_distance: 200,
        sensor_type: m::MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
        increment: 5,
        increment_f: 5.0,
        angle_offset: 0.0,
        frame: m::MavFrame::MAV_FRAME_BODY_FRD,
    }))
}

/// AUTOPILOT_VERSION as `fieldpilot sim` answers it (flight_custom_version "fieldplt").
fn sim_version() -> Msg {
    Msg::Std(m::MavMessage::AUTOPILOT_VERSION(m::AUTOPILOT_VERSION_DATA {
        flight_custom_version: *b"fieldplt",
        ..m::AUTOPILOT_VERSION_DATA::default()
    }))
}

/// A bridge with `output` and without the kill-safe bound (which waits for AUTOPILOT_VERSION
/// and the loss reaction's parameters; `autopilot.rs` and `kill_safe.rs` test it).
fn bridge(output: Output) -> Bridge {
    let mut c = BridgeConfig::new(1);
    c.output = output;
    c.kill_safe = false;
    Bridge::try_new(c, Quadrotor::new(VehicleParams::cf2x())).unwrap()
}

fn setpoint_stamp(out: &[Msg]) -> Option<u32> {
    out.iter().find_map(|m| match m {
        Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(s)) => Some(s.time_boot_ms),
        Msg::Own(own::MavMessage::FIELDPILOT_MOTOR_SETPOINT(s)) => Some(s.time_boot_ms),
        _ => None,
    })
}

fn mode_request(out: &[Msg]) -> Option<(f32, f32)> {
    out.iter().find_map(|m| match m {
        Msg::Std(m::MavMessage::COMMAND_LONG(c)) if c.command == m::MavCmd::MAV_CMD_DO_SET_MODE => {
            Some((c.param2, c.param3))
        }
        _ => None,
    })
}

#[test]
fn answers_each_state_with_a_setpoint_stamped_with_its_time_and_takes_over() {
    let mut b = bridge(Output::Attitude);
    let mut out = Vec::new();
    b.handle(&hb(4, true), 1, 1, 0.0, &mut out);
    b.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
    b.handle(&scan_msg(), 1, 1, 0.0, &mut out);
    out.clear();
    b.handle(&odometry(1234, -2.5), 1, 1, 0.01, &mut out);
    assert_eq!(setpoint_stamp(&out), Some(1234));
    assert_eq!(mode_request(&out), Some((6.0, 0.0)), "asks for OFFBOARD right after the setpoint");
    // Non-finite state: nothing is sent.
    out.clear();
    b.handle(&odometry(1254, f32::NAN), 1, 1, 0.02, &mut out);
    assert_eq!(setpoint_stamp(&out), None);
    // In OFFBOARD, per-motor output stays in [0, 1].
    let mut a = bridge(Output::Actuators);
    a.handle(&hb(6, true), 1, 1, 0.0, &mut out);
    a.handle(&sim_version(), 1, 1, 0.0, &mut out);
    a.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
    a.handle(&scan_msg(), 1, 1, 0.0, &mut out);
    out.clear();
    a.handle(&odometry(20, -2.5), 1, 1, 0.01, &mut out);
    let Some(Msg::Own(own::MavMessage::FIELDPILOT_MOTOR_SETPOINT(s))) =
        out.iter().find(|m| matches!(m, Msg::Own(own::MavMessage::FIELDPILOT_MOTOR_SETPOINT(_))))
    else {
        panic!("{out:?}")
    };
    assert!(s.motors[..4].iter().all(|u| (0.0..=1.0).contains(u)) && s.count == 4);
    assert_eq!(a.state(), State::Flying);
}

#[test]
fn local_position_and_attitude_quaternion_work_without_odometry() {
    let mut b = bridge(Output::Attitude);
    let mut out = Vec::new();
    b.handle(&hb(6, true), 1, 1, 0.0, &mut out);
    b.set_goal(Vec3::new(1.0, 0.0, 2.5), 0.0, &mut out);
    b.handle(&scan_msg(), 1, 1, 0.0, &mut out);
    let att = Msg::Std(m::MavMessage::ATTITUDE_QUATERNION(m::ATTITUDE_QUATERNION_DATA {
        time_boot_ms: 40,
        q1: 1.0,
        q2: 0.0,
        q3: 0.0,
        q4: 0.0,
        rollspeed: 0.0,
        pitchspeed: 0.0,
        yawspeed: 0.0,
        repr_offset_q: [0.0; 4],
    }));
    let lpn = Msg::Std(m::MavMessage::LOCAL_POSITION_NED(m::LOCAL_POSITION_NED_DATA {
        time_boot_ms: 40,
        x: 0.0,
        y: 0.0,
        z: -2.5,
        vx: 0.0,
        vy: 0.0,
        vz: 0.0,
    }));
    b.handle(&att, 1, 1, 0.01, &mut out);
    out.clear();
    b.handle(&lpn, 1, 1, 0.01, &mut out);
    assert_eq!(setpoint_stamp(&out), Some(40));
}

#[test]
fn stale_data_commands_a_hold_and_a_lost_heartbeat_stops_commanding() {
    let mut b = bridge(Output::Attitude);
    let mut out = Vec::new();
    b.handle(&hb(6, true), 1, 1, 0.0, &mut out);
    b.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
    b.handle(&scan_msg(), 1, 1, 0.0, &mut out);
    b.handle(&odometry(20, -2.5), 1, 1, 0.0, &mut out);
    assert_eq!(b.state(), State::Flying);
    out.clear();
    b.handle(&hb(6, true), 1, 1, 0.6, &mut out);
    b.tick(0.6, &mut out);
    assert_eq!(b.state(), State::Holding);
    assert_eq!(mode_request(&out), Some((4.0, 3.0)), "Hold (AUTO.LOITER)");
    assert!(out.iter().any(
        |m| matches!(m, Msg::Std(m::MavMessage::STATUSTEXT(t)) if t.text.to_str().unwrap_or("").contains("stale"))
    ));
    // Fresh data again: it takes over again.
    b.handle(&hb(4, true), 1, 1, 0.7, &mut out);
    b.handle(&scan_msg(), 1, 1, 0.7, &mut out);
    out.clear();
    b.handle(&odometry(40, -2.5), 1, 1, 0.7, &mut out);
    assert_eq!(setpoint_stamp(&out), Some(40));
    // No heartbeat for 3 s: lost, and no more setpoints.
    b.tick(4.0, &mut out);
    assert_eq!(b.state(), State::Lost);
    out.clear();
    b.handle(&scan_msg(), 1, 1, 4.0, &mut out);
    b.handle(&odometry(60, -2.5), 1, 1, 4.0, &mut out);
    assert_eq!(setpoint_stamp(&out), None);
    assert!(BridgeConfig { stale_s: f64::NAN, ..BridgeConfig::new(1) }.validate().is_err());
    assert!(BridgeConfig { max_tilt_rad: 2.0, ..BridgeConfig::new(1) }.validate().is_err());
}

#[test]
fn regress_proximity_silent_in_lockstep_at_10x_holds_after_half_a_second_of_flight() {
    // Lockstep at 10x: a state every 20 ms of the vehicle's time, 2 ms of the bridge's. The
    // sensor falls silent at 1 s of flight. Judged by the bridge's clock alone the silence
    // became stale after 0.5 s of wall time, 5 s of flight: the mission test's injected
    // sensor failure flew the vehicle into a cylinder. Now: Hold within 0.5 s of flight,
    // and no setpoint from then on.
    let mut b = bridge(Output::Attitude);
    let mut out = Vec::new();
    b.handle(&hb(6, true), 1, 1, 0.0, &mut out);
    b.set_goal(Vec3::new(0.0, 30.0, 2.5), 0.0, &mut out);
    let mut held_at_ms = None;
    for k in 1..=200u32 {
        let (t_ms, now_s) = (20 * k, 0.002 * f64::from(k));
        out.clear();
        if t_ms <= 1000 {
            b.handle(&scan_msg(), 1, 1, now_s, &mut out);
        }
        b.handle(&odometry(t_ms, -2.5), 1, 1, now_s, &mut out);
        b.tick(now_s, &mut out);
        if t_ms <= 1000 {
            assert_eq!(setpoint_stamp(&out), Some(t_ms), "flying while the sensor speaks");
        } else if held_at_ms.is_some() {
            assert_eq!(setpoint_stamp(&out), None, "no setpoint on stale proximity");
        }
        if held_at_ms.is_none() && mode_request(&out) == Some((4.0, 3.0)) {
            held_at_ms = Some(t_ms);
        }
    }
    assert_eq!(b.state(), State::Holding);
    let held = held_at_ms.expect("a Hold was commanded");
    assert!((1500..=1540).contains(&held), "Hold at {held} ms of flight, the sensor silent since 1000 ms");
}

/// Two seconds of states from `t0_s` (autopilot time from `ms0`): a preempted bridge sends no
/// setpoint and asks for no mode.
fn stays_off(b: &mut Bridge, t0_s: f64, ms0: u32) {
    let mut out = Vec::new();
    for k in 0..100u32 {
        out.clear();
        let t = t0_s + f64::from(k) * 0.02;
        b.handle(&scan_msg(), 1, 1, t, &mut out);
        b.handle(&odometry(ms0 + 20 * k, -2.5), 1, 1, t, &mut out);
        b.tick(t, &mut out);
        assert_eq!(setpoint_stamp(&out), None, "no setpoints while preempted");
        assert_eq!(mode_request(&out), None, "no mode requests while preempted");
    }
}

#[test]
fn a_mode_chosen_by_someone_else_preempts_and_the_bridge_never_takes_the_vehicle_back() {
    let mut b = bridge(Output::Attitude);
    let mut out = Vec::new();
    b.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
    b.handle(&hb(6, true), 1, 1, 0.0, &mut out);
    b.handle(&scan_msg(), 1, 1, 0.0, &mut out);
    b.handle(&odometry(20, -2.5), 1, 1, 0.0, &mut out);
    assert_eq!(b.state(), State::Flying);
    // A failsafe, the pilot or the GCS switches to Hold (4.3): the bridge yields.
    out.clear();
    b.handle(&hb(4, true), 1, 1, 0.1, &mut out);
    assert_eq!(b.state(), State::Preempted);
    assert!(out.iter().any(
        |m| matches!(m, Msg::Std(m::MavMessage::STATUSTEXT(t)) if t.text.to_str().unwrap_or("").contains("preempted"))
    ));
    stays_off(&mut b, 0.1, 40);
    // A new goal is a new take-over (with the tick's proximity before its state: a reading
    // is as old as the state after it).
    b.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
    out.clear();
    b.handle(&scan_msg(), 1, 1, 2.2, &mut out);
    b.handle(&odometry(3000, -2.5), 1, 1, 2.2, &mut out);
    assert_eq!(setpoint_stamp(&out), Some(3000));
    assert_eq!(mode_request(&out), Some((6.0, 0.0)));
}

#[test]
fn the_accepted_offboard_request_is_the_take_over_before_a_heartbeat_shows_it() {
    // PX4 SIH, issue #14's yield flight: the ground station chose Hold less than a heartbeat
    // period after PX4 accepted OFFBOARD; the bridge, which had seen no OFFBOARD heartbeat,
    // asked for OFFBOARD again and took the vehicle back.
    let ack = |b: &Bridge| {
        Msg::Std(m::MavMessage::COMMAND_ACK(m::COMMAND_ACK_DATA {
            command: m::MavCmd::MAV_CMD_DO_SET_MODE,
            result: m::MavResult::MAV_RESULT_ACCEPTED,
            progress: 0,
            result_param2: 0,
            target_system: b.config().source_system,
            target_component: b.config().component_id,
        }))
    };
    for stale_first in [false, true] {
        let mut b = bridge(Output::Position);
        let mut out = Vec::new();
        b.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
        b.handle(&hb(4, true), 1, 1, 0.0, &mut out);
        b.handle(&scan_msg(), 1, 1, 0.0, &mut out);
        b.handle(&odometry(20, -2.5), 1, 1, 0.0, &mut out);
        assert_eq!(mode_request(&out), Some((6.0, 0.0)), "asks for OFFBOARD");
        b.handle(&ack(&b), 1, 1, 0.01, &mut out);
        if stale_first {
            // Built before the switch, received after the ACK: not a preemption.
            b.handle(&hb(4, true), 1, 1, 0.05, &mut out);
            assert_ne!(b.state(), State::Preempted);
        }
        // A second of states before any heartbeat shows OFFBOARD: taken over, nothing asked again.
        for k in 0..45u32 {
            out.clear();
            let t = 0.06 + f64::from(k) * 0.02;
            b.handle(&scan_msg(), 1, 1, t, &mut out);
            b.handle(&odometry(60 + 20 * k, -2.5), 1, 1, t, &mut out);
            assert_eq!(mode_request(&out), None, "the ACK said OFFBOARD");
        }
        if stale_first {
            b.handle(&hb(6, true), 1, 1, 1.1, &mut out);
        }
        // The ground station's Hold.
        out.clear();
        b.handle(&hb(4, true), 1, 1, 1.5, &mut out);
        assert_eq!(b.state(), State::Preempted, "stale first: {stale_first}");
        stays_off(&mut b, 1.5, 1600);
    }
}

#[test]
fn regress_7_a_huge_but_finite_state_hung_the_attitude_solver() {
    // Found by the long fuzz run: nalgebra's from_matrix never returned on the
    // non-finite attitude this state produced.
    let mut b = bridge(Output::Attitude);
    let mut out = Vec::new();
    b.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
    b.handle(&hb(6, true), 1, 1, 0.0, &mut out);
    b.handle(&scan_msg(), 1, 1, 0.0, &mut out);
    let mut huge = odometry(20, -2.5);
    if let Msg::Std(m::MavMessage::ODOMETRY(o)) = &mut huge {
        (o.x, o.vy, o.yawspeed) = (3.0e38, -3.0e38, 3.0e38);
    }
    out.clear();
    b.handle(&huge, 1, 1, 0.0, &mut out);
    assert_eq!(setpoint_stamp(&out), None);
    assert_eq!(b.stats().withheld, 1);
    assert_eq!(b.state(), State::Holding);
}

#[test]
fn a_repeated_state_is_answered_with_the_same_setpoint_and_a_lost_reading_is_held() {
    let mut b = bridge(Output::Attitude);
    let mut out = Vec::new();
    b.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
    b.handle(&hb(6, true), 1, 1, 0.0, &mut out);
    let o3d = |t: u32| {
        Msg::Std(m::MavMessage::OBSTACLE_DISTANCE_3D(m::OBSTACLE_DISTANCE_3D_DATA {
            time_boot_ms: t,
            x: 0.8,
            y: 0.0,
            z: 0.0,
            min_distance: 0.0,
            max_distance: 2.0,
            obstacle_id: 7,
            sensor_type: m::MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
            frame: m::MavFrame::MAV_FRAME_BODY_FRD,
        }))
    };
    b.handle(&o3d(20), 1, 1, 0.0, &mut out);
    out.clear();
    b.handle(&odometry(20, -2.5), 1, 1, 0.0, &mut out);
    let first: Vec<Msg> = out.iter().filter(|m| setpoint_stamp(std::slice::from_ref(m)).is_some()).cloned().collect();
    assert_eq!(first.len(), 1);
    assert_eq!(b.obstacles.readings.len(), 1);
    // The same state again (lockstep re-send): the same setpoint, nothing recomputed.
    out.clear();
    b.handle(&odometry(20, -2.5), 1, 1, 0.01, &mut out);
    assert_eq!(out, first);
    assert_eq!(b.stats().repeated, 1);
    // The next tick's reading is lost: the obstacle is still seen (held 0.1 s)...
    b.handle(&odometry(40, -2.5), 1, 1, 0.02, &mut out);
    assert_eq!(b.obstacles.readings.len(), 1);
    // ...but not for longer than the hold.
    b.handle(&odometry(140, -2.5), 1, 1, 0.14, &mut out);
    assert_eq!(b.obstacles.readings.len(), 0);
}

#[test]
fn another_vehicle_from_its_telemetry_repels_when_the_sensor_does_not_see_it() {
    let mut c = BridgeConfig::new(1);
    c.peer_radius_m = 0.06;
    let mut b = Bridge::try_new(c, Quadrotor::new(VehicleParams::cf2x())).unwrap();
    let mut out = Vec::new();
    b.handle(&hb(6, true), 1, 1, 0.0, &mut out);
    b.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
    let home = Geo { lat_deg: 47.0, lon_deg: 8.0, alt_m: 400.0 };
    b.handle(
        &Msg::Std(m::MavMessage::HOME_POSITION(m::HOME_POSITION_DATA {
            latitude: 470_000_000,
            longitude: 80_000_000,
            altitude: 400_000,
            x: 0.0,
            y: 0.0,
            z: 0.0,
            q: [1.0, 0.0, 0.0, 0.0],
            approach_x: 0.0,
            approach_y: 0.0,
            approach_z: 0.0,
            time_usec: 0,
        })),
        1,
        1,
        0.0,
        &mut out,
    );
    let peer = home.offset(&Vec3::new(0.0, 1.0, 2.5));
    b.handle(
        &Msg::Std(m::MavMessage::GLOBAL_POSITION_INT(m::GLOBAL_POSITION_INT_DATA {
            time_boot_ms: 0,
            lat: (peer.lat_deg * 1e7).round() as i32,
            lon: (peer.lon_deg * 1e7).round() as i32,
            alt: (peer.alt_m * 1e3).round() as i32,
            relative_alt: 2500,
            vx: 0,
            vy: 0,
            vz: 0,
            hdg: 0,
        })),
        2,
        1,
        0.0,
        &mut out,
    );
    b.handle(&scan_msg(), 1, 1, 0.0, &mut out);
    b.handle(&odometry(20, -2.5), 1, 1, 0.01, &mut out);
    let f = b.pilot.ctrl.last_output().unwrap().apf.repulsive_force;
    assert!(f.y < -0.01, "pushed away from the vehicle 1 m north: {f}");
}

#[test]
fn regress_7_an_autopilot_reboot_left_the_bridge_holding_for_ever() {
    let mut b = bridge(Output::Attitude);
    let mut out = Vec::new();
    b.handle(&hb(6, true), 1, 1, 0.0, &mut out);
    b.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
    b.handle(&scan_msg(), 1, 1, 0.0, &mut out);
    b.handle(&odometry(60_000, -2.5), 1, 1, 0.0, &mut out);
    assert_eq!(b.state(), State::Flying);
    out.clear();
    b.handle(&odometry(40, 0.0), 1, 1, 0.1, &mut out);
    assert_eq!(b.state(), State::Idle);
    assert_eq!(setpoint_stamp(&out), None, "nothing commanded after the reboot");
    assert!(out.iter().any(
        |m| matches!(m, Msg::Std(m::MavMessage::STATUSTEXT(t)) if t.text.to_str().unwrap_or("").contains("rebooted"))
    ));
    // A duplicate (same time) is not taken for a reboot: it is answered again, and a
    // late state (older, within a second) is ignored.
    let mut c = bridge(Output::Attitude);
    c.handle(&hb(6, true), 1, 1, 0.0, &mut out);
    c.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
    c.handle(&scan_msg(), 1, 1, 0.0, &mut out);
    c.handle(&odometry(60_000, -2.5), 1, 1, 0.0, &mut out);
    out.clear();
    c.handle(&odometry(60_000, -2.5), 1, 1, 0.0, &mut out);
    assert_eq!(setpoint_stamp(&out), Some(60_000));
    out.clear();
    c.handle(&odometry(59_980, -2.5), 1, 1, 0.0, &mut out);
    assert_eq!(setpoint_stamp(&out), None);
    assert_eq!(c.state(), State::Flying);
}

#[test]
fn no_progress_for_fp_stall_t_is_said_and_after_fp_stall_hold_t_the_vehicle_is_handed_back_in_hold() {
    let mut c = params::assign(&BridgeConfig::new(1), "FP_VARIANT=4").unwrap();
    c.stall_hold_t_s = 5.0;
    assert_eq!(c.shaping.map(|f| f.stall_time_s), Some(c.stall_t_s));
    let mut b = Bridge::try_new(c, Quadrotor::new(VehicleParams::cf2x())).unwrap();
    let mut out = Vec::new();
    b.handle(&hb(6, true), 1, 1, 0.0, &mut out);
    b.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
    let text = |out: &[Msg], needle: &str| {
        out.iter().any(
            |m| matches!(m, Msg::Std(m::MavMessage::STATUSTEXT(t)) if t.text.to_str().unwrap_or("").contains(needle)),
        )
    };
    let (mut said_at, mut held_at, mut status_stalled) = (None, None, 0.0f32);
    // The vehicle does not move (held in place): 8 s of states at 50 Hz, in real time.
    for k in 1..=400u32 {
        let (t_ms, now_s) = (20 * k, 0.02 * f64::from(k));
        out.clear();
        if k % 50 == 0 && held_at.is_none() {
            b.handle(&hb(6, true), 1, 1, now_s, &mut out);
        }
        b.handle(&scan_msg(), 1, 1, now_s, &mut out);
        b.handle(&odometry(t_ms, -2.5), 1, 1, now_s, &mut out);
        b.tick(now_s, &mut out);
        if said_at.is_none() && text(&out, "no progress for 2 s") {
            said_at = Some(t_ms);
        }
        for m in &out {
            if let Msg::Own(own::MavMessage::FIELDPILOT_APF_STATUS(s)) = m {
                status_stalled = status_stalled.max(s.stalled_time);
                assert_eq!(s.variant, own::FieldpilotApfVariant::FIELDPILOT_APF_VARIANT_FIELDPILOT);
            }
        }
        if held_at.is_none() && b.state() == State::HandingBack {
            held_at = Some(t_ms);
            // (Longer than a STATUSTEXT: the first chunk says it.)
            assert!(text(&out, "(FP_STALL_HOLD_T)"), "{out:?}");
            assert!(text(&out, "no progress, handing back (hold)"), "{out:?}");
        }
    }
    let said = said_at.expect("the stall was said");
    assert!((2000..=2100).contains(&said), "said at {said} ms");
    let held = held_at.expect("handed back after FP_STALL_HOLD_T");
    assert!((5000..=5100).contains(&held), "held at {held} ms");
    assert!(status_stalled >= 2.0, "FIELDPILOT_APF_STATUS.stalled_time {status_stalled}");
}

#[test]
fn regress_31_6_a_vehicle_holding_near_its_goal_is_not_stalled_whatever_its_estimate_does() {
    // PX4 SIH: the estimate wanders 0.3-0.8 m about a held goal; the bridge said "no progress
    // ... escaping" 0.2 m from it and, after FP_STALL_HOLD_T, would have handed the vehicle back.
    let mut c = params::assign(&BridgeConfig::new(1), "FP_VARIANT=4").unwrap();
    c.stall_hold_t_s = 5.0;
    let mut b = Bridge::try_new(c, Quadrotor::new(VehicleParams::cf2x())).unwrap();
    let mut out = Vec::new();
    b.handle(&hb(6, true), 1, 1, 0.0, &mut out);
    // The vehicle sits 0.3 m from the goal, never closer: arrived, not stalled.
    b.set_goal(Vec3::new(0.0, 0.3, 2.5), 0.0, &mut out);
    for k in 1..=400u32 {
        let (t_ms, now_s) = (20 * k, 0.02 * f64::from(k));
        if k % 50 == 0 {
            b.handle(&hb(6, true), 1, 1, now_s, &mut out);
        }
        b.handle(&scan_msg(), 1, 1, now_s, &mut out);
        b.handle(&odometry(t_ms, -2.5), 1, 1, now_s, &mut out);
        b.tick(now_s, &mut out);
    }
    let texts: Vec<String> = out
        .iter()
        .filter_map(|m| match m {
            Msg::Std(m::MavMessage::STATUSTEXT(t)) => t.text.to_str().ok().map(str::to_owned),
            _ => None,
        })
        .collect();
    assert!(!texts.iter().any(|t| t.contains("no progress")), "{texts:?}");
    assert_ne!(b.state(), State::HandingBack);
}

#[test]
fn fp_est_delay_has_the_method_fly_the_late_estimate_forward_and_position_output_never() {
    // Rule 8 in the bridge: FP_EST_DELAY 0.04 (two 50 Hz periods) with the attitude output
    // makes the method predict over two periods; 0 (the default) predicts nothing, and with the
    // position output (the cascade flies its own model, never late) nothing either. A delay
    // beyond a second is refused with its reason.
    let late = params::set(&BridgeConfig::new(1), "FP_EST_DELAY", 0.04).unwrap();
    assert!(params::set(&late, "FP_EST_DELAY", 1.5).unwrap_err().contains("estimate_delay_s"));
    for (cfg, output, lag) in
        [(BridgeConfig::new(1), Output::Attitude, 0), (late.clone(), Output::Attitude, 2), (late, Output::Position, 0)]
    {
        let c = BridgeConfig { output, kill_safe: false, ..cfg };
        let mut b = Bridge::try_new(c, Quadrotor::new(VehicleParams::cf2x())).unwrap();
        let mut out = Vec::new();
        b.handle(&hb(4, true), 1, 1, 0.0, &mut out);
        b.handle(&sim_version(), 1, 1, 0.0, &mut out);
        b.set_goal(Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
        b.handle(&scan_msg(), 1, 1, 0.0, &mut out);
        for k in 0..5u32 {
            b.handle(&odometry(20 * (k + 1), -2.5), 1, 1, 0.02 * f64::from(k + 1), &mut out);
        }
        assert_eq!(b.pilot.ctrl.estimate_lag_steps(), lag, "{output:?}");
    }
}
