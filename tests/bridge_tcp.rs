//! The bridge over a TCP autopilot link (rust-mavlink's `tcpout:` connection): a fake
//! autopilot on an ephemeral TCP port streams heartbeat, proximity and odometry; the bridge
//! answers with an attitude setpoint stamped with the odometry's time. Every wait is bounded.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use fieldpilot::bridge::{Bridge, BridgeConfig};
use fieldpilot::link::bridge_server::{Endpoint, run_bridge};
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
        rt.block_on(run_bridge(b, Endpoint::Stream(format!("tcpout:127.0.0.1:{port}")), 1, 196, stop2, |_| {})).unwrap()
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
