//! Regressions for issue #13: what ground stations nobody here wrote (MAVProxy, MAVSDK,
//! QGroundControl, pymavlink scripts) send in ordinary use crashed or stranded the vehicle.
//! Each test is one defect as the issue measured it, driven through the autopilot in-process
//! (the same frames a ground station sends on the GCS link) and checked against what PX4 does
//! (the PX4 source file is named at each test).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use common::gcs::{Gcs, Item, OPEN, ROOM, amsl, latlon_e7};
use fieldpilot::wire::Msg;
use fieldpilot::wire::Px4Mode;
use fieldpilot::wire::dialect::std_msgs as m;

const MISSION: m::MavMissionType = m::MavMissionType::MAV_MISSION_TYPE_MISSION;
const ACCEPTED: m::MavResult = m::MavResult::MAV_RESULT_ACCEPTED;
const NAN: f32 = f32::NAN;

/// Arms and takes off to `z` m above home with NAV_TAKEOFF (param7 AMSL), then waits until
/// the takeoff is complete (Hold).
fn take_off(g: &mut Gcs, z: f64) {
    assert_eq!(g.long(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]), ACCEPTED);
    assert_eq!(g.long(m::MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, NAN, NAN, NAN, amsl(z)]), ACCEPTED);
    assert!(
        g.run_until(30.0, |g| g.sitl.mode(0) == Px4Mode::Loiter && (g.pos().z - z).abs() < 0.3),
        "takeoff to {z} m: at {} in {:?}",
        g.pos(),
        g.sitl.mode(0)
    );
}

#[test]
fn regress_13_nav_land_with_a_position_lands_there_instead_of_climbing_into_the_ceiling() {
    // PX4 `navigator/mission.cpp` (do_need_move_to_land) flies to the landing spot at the
    // altitude it has, then lands; on main the NAV_LAND target ratcheted up with the vehicle.
    let mut g = Gcs::new(ROOM);
    let items = [Item::at(22, 3, 0.0, 0.0, 2.0), Item::at(16, 3, 3.0, 0.0, 2.0), Item::at(21, 3, 3.0, 2.0, 0.0)];
    assert_eq!(g.upload(&items, MISSION).0, m::MavMissionResult::MAV_MISSION_ACCEPTED);
    assert_eq!(g.long(m::MavCmd::MAV_CMD_MISSION_START, [0.0; 7]), ACCEPTED);
    assert!(g.run_until(5.0, |g| !g.landed()), "took off");
    let down = g.run_until(90.0, |g| g.landed() && !g.armed());
    let p = g.pos();
    assert!(down && !g.crashed(), "landed and disarmed: {:?} at {p} (texts {:?})", g.status(), g.texts());
    assert!((p.x - 3.0).abs() < 0.4 && (p.y - 2.0).abs() < 0.4, "on the landing spot: {p}");
    assert!(g.max_z < 3.0, "never climbed: highest {:.2} m", g.max_z);
    assert_eq!(g.reached(), vec![0, 1, 2]);
}

#[test]
fn regress_13_rtl_from_a_2_m_hover_returns_lands_and_disarms_under_the_ceiling() {
    // PX4 `navigator/rtl.cpp` (computeReturnAltitude: the cone near home, never above
    // RTL_RETURN_ALT, never lower than now) and `rtl_direct.cpp` (climb, return, land).
    let mut g = Gcs::new(ROOM);
    take_off(&mut g, 2.0);
    let (x, y) = latlon_e7(2.5, 0.0);
    let r = g.int(m::MavCmd::MAV_CMD_DO_REPOSITION, 0, [-1.0, 1.0, 0.0, NAN], x, y, amsl(2.0));
    assert_eq!(r, ACCEPTED);
    assert!(g.run_until(20.0, |g| (g.pos().x - 2.5).abs() < 0.2), "repositioned: {}", g.pos());
    g.run(2.0);
    assert_eq!(g.long(m::MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7]), ACCEPTED);
    let home = g.run_until(60.0, |g| g.landed() && !g.armed());
    let p = g.pos();
    assert!(home && !g.crashed(), "landed and disarmed: {:?} at {p}", g.status());
    assert!(p.xy().norm() < 0.4, "at home: {p}");
    assert!(g.max_z < 4.0, "under the ceiling: highest {:.2} m", g.max_z);
    g.run(1.5);
    assert_eq!(g.landed_state(), Some(m::MavLandedState::MAV_LANDED_STATE_ON_GROUND));
    assert!(g.said("Return"), "says it returns: {:?}", g.texts());
}

#[test]
fn regress_13_a_reposition_into_the_ground_is_a_landing_not_a_crash() {
    // MAVProxy `guided LAT LON 2`: COMMAND_INT DO_REPOSITION, frame 3, z = 2. PX4's
    // `mavlink_receiver.cpp` copies z to param7 whatever the frame, so PX4 reads 2 m AMSL,
    // far below the ground, descends, and its land detector lands and disarms the vehicle.
    let mut g = Gcs::new(OPEN);
    take_off(&mut g, 4.0);
    let (x, y) = latlon_e7(6.0, 0.0);
    assert_eq!(g.int(m::MavCmd::MAV_CMD_DO_REPOSITION, 3, [-1.0, 1.0, 0.0, NAN], x, y, 2.0), ACCEPTED);
    let down = g.run_until(40.0, |g| g.landed() && !g.armed());
    assert!((g.pos().x - 6.0).abs() < 0.5, "it went where it was sent: {}", g.pos());
    assert!(down && !g.crashed(), "landed and disarmed: {:?} at {} (texts {:?})", g.status(), g.pos(), g.texts());
}

#[test]
fn regress_13_a_mission_whose_first_item_is_at_ground_level_takes_off_first() {
    // MAVProxy's WPL home row: item 0 at the home position and altitude. PX4
    // (`navigator/mission.cpp`, do_need_vertical_takeoff / calculate_takeoff_altitude) climbs
    // to at least MIS_TAKEOFF_ALT when it starts a mission on the ground.
    let mut g = Gcs::new(OPEN);
    let items = [Item::at(16, 0, 0.0, 0.0, amsl(0.0)), Item::at(16, 3, 4.0, 0.0, 4.0), Item::at(16, 3, 4.0, 4.0, 4.0)];
    assert_eq!(g.upload(&items, MISSION).0, m::MavMissionResult::MAV_MISSION_ACCEPTED);
    assert_eq!(g.long(m::MavCmd::MAV_CMD_MISSION_START, [0.0; 7]), ACCEPTED);
    assert!(g.run_until(30.0, |g| g.reached().contains(&0)), "item 0 reached: {:?}", g.reached());
    // PX4 counts the takeoff done within NAV_MC_ALT_RAD (0.8 m) of MIS_TAKEOFF_ALT (2.5 m).
    assert!(g.max_z > 1.7, "it took off to MIS_TAKEOFF_ALT first: highest {:.2} m", g.max_z);
    let touched = g.run_until(90.0, |g| g.landed() || g.reached().contains(&2));
    assert!(touched && !g.landed(), "flown to the end without touching down: {:?} at {}", g.reached(), g.pos());
    assert!(!g.crashed());
}

#[test]
fn regress_13_takeoff_below_home_is_accepted_with_a_warning_and_no_climb() {
    // MAVProxy `takeoff 2`: NAV_TAKEOFF param7 = 2 (AMSL). PX4 `navigator/takeoff.cpp`:
    // "Already higher than takeoff altitude", the takeoff altitude is the current one, the
    // mode completes (Hold) and the vehicle, never airborne, disarms (COM_DISARM_PRFLT).
    let mut g = Gcs::new(OPEN);
    assert_eq!(g.long(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]), ACCEPTED);
    assert_eq!(g.long(m::MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, NAN, NAN, NAN, 2.0]), ACCEPTED);
    g.run(1.0);
    assert!(g.said("Already higher than takeoff altitude"), "{:?}", g.texts());
    assert!(g.run_until(15.0, |g| !g.armed()), "disarmed without a takeoff");
    assert!(g.max_z < 0.3, "stayed on the ground: {:.2} m", g.max_z);
    assert_eq!(g.sitl.mode(0), Px4Mode::Loiter);
}

#[test]
fn regress_13_the_items_of_qgroundcontrols_plans_are_accepted_and_flown() {
    // QGC's own test plans hold NAV_LOITER_TIME (19), DO_SET_ROI_LOCATION (195) and
    // DO_MOUNT_CONTROL (205); PX4's `mavlink_mission.cpp` accepts all three and its navigator
    // flies the loiter (a vehicle without a gimbal skips the mount item).
    let mut g = Gcs::new(OPEN);
    let loiter = Item { p: [3.0, 0.0, 0.0, 0.0], ..Item::at(19, 3, 3.0, 0.0, 3.0) };
    let items = [
        Item::at(22, 3, 0.0, 0.0, 3.0),
        loiter,
        Item::at(195, 3, 10.0, 10.0, 0.0),
        Item::cmd(205, [0.0, 0.0, 45.0, 0.0]),
        Item::at(16, 3, 0.0, 3.0, 3.0),
        Item::at(21, 3, 0.0, 3.0, 0.0),
    ];
    assert_eq!(g.upload(&items, MISSION).0, m::MavMissionResult::MAV_MISSION_ACCEPTED);
    assert_eq!(g.long(m::MavCmd::MAV_CMD_MISSION_START, [0.0; 7]), ACCEPTED);
    assert!(g.run_until(30.0, |g| g.reached().contains(&1)), "loitered: {:?}", g.reached());
    let t_loiter = g.heard.iter().find_map(|(t, x)| match x {
        Msg::Std(m::MavMessage::MISSION_ITEM_REACHED(r)) if r.seq == 1 => Some(*t),
        _ => None,
    });
    let t_arrive = g
        .heard
        .iter()
        .find_map(|(t, x)| matches!(x, Msg::Std(m::MavMessage::MISSION_ITEM_REACHED(r)) if r.seq == 0).then_some(*t));
    assert!(t_loiter.unwrap() - t_arrive.unwrap() > 3.0, "held 3 s at the loiter point");
    assert!(g.run_until(60.0, |g| g.landed() && !g.armed()), "flown to the end: {:?}", g.reached());
    assert_eq!(g.reached(), vec![0, 1, 2, 3, 4, 5]);
}

#[test]
fn regress_13_geofence_and_rally_uploads_are_kept_and_acked_with_their_type() {
    // PX4 `mavlink_mission.cpp` stores fences and rally points and answers with the
    // transfer's mission_type; on main both were refused UNSUPPORTED with mission type 0.
    let mut g = Gcs::new(OPEN);
    let fence: Vec<Item> = [(-20.0, -20.0), (20.0, -20.0), (20.0, 20.0), (-20.0, 20.0)]
        .iter()
        .map(|&(e, n)| Item { p: [4.0, 0.0, 0.0, 0.0], ..Item::at(5001, 0, e, n, 0.0) })
        .collect();
    let (r, ty) = g.upload(&fence, m::MavMissionType::MAV_MISSION_TYPE_FENCE);
    assert_eq!((r, ty), (m::MavMissionResult::MAV_MISSION_ACCEPTED, m::MavMissionType::MAV_MISSION_TYPE_FENCE));
    let rally = [Item::at(5100, 3, 5.0, 5.0, 10.0)];
    let (r, ty) = g.upload(&rally, m::MavMissionType::MAV_MISSION_TYPE_RALLY);
    assert_eq!((r, ty), (m::MavMissionResult::MAV_MISSION_ACCEPTED, m::MavMissionType::MAV_MISSION_TYPE_RALLY));
    // Downloaded back: the count of each.
    for (ty, n) in [(m::MavMissionType::MAV_MISSION_TYPE_FENCE, 4), (m::MavMissionType::MAV_MISSION_TYPE_RALLY, 1)] {
        let reply = g.send(Msg::Std(m::MavMessage::MISSION_REQUEST_LIST(m::MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: ty,
        })));
        let count = reply.iter().find_map(|x| match x {
            Msg::Std(m::MavMessage::MISSION_COUNT(c)) => Some((c.count, c.mission_type)),
            _ => None,
        });
        assert_eq!(count, Some((n, ty)));
    }
}

#[test]
fn regress_13_do_set_mission_current_is_accepted() {
    // PX4 `commander/Commander.cpp` / `navigator_main.cpp` handle MAV_CMD_DO_SET_MISSION_CURRENT (224).
    let mut g = Gcs::new(OPEN);
    let items = [Item::at(22, 3, 0.0, 0.0, 3.0), Item::at(16, 3, 3.0, 0.0, 3.0), Item::at(16, 3, 3.0, 3.0, 3.0)];
    g.upload(&items, MISSION);
    assert_eq!(g.long(m::MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT, [2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]), ACCEPTED);
    g.run(1.5);
    let seq = g.heard.iter().rev().find_map(|(_, x)| match x {
        Msg::Std(m::MavMessage::MISSION_CURRENT(c)) => Some(c.seq),
        _ => None,
    });
    assert_eq!(seq, Some(2));
    assert_eq!(
        g.long(m::MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT, [9.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        m::MavResult::MAV_RESULT_FAILED,
        "no item 9: FAILED, as the command's definition says"
    );
}

#[test]
fn regress_13_a_statustext_longer_than_50_characters_is_chunked() {
    // MAVLink's STATUSTEXT id/chunk_seq, as PX4's `streams/STATUSTEXT.hpp` sends long text.
    let mut g = Gcs::new(OPEN);
    g.param("COM_DISARM_LAND", 1000.0);
    let texts = g.texts();
    let refused = texts.iter().find(|t| t.contains("COM_DISARM_LAND")).expect("a refusal");
    assert!(refused.len() > 50, "a long text: {refused:?}");
    assert!(refused.ends_with(']'), "the whole text arrived: {refused:?}");
}

#[test]
fn regress_13_sys_status_flags_extensions_only_when_used_and_has_the_geofence_bit() {
    // PX4 `streams/SYS_STATUS.hpp` never sets MAV_SYS_STATUS_EXTENSION_USED; MAVProxy's
    // fence module reports "fence breach" when the GEOFENCE health bit is clear.
    let mut g = Gcs::new(OPEN);
    g.run(1.5);
    let s = g
        .heard
        .iter()
        .rev()
        .find_map(|(_, x)| match x {
            Msg::Std(m::MavMessage::SYS_STATUS(s)) => Some(s.clone()),
            _ => None,
        })
        .expect("SYS_STATUS streams");
    use m::MavSysStatusSensor as S;
    assert!(!s.onboard_control_sensors_present.contains(S::MAV_SYS_STATUS_EXTENSION_USED));
    assert!(s.onboard_control_sensors_health.contains(S::MAV_SYS_STATUS_GEOFENCE));
}

/// The last SYS_STATUS heard.
fn sys_status(g: &Gcs) -> m::SYS_STATUS_DATA {
    g.heard
        .iter()
        .rev()
        .find_map(|(_, x)| match x {
            Msg::Std(m::MavMessage::SYS_STATUS(s)) => Some(s.clone()),
            _ => None,
        })
        .expect("SYS_STATUS streams")
}

#[test]
fn regress_13_the_geofence_is_enforced_with_gf_action_and_refuses_repositions_outside_it() {
    // PX4 `navigator/navigator_main.cpp` (geofence_breach_check, "Reposition is outside
    // geofence") and `geofence.cpp` (inclusion zones), GF_ACTION 2 Hold / 3 Return.
    use m::MavSysStatusSensor as S;
    let mut g = Gcs::new(OPEN);
    take_off(&mut g, 3.0);
    let (x, y) = latlon_e7(15.0, 0.0);
    assert_eq!(g.int(m::MavCmd::MAV_CMD_DO_REPOSITION, 0, [-1.0, 1.0, 0.0, NAN], x, y, amsl(3.0)), ACCEPTED);
    assert!(g.run_until(30.0, |g| (g.pos().x - 15.0).abs() < 0.3), "out at 15 m: {}", g.pos());
    // A fence that leaves the vehicle outside: a 10 m inclusion circle around home.
    let circle = [Item { p: [10.0, 0.0, 0.0, 0.0], ..Item::at(5003, 0, 0.0, 0.0, 0.0) }];
    let fence = m::MavMissionType::MAV_MISSION_TYPE_FENCE;
    assert_eq!(g.upload(&circle, fence).0, m::MavMissionResult::MAV_MISSION_ACCEPTED);
    assert!(g.run_until(1.0, |g| g.said("Geofence breached: holding")), "{:?}", g.texts());
    g.run(1.5);
    assert_eq!(g.sitl.mode(0), Px4Mode::Loiter);
    let hb = g.heard.iter().rev().find_map(|(_, x)| match x {
        Msg::Std(m::MavMessage::HEARTBEAT(h)) => Some(h.system_status),
        _ => None,
    });
    assert_eq!(hb, Some(m::MavState::MAV_STATE_CRITICAL), "a failsafe is in force");
    let s = sys_status(&g);
    assert!(s.onboard_control_sensors_present.contains(S::MAV_SYS_STATUS_GEOFENCE));
    assert!(!s.onboard_control_sensors_health.contains(S::MAV_SYS_STATUS_GEOFENCE), "breached");
    // GF_ACTION 3: the same breach returns the vehicle home, where it lands.
    g.param("GF_ACTION", f32::from_bits(3));
    assert_eq!(g.upload(&circle, fence).0, m::MavMissionResult::MAV_MISSION_ACCEPTED);
    assert!(g.run_until(1.0, |g| g.sitl.mode(0) == Px4Mode::Rtl), "Return on the breach");
    // 15 m out is beyond RTL_MIN_DIST: the full RTL_RETURN_ALT (60 m), down to RTL_DESCEND_ALT, land.
    assert!(
        g.run_until(400.0, |g| g.landed() && !g.armed()),
        "returned and landed: {} {:?} {:?} {:?}",
        g.pos(),
        g.status(),
        g.sitl.mode(0),
        g.texts()
    );
    assert!(g.pos().xy().norm() < 0.5);
    // Inside the fence now: a reposition out of it is refused.
    take_off(&mut g, 3.0);
    assert_eq!(g.int(m::MavCmd::MAV_CMD_DO_REPOSITION, 0, [-1.0, 1.0, 0.0, NAN], x, y, amsl(3.0)), ACCEPTED);
    g.run(10.0);
    assert!(g.said("Reposition is outside geofence"), "{:?}", g.texts());
    assert!(g.pos().xy().norm() < 1.0, "stayed inside: {}", g.pos());
    assert!(sys_status(&g).onboard_control_sensors_health.contains(S::MAV_SYS_STATUS_GEOFENCE));
}

#[test]
fn regress_13_land_start_lands_the_missions_way_or_is_cancelled_without_one() {
    // MAVProxy's `land` sends DO_LAND_START; PX4 `navigator_main.cpp` flies the mission
    // from its landing, or answers CANCELLED when the mission has none.
    let mut g = Gcs::new(OPEN);
    take_off(&mut g, 3.0);
    assert_eq!(g.long(m::MavCmd::MAV_CMD_DO_LAND_START, [0.0; 7]), m::MavResult::MAV_RESULT_CANCELLED);
    let items = [Item::at(16, 3, 5.0, 0.0, 3.0), Item::at(21, 3, 5.0, 5.0, 0.0)];
    g.upload(&items, MISSION);
    assert_eq!(g.long(m::MavCmd::MAV_CMD_DO_LAND_START, [0.0; 7]), ACCEPTED);
    assert!(g.run_until(60.0, |g| g.landed() && !g.armed()), "landed: {}", g.pos());
    assert!((g.pos() - fieldpilot::math::Vec3::new(5.0, 5.0, g.pos().z)).norm() < 0.5, "at the landing item");
    assert_eq!(g.reached(), vec![1], "straight to the landing");
}

#[test]
fn reposition_by_command_long_and_int_as_px4_reads_them() {
    // PX4 `commander/Commander.cpp`: param2 bit 0 (change mode) is required; `navigator_main.cpp`:
    // param5/6 lat/lon (COMMAND_LONG: f32 degrees, about 0.5 m of precision here), param7 AMSL,
    // NaN lat/lon (COMMAND_INT: INT32_MAX) = only the altitude changes.
    let mut g = Gcs::new(OPEN);
    take_off(&mut g, 3.0);
    let here = g.geo(fieldpilot::math::Vec3::new(4.0, -3.0, 0.0));
    let p = [-1.0, 0.0, 0.0, NAN, here.lat_deg as f32, here.lon_deg as f32, amsl(5.0)];
    assert_eq!(g.long(m::MavCmd::MAV_CMD_DO_REPOSITION, p), m::MavResult::MAV_RESULT_UNSUPPORTED, "no change-mode bit");
    let p = [-1.0, 1.0, 0.0, NAN, here.lat_deg as f32, here.lon_deg as f32, amsl(5.0)];
    assert_eq!(g.long(m::MavCmd::MAV_CMD_DO_REPOSITION, p), ACCEPTED);
    assert!(g.run_until(30.0, |g| (g.pos() - fieldpilot::math::Vec3::new(4.0, -3.0, 5.0)).norm() < 1.0), "{}", g.pos());
    g.run(3.0);
    let before = g.pos();
    assert_eq!(
        g.int(m::MavCmd::MAV_CMD_DO_REPOSITION, 0, [-1.0, 1.0, 0.0, NAN], i32::MAX, i32::MAX, amsl(3.0)),
        ACCEPTED
    );
    assert!(g.run_until(20.0, |g| (g.pos().z - 3.0).abs() < 0.2), "altitude only: {}", g.pos());
    assert!((g.pos().xy() - before.xy()).norm() < 0.5, "same place: {} vs {}", g.pos(), before);
    // x = y = 0x7ff80000 (a NaN cast to an integer): PX4 refuses it.
    let nan_int = 0x7ff8_0000;
    assert_eq!(
        g.int(m::MavCmd::MAV_CMD_DO_REPOSITION, 0, [-1.0, 1.0, 0.0, NAN], nan_int, nan_int, amsl(3.0)),
        m::MavResult::MAV_RESULT_DENIED
    );
}

#[test]
fn px4s_multicopter_mission_commands_are_flown_and_the_ones_it_refuses_are_refused() {
    // PX4 `navigator/mission_block.cpp` / `mission.cpp`: DO_CHANGE_SPEED, DO_JUMP (repeat
    // count), NAV_DELAY, ROI (a vehicle without a gimbal faces it), LOITER_UNLIM (held until
    // the mission is moved on). `mavlink_mission.cpp` has no NAV_LOITER_TURNS or CONDITION_YAW
    // (UNSUPPORTED at upload); CONDITION_DELAY passes the parser but not the feasibility check.
    let mut g = Gcs::new(OPEN);
    let items = [
        Item::at(22, 3, 0.0, 0.0, 3.0),
        Item::cmd(178, [1.0, 2.0, -1.0, 0.0]),
        Item::at(16, 3, 6.0, 0.0, 3.0),
        Item::cmd(177, [1.0, 1.0, 0.0, 0.0]),
        Item::cmd(93, [2.0, -1.0, -1.0, -1.0]),
        Item::at(195, 3, 0.0, 30.0, 0.0),
        Item::at(16, 3, 6.0, 8.0, 3.0),
        Item::at(17, 3, 0.0, 8.0, 3.0),
    ];
    assert_eq!(g.upload(&items, MISSION).0, m::MavMissionResult::MAV_MISSION_ACCEPTED);
    assert_eq!(g.long(m::MavCmd::MAV_CMD_MISSION_START, [0.0; 7]), ACCEPTED);
    assert!(g.run_until(120.0, |g| g.has_reached(6)), "{:?}", g.reached());
    // The jump ran items 1 and 2 once more; item 3 is reached when its count is spent.
    assert_eq!(g.reached(), vec![0, 1, 2, 1, 2, 3, 4, 5, 6]);
    assert!(g.said("jump to item 1"), "{:?}", g.texts());
    let t_of = |g: &Gcs, seq: u16, nth: usize| {
        g.heard
            .iter()
            .filter(|(_, x)| matches!(x, Msg::Std(m::MavMessage::MISSION_ITEM_REACHED(r)) if r.seq == seq))
            .nth(nth)
            .map(|(t, _)| *t)
            .unwrap()
    };
    assert!(t_of(&g, 4, 0) - t_of(&g, 3, 0) >= 2.0, "NAV_DELAY held 2 s");
    // On the way to item 7 (LOITER_UNLIM) the vehicle faces the ROI (30 m north); it then stays.
    g.run(15.0);
    let yaw = g.sitl.sim().vehicles()[0].state().attitude.euler_angles().2;
    let to_roi = (30.0 - g.pos().y).atan2(0.0 - g.pos().x);
    assert!((yaw - to_roi).abs() < 0.2, "faces the ROI: yaw {yaw:.2}, towards it {to_roi:.2}");
    g.run(30.0);
    assert!(!g.has_reached(7), "LOITER_UNLIM holds");
    assert!((g.pos() - fieldpilot::math::Vec3::new(0.0, 8.0, 3.0)).norm() < 0.5, "{}", g.pos());
    // What PX4 refuses.
    let mut g = Gcs::new(OPEN);
    for (cmd, frame) in [(18u16, 3u8), (115, 2)] {
        let it = if frame == 2 { Item::cmd(cmd, [0.0; 4]) } else { Item::at(cmd, frame, 1.0, 1.0, 3.0) };
        let (r, _) = g.upload(&[Item::at(22, 3, 0.0, 0.0, 3.0), it], MISSION);
        assert_eq!(r, m::MavMissionResult::MAV_MISSION_UNSUPPORTED, "command {cmd}");
    }
    let (r, _) = g.upload(&[Item::at(22, 3, 0.0, 0.0, 3.0), Item::cmd(112, [5.0, 0.0, 0.0, 0.0])], MISSION);
    assert_eq!(r, m::MavMissionResult::MAV_MISSION_ACCEPTED);
    assert_eq!(g.long(m::MavCmd::MAV_CMD_MISSION_START, [0.0; 7]), m::MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
    assert!(g.said("Mission rejected: item 2: unsupported cmd: 112"), "{:?}", g.texts());
}
