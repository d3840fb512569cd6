//! Issue #14: the bridge against an autopilot that is not `fieldpilot sim`. A fake ArduCopter
//! (its conventions as `ArduCopter/mode.h`, `GCS_MAVLink_Copter.cpp` and `mode_guided.cpp`
//! state them: plain mode numbers, no ODOMETRY stream, nothing streamed until asked, item 0 =
//! home, GUIDED take-off with NAV_TAKEOFF param7, the last attitude setpoint held for
//! GUID_TIMEOUT) with point-mass dynamics, a first-order attitude response and a separate
//! proximity component, flown in-process against the bridge. One test per defect of the
//! issue, numbered as there; the link defects (9, 10) are over real sockets at the end.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use common::copter::*;
use fieldpilot::bridge::{Bridge, BridgeConfig, Output, State};
use fieldpilot::math::Vec3;
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use fieldpilot::wire::Msg;
use fieldpilot::wire::dialect::std_msgs as m;
use fieldpilot::wire::ids;
use nalgebra::Vector3;

fn cfg() -> BridgeConfig {
    BridgeConfig::new(1)
}

/// NED goal → the bridge's ENU.
fn goal_ned(b: &mut Bridge, n: f64, e: f64, d: f64) {
    b.set_goal(Vec3::new(e, n, -d), 0.0, &mut Vec::new());
}

#[test]
fn regress_14_1_arducopter_is_asked_for_guided_sees_itself_in_control_and_yields_to_the_gcs() {
    let mut l = Loop::new(FakeCopter::new(LOITER, true), cfg());
    goal_ned(&mut l.b, 2.0, 0.0, -2.5);
    l.run_until(8.0);
    let asked = l.modes_asked();
    assert!(!asked.is_empty() && asked.iter().all(|&m| m == GUIDED), "asked for {asked:?} (RTL is 6)");
    assert_eq!(l.ap.mode, GUIDED);
    assert!(matches!(l.b.state(), State::Reached | State::Flying), "{:?}", l.b.state());
    assert!((l.ap.p - Vector3::new(2.0, 0.0, -2.5)).norm() < 0.3, "at {:?}", l.ap.p);
    // The ground station switches to LOITER: the bridge yields and stops commanding.
    l.ap.mode = LOITER;
    l.ap.last_hb_s = -10.0;
    l.run_until(10.0);
    assert_eq!(l.b.state(), State::Preempted);
    let n = l.setpoints();
    l.run_until(12.0);
    assert_eq!(l.setpoints(), n, "no setpoint after the pilot took over");
    assert_eq!(l.ap.mode, LOITER, "and no take-over");
}

#[test]
fn regress_14_2_a_stopping_bridge_leaves_a_level_hover_setpoint_then_brake() {
    let mut l = Loop::new(FakeCopter::new(GUIDED, true), cfg());
    goal_ned(&mut l.b, 8.0, 0.0, -2.5);
    while l.ap.tilt_rad() < 0.1 && l.ap.t_s < 3.0 {
        let t = l.ap.t_s + 0.02;
        l.run_until(t);
    }
    assert!(l.ap.tilt_rad() > 0.1, "accelerating, tilted: {} rad", l.ap.tilt_rad());
    let mut out = Vec::new();
    l.b.release(&mut out);
    let level = out.iter().position(|msg| match msg {
        Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(s)) => {
            let tilt = 2.0 * f64::from(s.q[1].hypot(s.q[2])).asin();
            tilt < 1e-6 && (f64::from(s.thrust) - 0.39).abs() < 1e-6
        }
        _ => false,
    });
    let brake = out.iter().position(|msg| {
        matches!(msg, Msg::Std(m::MavMessage::COMMAND_LONG(c))
            if c.command == m::MavCmd::MAV_CMD_DO_SET_MODE && c.param2 as u32 == BRAKE)
    });
    assert!(level.is_some() && brake.is_some() && level < brake, "level hover at MOT_THST_HOVER, then BRAKE: {out:?}");
    // Lose BRAKE on the way (the worst case): only the level setpoint is in force.
    let keep: Vec<Msg> =
        out.into_iter().filter(|m| matches!(m, Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(_)))).collect();
    l.deliver(keep);
    let t0 = l.ap.t_s;
    while l.ap.t_s < t0 + GUID_TIMEOUT_S {
        l.ap.step(0.0025);
    }
    assert!(l.ap.tilt_rad() < 0.01, "level within the autopilot's own timeout: {} rad", l.ap.tilt_rad());
    assert!((l.ap.p.z + 2.5).abs() < 0.5, "holding altitude: {}", l.ap.p.z);
}

#[test]
fn regress_14_2_a_killed_bridge_leaves_its_last_setpoint_in_force_half_a_second_not_three() {
    // A SIGKILL sends nothing: what bounds the last (tilted) setpoint is the autopilot's
    // timeout, which the bridge shortened to FP_AP_SP_TIMEOUT when it started.
    let mut l = Loop::new(FakeCopter::new(GUIDED, true), cfg());
    goal_ned(&mut l.b, 8.0, 0.0, -2.5);
    while l.ap.tilt_rad() < 0.1 && l.ap.t_s < 3.0 {
        let t = l.ap.t_s + 0.02;
        l.run_until(t);
    }
    assert!((l.ap.guid_timeout_s - 0.5).abs() < 1e-6, "GUID_TIMEOUT {} s", l.ap.guid_timeout_s);
    assert!(l.texts().contains("GUID_TIMEOUT 3.0 -> 0.5 s"), "{}", l.texts());
    let t0 = l.ap.t_s;
    while l.ap.t_s < t0 + 1.0 {
        l.ap.step(0.0025);
    }
    assert!(
        l.ap.tilt_rad() < 0.02,
        "level 1 s after the bridge died (0.5 s timeout, then 0.1 s attitude lag): {} rad",
        l.ap.tilt_rad()
    );
    // Left alone with FP_AP_SP_TIMEOUT = 0.
    let mut c = cfg();
    c.setpoint_timeout_s = 0.0;
    let mut l = Loop::new(FakeCopter::new(GUIDED, true), c);
    goal_ned(&mut l.b, 8.0, 0.0, -2.5);
    l.run_until(2.0);
    assert_eq!(l.ap.guid_timeout_s, 3.0);
}

#[test]
fn regress_14_3_state_and_mission_streams_are_asked_for_and_the_bridge_flies_without_odometry() {
    let mut l = Loop::new(FakeCopter::new(GUIDED, true), cfg());
    goal_ned(&mut l.b, 1.0, 0.0, -2.5);
    l.run_until(4.0);
    for id in [ids::LOCAL_POSITION_NED, ids::ATTITUDE_QUATERNION, ids::EXTENDED_SYS_STATE, ids::MISSION_CURRENT] {
        assert!(l.ap.streams.contains_key(&id), "message {id} asked for: {:?}", l.ap.streams.keys());
    }
    assert!(l.ap.streams[&ids::LOCAL_POSITION_NED].0 <= 0.021, "the state at 50 Hz");
    assert!(l.setpoints() > 100, "flies on LOCAL_POSITION_NED + ATTITUDE_QUATERNION");
}

#[test]
fn regress_14_4_proximity_from_a_sensor_component_and_a_clear_word_when_there_is_none() {
    let mut ap = FakeCopter::new(GUIDED, true);
    ap.proximity = false;
    let mut l = Loop::new(ap, cfg());
    goal_ned(&mut l.b, 1.0, 0.0, -2.5);
    l.run_until(3.0);
    assert_eq!(l.setpoints(), 0);
    let texts = l.texts();
    assert!(texts.contains("no OBSTACLE_DISTANCE_3D from system 1 yet: not flying"), "{texts}");
    assert_eq!(texts.matches("not flying").count(), 1, "said once");
    // A sensor companion (component 158) starts publishing: the bridge flies.
    l.ap.proximity = true;
    l.run_until(5.0);
    assert!(l.setpoints() > 50);
    // ... and `--no-proximity-ok` flies with none at all.
    let mut ap = FakeCopter::new(GUIDED, true);
    ap.proximity = false;
    let mut c = cfg();
    c.no_proximity_ok = true;
    let mut l = Loop::new(ap, c);
    goal_ned(&mut l.b, 1.0, 0.0, -2.5);
    l.run_until(2.0);
    assert!(l.setpoints() > 50);
}

fn item(seq: u16, command: m::MavCmd, frame: m::MavFrame, n_m: f64, e_m: f64, alt_m: f32) -> m::MISSION_ITEM_INT_DATA {
    // Home at (-35.363261, 149.165230), 584 m AMSL (ArduPilot's CMAC).
    let lat = -35.363261 + n_m / 111_320.0;
    let lon = 149.165230 + e_m / (111_320.0 * (-35.363261f64).to_radians().cos());
    m::MISSION_ITEM_INT_DATA {
        seq,
        command,
        frame,
        x: (lat * 1e7).round() as i32,
        y: (lon * 1e7).round() as i32,
        z: alt_m,
        autocontinue: 1,
        ..Default::default()
    }
}

#[test]
fn regress_14_5_item_0_is_home_and_is_not_flown_and_the_take_off_is_guided_with_param7() {
    let mut ap = FakeCopter::new(AUTO, false);
    use m::MavCmd as C;
    use m::MavFrame as F;
    ap.mission = vec![
        item(0, C::MAV_CMD_NAV_WAYPOINT, F::MAV_FRAME_GLOBAL, 0.0, 0.0, 584.0),
        item(1, C::MAV_CMD_NAV_TAKEOFF, F::MAV_FRAME_GLOBAL_RELATIVE_ALT, 0.0, 0.0, 2.0),
        item(2, C::MAV_CMD_NAV_WAYPOINT, F::MAV_FRAME_GLOBAL_RELATIVE_ALT, 2.0, 0.0, 2.0),
        item(3, C::MAV_CMD_NAV_LAND, F::MAV_FRAME_GLOBAL_RELATIVE_ALT, 2.0, 0.0, 0.0),
    ];
    let mut c = cfg();
    c.take_over_missions = true;
    let mut l = Loop::new(ap, c);
    // HOME_POSITION, as ArduCopter answers REQUEST_MESSAGE (home at the origin, 584 m).
    let home = Msg::Std(m::MavMessage::HOME_POSITION(m::HOME_POSITION_DATA {
        latitude: -353_632_610,
        longitude: 1_491_652_300,
        altitude: 584_000,
        q: [1.0, 0.0, 0.0, 0.0],
        ..Default::default()
    }));
    l.b.handle(&home, 1, 1, 0.0, &mut Vec::new());
    let mut lowest_after_takeoff = f64::INFINITY;
    let mut took_off = false;
    while l.ap.t_s < 20.0 {
        let t = l.ap.t_s + 0.1;
        l.run_until(t);
        if -l.ap.p.z > 1.5 {
            took_off = true;
        }
        if took_off && l.ap.mode == GUIDED {
            lowest_after_takeoff = lowest_after_takeoff.min(-l.ap.p.z);
        }
    }
    let takeoff = l.sent.iter().find_map(|(_, msg)| match msg {
        Msg::Std(m::MavMessage::COMMAND_LONG(c)) if c.command == C::MAV_CMD_NAV_TAKEOFF => Some(c.param7),
        _ => None,
    });
    assert_eq!(takeoff, Some(2.0), "GUIDED take-off to the NAV_TAKEOFF item's altitude: {}", l.texts());
    assert!(took_off, "took off: {:?}", l.ap.p);
    assert!(lowest_after_takeoff > 1.2, "never flew to home's 584 m AMSL (item 0): lowest {lowest_after_takeoff} m");
    let reached: Vec<u16> = l
        .sent
        .iter()
        .filter_map(|(_, msg)| match msg {
            Msg::Std(m::MavMessage::MISSION_ITEM_REACHED(r)) => Some(r.seq),
            _ => None,
        })
        .collect();
    assert!(!reached.contains(&0), "item 0 is not a waypoint: {reached:?}");
    assert!(reached.contains(&2), "waypoint 2 reached: {reached:?} {}", l.texts());
}

/// Step-to-step change of the commanded tilt (rad) over a trace window: (median, p95, max).
fn tilt_steps(trace: &[(f64, f64, f64, f64)]) -> (f64, f64, f64) {
    let mut d: Vec<f64> = trace.windows(2).map(|w| (w[1].1 - w[0].1).abs()).collect();
    d.sort_by(f64::total_cmp);
    let at = |p: f64| d[((d.len() - 1) as f64 * p).round() as usize];
    (at(0.5), at(0.95), at(1.0))
}

#[test]
fn regress_14_6_the_attitude_command_does_not_chatter_on_ardupilot() {
    let mut l = Loop::new(FakeCopter::new(GUIDED, true), cfg());
    goal_ned(&mut l.b, 6.0, 0.0, -2.5);
    l.run_until(12.0);
    let (median, p95, max) = tilt_steps(&l.trace);
    let deg = f64::to_degrees;
    println!("tilt command step median {:.2}° p95 {:.2}° max {:.2}°", deg(median), deg(p95), deg(max));
    // Before: p95 49° per 20 ms (±19° bang-bang). ArduPilot's own default angle rate limit
    // (ATC_RATE_*_MAX 0 = none, ANGLE_MAX 30°) would take that in 0.1 s; the bridge's
    // FP_TILT_RATE default is the bound.
    let bound = l.b.config().tilt_rate_radps_for(fieldpilot::bridge::profile::Profile::ArduPilot) * 0.02;
    assert!(max <= bound + 1e-6, "max step {:.2}° > {:.2}°", deg(max), deg(bound));
    assert!(p95 < 3f64.to_radians(), "p95 {:.2}°", deg(p95));
    let at = (l.ap.p - Vector3::new(6.0, 0.0, -2.5)).norm();
    assert!(at < 0.1, "holds the goal to < 0.1 m: {at:.3} m");
    let cruise = l.trace.iter().map(|s| s.3).fold(0.0, f64::max);
    // The shipped networks' natural velocity is 0.59 m/s, not the paper's ṽ = 1.5 (see
    // docs/experiments.md): with the paper's ṽ the cruise is v̄ · 0.59 / 1.5.
    assert!((cruise - 2.0 * 0.59 / 1.5).abs() < 0.15, "cruise {cruise:.2} m/s");
    // With ṽ measured (`--v-tilde measured`), the cruise is v̄.
    let mut c = cfg();
    let cascade = fieldpilot::control::DrlCascade::shipped(Quadrotor::new(VehicleParams::cf2x()));
    c.apf.v_tilde_mps = fieldpilot::control::natural_velocity(&cascade, c.apf.clip_m).unwrap();
    let mut l = Loop::new(FakeCopter::new(GUIDED, true), c);
    goal_ned(&mut l.b, 12.0, 0.0, -2.5);
    l.run_until(16.0);
    let cruise = l.trace.iter().map(|s| s.3).fold(0.0, f64::max);
    let at = (l.ap.p - Vector3::new(12.0, 0.0, -2.5)).norm();
    let (_, p95, _) = tilt_steps(&l.trace);
    println!("ṽ measured: cruise {cruise:.2} m/s, at {at:.3} m, step p95 {:.2}°", deg(p95));
    assert!((cruise - 2.0).abs() < 0.2, "cruise {cruise:.2} m/s, v̄ 2");
    assert!(at < 0.1, "holds the goal to < 0.1 m: {at:.3} m");
}

#[test]
fn regress_14_7_guid_options_without_the_thrust_bit_is_refused_with_a_reason() {
    let mut ap = FakeCopter::new(GUIDED, true);
    ap.guid_options = 0.0;
    let mut l = Loop::new(ap, cfg());
    goal_ned(&mut l.b, 1.0, 0.0, -2.5);
    l.run_until(3.0);
    assert_eq!(l.setpoints(), 0, "thrust would be read as a climb rate");
    let texts = l.texts();
    assert!(texts.contains("GUID_OPTIONS"), "{texts}");
    assert!(matches!(l.b.blocker(), Some(fieldpilot::bridge::Blocker::GuidOptions(0))));
}

#[test]
fn regress_14_8_an_ack_addressed_to_another_client_is_not_taken_as_the_bridges() {
    let mut ap = FakeCopter::new(GUIDED, true);
    ap.foreign_acks = true;
    let mut l = Loop::new(ap, cfg());
    goal_ned(&mut l.b, 1.0, 0.0, -2.5);
    l.run_until(2.0);
    // Each SET_MESSAGE_INTERVAL is sent after the previous one's ACK: with the foreign ACK
    // taken as the bridge's, every second stream would be skipped.
    let asked: Vec<u32> = l
        .sent
        .iter()
        .filter_map(|(_, msg)| match msg {
            Msg::Std(m::MavMessage::COMMAND_LONG(c)) if c.command == m::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                Some(c.param1 as u32)
            }
            _ => None,
        })
        .collect();
    let want: Vec<u32> = fieldpilot::bridge::profile::Profile::ArduPilot
        .streams(Some(ids::OBSTACLE_DISTANCE_3D))
        .into_iter()
        .map(|(id, _)| id)
        .collect();
    assert_eq!(asked, want);
}

#[test]
fn regress_14_10_actuators_are_refused_on_ardupilot_with_a_whole_reason() {
    let mut c = cfg();
    c.output = Output::Actuators;
    let mut l = Loop::new(FakeCopter::new(GUIDED, true), c);
    goal_ned(&mut l.b, 1.0, 0.0, -2.5);
    // ArduCopter answers REQUEST_MESSAGE(AUTOPILOT_VERSION) with its own version.
    let v = Msg::Std(m::MavMessage::AUTOPILOT_VERSION(m::AUTOPILOT_VERSION_DATA {
        flight_custom_version: *b"2598e9d4",
        ..Default::default()
    }));
    l.b.handle(&v, 1, 1, 0.0, &mut Vec::new());
    l.run_until(2.0);
    let motors = l.sent.iter().filter(|(_, msg)| matches!(msg, Msg::Own(_))).count();
    assert_eq!(motors, 0);
    let texts = l.texts();
    let refusal = texts.lines().find(|t| t.contains("actuators")).unwrap_or_default().to_string();
    assert!(refusal.len() > 50 && refusal.contains("ArduPilot"), "the reason, whole (> 50 characters): {texts}");
}

#[test]
fn regress_14_6_position_output_the_autopilot_tracks_the_model_the_cascade_flies_and_holds_the_goal() {
    // The attitude output on an airframe whose attitude lags: the fake's 0.1 s, the position
    // output on the same airframe: the autopilot's position loop tracks the CF2X model.
    let goal = Vector3::new(6.0, 0.0, -2.5);
    let mut c = cfg();
    c.output = Output::Position;
    let mut ap = FakeCopter::new(GUIDED, true);
    ap.guid_options = 0.0; // thrust semantics do not matter to a position target
    let mut l = Loop::new(ap, c);
    goal_ned(&mut l.b, goal.x, goal.y, goal.z);
    let mut hold_max: f64 = 0.0;
    let mut speed_max: f64 = 0.0;
    while l.ap.t_s < 20.0 {
        l.run_until(l.ap.t_s + 0.1);
        speed_max = speed_max.max(l.ap.v.norm());
        if l.ap.t_s > 14.0 {
            hold_max = hold_max.max((l.ap.p - goal).norm());
        }
    }
    let targets: Vec<&m::SET_POSITION_TARGET_LOCAL_NED_DATA> = l
        .sent
        .iter()
        .filter_map(|(_, msg)| match msg {
            Msg::Std(m::MavMessage::SET_POSITION_TARGET_LOCAL_NED(s)) => Some(s),
            _ => None,
        })
        .collect();
    assert!(targets.len() > 500, "{} position targets: {}", targets.len(), l.texts());
    assert_eq!(l.setpoints(), 0, "no attitude setpoint");
    use m::PositionTargetTypemask as T;
    for s in &targets {
        assert_eq!(s.coordinate_frame, m::MavFrame::MAV_FRAME_LOCAL_NED);
        assert!(
            s.type_mask.contains(T::POSITION_TARGET_TYPEMASK_AX_IGNORE | T::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
        );
        assert!(!s.type_mask.intersects(T::POSITION_TARGET_TYPEMASK_X_IGNORE | T::POSITION_TARGET_TYPEMASK_VX_IGNORE));
    }
    // The last target is the goal the model holds (NED, as sent).
    let last = targets.last().unwrap();
    let at = (Vector3::new(f64::from(last.x), f64::from(last.y), f64::from(last.z)) - goal).norm();
    println!(
        "position output: hold max {hold_max:.3} m, speed max {speed_max:.2} m/s, last target {at:.3} m from the goal"
    );
    assert!(at < 0.05, "the model holds the goal: {at:.3} m");
    assert!(hold_max < 0.05, "the vehicle holds the goal to {hold_max:.3} m");
    assert!(speed_max > 0.5 && speed_max < 1.5, "the model's cruise (ṽ = 1.5): {speed_max:.2} m/s");
    assert_eq!(l.b.stats().reference_resyncs, 0, "the autopilot kept up with the model");
}
