//! A MISSION_START delivered twice must not disturb the mission being flown.
//!
//! Ground stations retry a command whose COMMAND_ACK did not come back (pymavlink scripts,
//! MAVSDK: 3 tries), and a lossy link duplicates; MAVLink asks that commands be idempotent for
//! that reason (mavlink.io, "Redundancy and Message/Command De-duplication"). Under the
//! combined-fault mission test's 5 % loss each way, the first ACK is lost in about one run in
//! ten and the script's retry reaches the bridge a second into the flight. The old bridge then
//! dropped the flight, downloaded the mission again and resumed at the autopilot's
//! MISSION_CURRENT — which lags the bridge's own progress whenever a MISSION_SET_CURRENT is
//! lost (it has no answer; the bridge repeats it every 0.5 s): the vehicle turned back to the
//! item it had just reached.
//!
//! Here the bridge and the simulator are wired in-process; once the first item is reached the
//! bridge's MISSION_SET_CURRENTs are dropped for a while (the autopilot's MISSION_CURRENT
//! lags), and MISSION_START arrives again.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]
#![allow(deprecated)] // MISSION_SET_CURRENT: what the bridge sends (PX4 and ArduPilot still take it)

mod common;

use fieldpilot::wire::MavId;

use common::{forest_crossing_in_the_air, mission_start};
use fieldpilot::link::loopback::Direction;
use fieldpilot::wire::Msg;
use fieldpilot::wire::dialect::std_msgs as m;

#[derive(Debug, Default)]
struct Seen {
    /// MISSION_ITEM_REACHED from the bridge, in order.
    reached: Vec<u16>,
    /// COMMAND_ACK results for MISSION_START.
    start_acks: Vec<m::MavResult>,
    /// Statustexts from the bridge.
    texts: Vec<String>,
    /// Simulated time until which MISSION_SET_CURRENT does not reach the sim.
    drop_set_current_until_s: f64,
}

/// Flies `missions/forest_crossing.plan` (take-off, a waypoint, land) from the air; with
/// `repeat`, MISSION_START comes again `repeat_after_s` after the first item is reached.
fn fly(repeat: bool, repeat_after_s: f64) -> (Seen, bool) {
    let mut lb = forest_crossing_in_the_air(0.1);
    let mut seen = Seen::default();
    let pass = |d: Direction, msg: &Msg, t: f64, seen: &mut Seen| {
        if !matches!(d, Direction::ToSim(_)) {
            return true;
        }
        match msg {
            Msg::Std(m::MavMessage::MISSION_ITEM_REACHED(r)) => {
                if seen.reached.is_empty() {
                    seen.drop_set_current_until_s = t + 3.0;
                }
                seen.reached.push(r.seq);
            }
            Msg::Std(m::MavMessage::COMMAND_ACK(a)) if a.command == m::MavCmd::MAV_CMD_MISSION_START => {
                seen.start_acks.push(a.result);
            }
            Msg::Std(m::MavMessage::STATUSTEXT(s)) => seen.texts.push(s.text.to_str().unwrap_or("?").to_owned()),
            Msg::Std(m::MavMessage::MISSION_SET_CURRENT(_)) => return t >= seen.drop_set_current_until_s,
            _ => {}
        }
        true
    };
    let start = mission_start();
    lb.to_bridge(0, &start, MavId::new(245, 190), &mut |d, msg, t| pass(d, msg, t, &mut seen));
    let mut repeated_at = None;
    let mut landed = false;
    while lb.sitl.time_s() < 90.0 {
        lb.step(&mut |d, msg, t| pass(d, msg, t, &mut seen));
        let t = lb.sitl.time_s();
        if repeat
            && repeated_at.is_none()
            && !seen.reached.is_empty()
            && t >= seen.drop_set_current_until_s - 3.0 + repeat_after_s
        {
            repeated_at = Some(t);
            lb.to_bridge(0, &start, MavId::new(245, 190), &mut |d, msg, t| pass(d, msg, t, &mut seen));
        }
        if lb.sitl.sim().vehicles()[0].status() == fieldpilot::sim::VehicleStatus::Landed && !lb.sitl.armed(0) {
            landed = true;
            break;
        }
    }
    assert!(!repeat || repeated_at.is_some(), "the repeat was sent: {seen:?}");
    (seen, landed)
}

#[test]
fn a_repeated_mission_start_in_flight_is_acknowledged_and_the_flight_goes_on_at_its_own_item() {
    for after_s in [0.1, 0.5, 1.0] {
        let (seen, landed) = fly(true, after_s);
        assert_eq!(seen.start_acks, [m::MavResult::MAV_RESULT_ACCEPTED; 2], "{after_s} s: {seen:?}");
        assert!(landed, "{after_s} s: the mission ended landed and disarmed: {seen:?}");
        // Every item reported reached once, in order: no turning back to a reached item.
        assert_eq!(seen.reached, [0, 1, 2], "{after_s} s: {seen:?}");
        assert!(
            seen.texts.iter().any(|t| t.contains("mission unchanged, flying on at item 1")),
            "{after_s} s: {seen:?}"
        );
    }
}

#[test]
fn without_the_repeat_the_same_flight_reports_each_item_once() {
    let (seen, landed) = fly(false, 0.0);
    assert!(landed, "{seen:?}");
    assert_eq!(seen.reached, [0, 1, 2], "{seen:?}");
}
