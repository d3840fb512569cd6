//! Issue #31: the bridge on real autopilots as a user meets them, against the fake ArduCopter of
//! `tests/common/copter.rs` (in-process) and over real UDP. One test per defect, numbered as in
//! the issue: (1) the clean stop was fire-and-forget — one BRAKE, the process gone 2-16 ms
//! later, acknowledged or not; (3) the bridge left ArduCopter's GUID_TIMEOUT at 0.5 s for good.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use common::copter::*;
use fieldpilot::bridge::{BridgeConfig, Output, StopReport};
use fieldpilot::math::Vec3;
use fieldpilot::wire::Msg;
use fieldpilot::wire::dialect::std_msgs as m;

fn cfg(output: Output) -> BridgeConfig {
    BridgeConfig { output, ..BridgeConfig::new(1) }
}

/// Flies towards (8, 0) north for `secs`, then stops the bridge cleanly: the report, with the
/// fake answering everything the stop sends meanwhile.
fn fly_then_stop(l: &mut Loop, secs: f64) -> StopReport {
    l.b.set_goal(Vec3::new(0.0, 8.0, 2.5), 0.0, &mut Vec::new());
    l.run_until(secs);
    let mut out = Vec::new();
    l.b.begin_stop(l.ap.t_s, &mut out);
    l.deliver(out);
    loop {
        let t = l.ap.t_s + 0.02;
        l.run_until(t);
        let mut out = Vec::new();
        let r = l.b.stop_step(l.ap.t_s, &mut out);
        l.deliver(out);
        if let Some(r) = r {
            return r;
        }
        assert!(l.ap.t_s < secs + 10.0, "the stop never ended");
    }
}

fn set_modes(l: &Loop) -> usize {
    l.sent
        .iter()
        .filter(|(_, msg)| {
            matches!(msg, Msg::Std(m::MavMessage::COMMAND_LONG(c)) if c.command == m::MavCmd::MAV_CMD_DO_SET_MODE)
        })
        .count()
}

#[test]
fn regress_31_1_the_clean_stop_waits_for_brake_to_be_acknowledged_and_seen() {
    for output in [Output::Attitude, Output::Position] {
        // GIVEN the bridge flying an ArduCopter in GUIDED
        let mut l = Loop::new(FakeCopter::new(GUIDED, true), cfg(output));
        let before = set_modes(&l);
        // WHEN it stops
        let r = fly_then_stop(&mut l, 3.0);
        // THEN BRAKE is acknowledged and seen in a HEARTBEAT before it is done, and the vehicle is in it
        assert_eq!(r.commanded.as_deref(), Some("BRAKE"), "{output:?}");
        assert!(r.acknowledged && r.confirmed, "{output:?}: {r}");
        assert_eq!(l.ap.mode, BRAKE);
        assert!(r.elapsed_s < 1.5, "{output:?}: {r}");
        assert!(set_modes(&l) > before);
    }
}

#[test]
fn regress_31_1_a_lost_brake_is_sent_again_until_it_is_taken() {
    let mut ap = FakeCopter::new(GUIDED, true);
    let mut l = Loop::new(FakeCopter::new(GUIDED, true), cfg(Output::Attitude));
    l.b.set_goal(Vec3::new(0.0, 8.0, 2.5), 0.0, &mut Vec::new());
    l.run_until(2.0);
    // The first two BRAKEs are lost on the way.
    l.ap.drop_set_modes = 2;
    let n0 = set_modes(&l);
    let mut out = Vec::new();
    l.b.begin_stop(l.ap.t_s, &mut out);
    l.deliver(out);
    let r = loop {
        let t = l.ap.t_s + 0.02;
        l.run_until(t);
        let mut out = Vec::new();
        let r = l.b.stop_step(l.ap.t_s, &mut out);
        l.deliver(out);
        if let Some(r) = r {
            break r;
        }
    };
    assert!(r.acknowledged && r.confirmed, "{r}");
    assert!(set_modes(&l) - n0 >= 3, "BRAKE three times: {}", set_modes(&l) - n0);
    assert_eq!(l.ap.mode, BRAKE);
    // An autopilot that never answers: the stop gives up at its timeout and says so.
    ap.drop_set_modes = u32::MAX;
    let mut l = Loop::new(ap, cfg(Output::Attitude));
    l.b.set_goal(Vec3::new(0.0, 8.0, 2.5), 0.0, &mut Vec::new());
    l.run_until(2.0);
    l.ap.drop_set_modes = u32::MAX;
    let r = fly_then_stop(&mut l, 2.5);
    assert!(!r.acknowledged && !r.confirmed && r.to_string().contains("NOT confirmed"), "{r}");
    assert!(r.elapsed_s <= 3.0 + 0.1, "bounded: {r}");
}

#[test]
fn regress_31_3_guid_timeout_is_set_back_and_one_left_behind_is_noticed() {
    // The bridge shortens GUID_TIMEOUT 3 -> 0.5 s to fly; its stop sets it back to 3 s.
    let mut l = Loop::new(FakeCopter::new(GUIDED, true), cfg(Output::Attitude));
    l.b.set_goal(Vec3::new(0.0, 8.0, 2.5), 0.0, &mut Vec::new());
    l.run_until(1.0);
    assert!((l.ap.guid_timeout_s - 0.5).abs() < 1e-6);
    assert_eq!(l.b.changed_params(), [("GUID_TIMEOUT".to_string(), 3.0)]);
    let r = fly_then_stop(&mut l, 2.0);
    assert_eq!(r.restored, [("GUID_TIMEOUT".to_string(), 3.0, true)], "{r}");
    assert!((l.ap.guid_timeout_s - 3.0).abs() < 1e-6, "GUID_TIMEOUT {} s", l.ap.guid_timeout_s);
    assert!(l.b.changed_params().is_empty());
    // A bridge killed before its stop left it at 0.5 s; the next one is told (the shell's
    // record) and sets it back when it stops, and says so.
    let mut ap = FakeCopter::new(GUIDED, true);
    ap.guid_timeout_s = 0.5;
    let mut l = Loop::new(ap, cfg(Output::Attitude));
    l.b.left_behind("GUID_TIMEOUT", 3.0);
    let r = fly_then_stop(&mut l, 2.0);
    assert!(l.texts().contains("left so by an earlier bridge"), "{}", l.texts());
    assert_eq!(r.restored, [("GUID_TIMEOUT".to_string(), 3.0, true)], "{r}");
    assert!((l.ap.guid_timeout_s - 3.0).abs() < 1e-6);
}

/// A PX4-like autopilot on a TCP socket (OFFBOARD 6 << 16, Hold 4 << 16 | 3 << 24): heartbeats
/// at 1 Hz and when asked, odometry and an empty scan every 20 ms, DO_SET_MODE taken and
/// acknowledged. Returns (the modes it was set to with their times, when the link closed).
fn tcp_px4(listener: std::net::TcpListener, stop_after: std::time::Duration) -> (Vec<(f64, u32)>, f64) {
    use fieldpilot::wire::frame::{decode, encode_v2};
    use std::io::{Read, Write};
    let (mut s, _) = listener.accept().unwrap();
    s.set_read_timeout(Some(std::time::Duration::from_millis(10))).unwrap();
    let t0 = std::time::Instant::now();
    let ap = mavlink::MavHeader { system_id: 1, component_id: 1, sequence: 0 };
    let (mut mode, mut last_hb, mut next_state) = (6u32 << 16, -10.0f64, 0.0f64);
    let mut modes = Vec::new();
    let mut buf = Vec::new();
    loop {
        let t = t0.elapsed().as_secs_f64();
        let mut out = Vec::new();
        if t - last_hb >= 1.0 {
            last_hb = t;
            let armed = m::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
            out.push(fieldpilot::wire::messages::px4_heartbeat(mode, armed, m::MavState::MAV_STATE_ACTIVE));
        }
        if t >= next_state {
            next_state += 0.02;
            let ms = (t * 1000.0) as u64;
            out.push(Msg::Std(m::MavMessage::OBSTACLE_DISTANCE(m::OBSTACLE_DISTANCE_DATA {
                time_usec: ms * 1000,
                distances: [201; 72],
                max_distance: 200,
                increment: 5,
                increment_f: 5.0,
                frame: m::MavFrame::MAV_FRAME_BODY_FRD,
                ..Default::default()
            })));
            out.push(fieldpilot::wire::messages::odometry(
                ms * 1000,
                [0.0, 0.0, -2.5],
                [1.0, 0.0, 0.0, 0.0],
                [0.0; 3],
                [0.0; 3],
            ));
        }
        for msg in &out {
            if s.write_all(&encode_v2(ap, msg)).is_err() {
                return (modes, t);
            }
        }
        let mut chunk = [0u8; 4096];
        match s.read(&mut chunk) {
            Ok(0) => return (modes, t),
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
            Err(_) => {}
        }
        let mut frames = Vec::new();
        // Whole MAVLink 2 frames off the front of the byte stream; a partial one waits.
        while let Some(start) = buf.iter().position(|&b| b == 0xFD) {
            buf.drain(..start);
            if buf.len() < 3 {
                break;
            }
            let len = 12 + buf[1] as usize + if buf[2] & 1 == 1 { 13 } else { 0 };
            if buf.len() < len {
                break;
            }
            decode(&buf[..len], &mut frames);
            buf.drain(..len);
        }
        for f in frames {
            if let Msg::Std(m::MavMessage::COMMAND_LONG(c)) = &f.msg {
                let result = match c.command {
                    m::MavCmd::MAV_CMD_DO_SET_MODE => {
                        mode = (c.param2 as u32) << 16 | (c.param3 as u32) << 24;
                        modes.push((t, mode));
                        m::MavResult::MAV_RESULT_ACCEPTED
                    }
                    m::MavCmd::MAV_CMD_REQUEST_MESSAGE if c.param1 == 0.0 => {
                        last_hb = -10.0;
                        m::MavResult::MAV_RESULT_ACCEPTED
                    }
                    _ => m::MavResult::MAV_RESULT_UNSUPPORTED,
                };
                let ack = Msg::Std(m::MavMessage::COMMAND_ACK(m::COMMAND_ACK_DATA {
                    command: c.command,
                    result,
                    target_system: f.header.system_id as u8,
                    target_component: f.header.component_id,
                    ..Default::default()
                }));
                let _ = s.write_all(&encode_v2(ap, &ack));
            }
        }
        if t > stop_after.as_secs_f64() + 20.0 {
            return (modes, t);
        }
    }
}

#[test]
fn regress_31_1_over_tcp_the_autopilot_has_taken_hold_before_the_link_closes() {
    // Over TCP ArduCopter read the old fire-and-forget stop only when the next client
    // connected. Now the bridge keeps the link until the autopilot has acknowledged the
    // stop's mode and shown it.
    use fieldpilot::link::bridge_server::{Endpoint, LinkOptions, run_bridge};
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let fake = std::thread::spawn(move || tcp_px4(listener, std::time::Duration::from_secs(3)));
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let bridge = std::thread::spawn(move || {
        let c = BridgeConfig { autopilot: Some(fieldpilot::bridge::profile::Profile::Px4), ..cfg(Output::Attitude) };
        let mut b = fieldpilot::bridge::Bridge::try_new(
            c,
            fieldpilot::vehicle::Quadrotor::new(fieldpilot::vehicle::VehicleParams::cf2x()),
        )
        .unwrap();
        b.set_goal(Vec3::new(0.0, 2.0, 2.5), 0.0, &mut Vec::new());
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        let link = LinkOptions::new(Endpoint::Stream(format!("tcpout:127.0.0.1:{port}")), 1, 196);
        rt.block_on(run_bridge(b, link, stop2, |_| {})).unwrap()
    });
    std::thread::sleep(std::time::Duration::from_secs(2));
    stop.store(true, Ordering::Relaxed);
    let summary = bridge.join().unwrap();
    let (modes, closed_s) = fake.join().unwrap();
    let hold = (4u32 << 16) | (3 << 24);
    let r = summary.stop.expect("a stop report");
    assert!(r.acknowledged && r.confirmed, "{r}");
    let held_at = modes.iter().find(|(_, m)| *m == hold).map(|(t, _)| *t).expect("Hold asked for");
    assert!(held_at < closed_s, "Hold at {held_at:.3} s, link closed at {closed_s:.3} s");
}
