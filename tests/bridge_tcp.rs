//! The bridge's links to a fake autopilot. Over TCP (rust-mavlink's `tcpout:` connection): a
//! fake autopilot on an ephemeral TCP port streams heartbeat, proximity and odometry; the
//! bridge answers with an attitude setpoint stamped with the odometry's time. Over udpout: the
//! first frames are not lost. Every wait is bounded.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use fieldpilot::bridge::{Bridge, BridgeConfig};
use fieldpilot::link::bridge_server::{Endpoint, LinkOptions, run_bridge};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use fieldpilot::wire::Msg;
use fieldpilot::wire::dialect::std_msgs as m;
use fieldpilot::wire::frame::{decode, encode_v2};
use mavlink::MavHeader;
use std::io::{Read, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

#[test]
fn the_bridge_flies_over_tcp() {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let bridge = std::thread::spawn(move || {
        let mut b = Bridge::try_new(BridgeConfig::new(1), Quadrotor::new(VehicleParams::cf2x())).unwrap();
        b.set_goal(fieldpilot::math::Vec3::new(0.0, 2.0, 2.5), 0.0, &mut Vec::new());
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        let link = LinkOptions::new(Endpoint::Stream(format!("tcpout:127.0.0.1:{port}")), 1, 196);
        rt.block_on(run_bridge(b, link, stop2, |_| {})).unwrap()
    });
    listener.set_nonblocking(false).unwrap();
    let (mut s, _) = listener.accept().unwrap();
    s.set_read_timeout(Some(Duration::from_millis(100))).unwrap();
    let ap = MavHeader { system_id: 1, component_id: 1, sequence: 0 };
    let hb = fieldpilot::wire::messages::px4_heartbeat(
        6 << 16,
        m::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
        m::MavState::MAV_STATE_ACTIVE,
    );
    let scan = Msg::Std(m::MavMessage::OBSTACLE_DISTANCE(m::OBSTACLE_DISTANCE_DATA {
        time_usec: 0,
        distances: [201; 72],
        min_distance: 0,
        max_distance: 200,
        sensor_type: m::MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
        increment: 5,
        increment_f: 5.0,
        angle_offset: 0.0,
        frame: m::MavFrame::MAV_FRAME_BODY_FRD,
    }));
    let odo = |t_ms: u64| {
        fieldpilot::wire::messages::odometry(t_ms * 1000, [0.0, 0.0, -2.5], [1.0, 0.0, 0.0, 0.0], [0.0; 3], [0.0; 3])
    };
    let mut got = None;
    let mut buf = Vec::new();
    let end = Instant::now() + Duration::from_secs(10);
    let mut t_ms = 20;
    while got.is_none() && Instant::now() < end {
        for msg in [&hb, &scan, &odo(t_ms)] {
            s.write_all(&encode_v2(ap, msg)).unwrap();
        }
        t_ms += 20;
        let mut chunk = [0u8; 4096];
        if let Ok(n) = s.read(&mut chunk) {
            buf.extend_from_slice(&chunk[..n]);
            let mut frames = Vec::new();
            decode(&buf, &mut frames);
            got = frames.iter().find_map(|f| match &f.msg {
                Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(a)) if f.header.component_id == 196 => Some(a.time_boot_ms),
                _ => None,
            });
        }
    }
    stop.store(true, Ordering::Relaxed);
    // Wake the bridge's reader with one more frame, then let it go.
    let _ = s.write_all(&encode_v2(ap, &hb));
    drop(s);
    let summary = bridge.join().unwrap();
    let stamp = got.expect("a SET_ATTITUDE_TARGET over TCP");
    assert!(stamp >= 20 && stamp % 20 == 0, "stamped with an odometry time: {stamp}");
    assert!(summary.rx.frames >= 3 && summary.bridge.setpoints >= 1);
}

/// Reads frames from `s` until `pred` holds for one of them or `until` passes.
fn read_until(s: &mut std::net::TcpStream, until: Instant, mut pred: impl FnMut(&Msg) -> bool) -> bool {
    s.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
    let mut buf = Vec::new();
    while Instant::now() < until {
        let mut chunk = [0u8; 4096];
        match s.read(&mut chunk) {
            Ok(0) => return false,
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
            Err(_) => continue,
        }
        let mut frames = Vec::new();
        decode(&buf, &mut frames);
        if frames.iter().any(|f| pred(&f.msg)) {
            return true;
        }
    }
    false
}

fn is_text(msg: &Msg, needle: &str) -> bool {
    match msg {
        Msg::Std(m::MavMessage::STATUSTEXT(t)) => fieldpilot::wire::messages::statustext_chunk(t).0.contains(needle),
        _ => false,
    }
}

#[test]
fn regress_14_9_a_closed_tcp_link_is_reopened_with_back_off_and_the_goal_text_reaches_it() {
    // Issue #14 defect 9: the autopilot closed the TCP link and the bridge spun at 100 % CPU
    // for ever; defect 10: the --goto goal STATUSTEXT, made before the link was up, was lost
    // and no startup line was printed on TCP.
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let lines = Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
    let lines2 = lines.clone();
    let bridge = std::thread::spawn(move || {
        let mut b = Bridge::try_new(BridgeConfig::new(1), Quadrotor::new(VehicleParams::cf2x())).unwrap();
        let mut out = Vec::new();
        b.set_goal(fieldpilot::math::Vec3::new(0.0, 2.0, 2.5), 0.0, &mut out);
        b.queue(fieldpilot::wire::messages::statustext(
            m::MavSeverity::MAV_SEVERITY_INFO,
            "fieldpilot: goal set by --goto",
        ));
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        let link = LinkOptions::new(Endpoint::Stream(format!("tcpout:127.0.0.1:{port}")), 1, 196);
        let t0 = std::time::Instant::now();
        let cpu0 = cpu_time_s();
        let summary = rt
            .block_on(run_bridge(b, link, stop2, move |e| {
                if let fieldpilot::link::bridge_server::ShellEvent::Link(l) = e {
                    lines2.lock().unwrap().push(l.to_string())
                }
            }))
            .unwrap();
        (summary, cpu_time_s().zip(cpu0).map(|(a, b)| a - b), t0.elapsed().as_secs_f64())
    });
    // First connection: the held goal text arrives; then the autopilot closes the link.
    let (mut s, _) = listener.accept().unwrap();
    let got_goal =
        read_until(&mut s, Instant::now() + Duration::from_secs(5), |msg| is_text(msg, "goal set by --goto"));
    assert!(got_goal, "the goal STATUSTEXT made before the link was up reaches the autopilot");
    drop(s);
    // The bridge reopens it, after its back-off, and not in a loop.
    let closed = Instant::now();
    let (s2, _) = listener.accept().unwrap();
    let waited = closed.elapsed();
    assert!(waited >= Duration::from_millis(400), "reopened after a back-off, not at once: {waited:?}");
    // Leave the second connection open for 1 s without a frame: the bridge waits, idle.
    std::thread::sleep(Duration::from_secs(1));
    stop.store(true, Ordering::Relaxed);
    drop(s2);
    let (summary, cpu_s, wall_s) = bridge.join().unwrap();
    assert!(summary.reconnects >= 1, "{summary:?}");
    let lines = lines.lock().unwrap().clone();
    assert!(lines.iter().any(|l| l == "connected") && lines.iter().any(|l| l == "connected again"), "{lines:?}");
    if let Some(cpu_s) = cpu_s {
        assert!(cpu_s < 0.5 * wall_s, "the bridge used {cpu_s:.2} s of CPU in {wall_s:.2} s: a busy loop");
    }
}

/// This process's CPU time (user + system) from /proc, where there is one.
fn cpu_time_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// Over udpout the bridge's very first frames reach the autopilot: the first datagram holds
/// sequence 0, its heartbeat. Before, a freshly bound socket's write readiness was unknown to
/// the reactor, `try_send_to` said WouldBlock, and the first tick's frames (sequence 0 on) were
/// dropped: the autopilot heard of the bridge only at its next heartbeat, 1 s later (and `fly`
/// waited that second at every start, a third of a `fly --patrol` run's wall time).
#[test]
fn over_udpout_the_first_frame_the_bridge_sends_is_its_first_heartbeat() {
    let ap = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    ap.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let to = ap.local_addr().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let bridge = std::thread::spawn(move || {
        let b = Bridge::try_new(BridgeConfig::new(1), Quadrotor::new(VehicleParams::cf2x())).unwrap();
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        rt.block_on(run_bridge(b, LinkOptions::new(Endpoint::Out(to), 1, 196), stop2, |_| {})).unwrap()
    });
    let mut buf = [0u8; 2048];
    let n = ap.recv(&mut buf).expect("a datagram from the bridge within 5 s");
    stop.store(true, Ordering::Relaxed);
    let mut frames = Vec::new();
    decode(&buf[..n], &mut frames);
    let first = frames.first().expect("a MAVLink frame");
    assert_eq!(first.header.sequence, 0, "frames before it were lost");
    assert!(matches!(first.msg, Msg::Std(m::MavMessage::HEARTBEAT(_))), "{:?}", first.msg);
    bridge.join().unwrap();
}
