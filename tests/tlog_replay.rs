//! A committed telemetry log replayed through the bridge (rust-mavlink's
//! `process_log_files` habit): `tests/data/corridor_onboard.tlog` holds what an autopilot
//! (`fieldpilot sim`, the corridor world, vehicle 1 in the air) sent a companion computer on
//! its onboard link for 3 s — heartbeats, ODOMETRY, OBSTACLE_DISTANCE_3D, the other streams —
//! as MAVProxy writes tlogs. Fed to a bridge flying 3 m south (between the pillars), every state must be answered
//! once with a setpoint stamped with its time (from the first with proximity), the estimate must be the log's last state, and
//! the setpoints must be the ones the bridge computed when the log was made (a digest).
//!
//! Re-make the log (and re-mint the digest) with
//! `cargo test --release --test tlog_replay -- --ignored --nocapture`, only when the
//! simulator's output is meant to change.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use fieldpilot::bridge::{Bridge, BridgeConfig};
use fieldpilot::link::loopback::{Direction, Loopback, LoopbackConfig};
use fieldpilot::math::Vec3;
use fieldpilot::sitl::{Sitl, SitlConfig};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use fieldpilot::wire::dialect::std_msgs as m;
use fieldpilot::wire::frame::encode_v2;
use fieldpilot::wire::{Msg, tlog};
use fieldpilot::world::World;
use mavlink::{MavHeader, Message};

const LOG: &str = "tests/data/corridor_onboard.tlog";
/// 2026-12-15 00:00:00 UTC in µs: the log's clock starts here.
const EPOCH_US: u64 = 1_797_292_800_000_000;
const GOAL_NED: [f64; 3] = [-3.0, 0.0, -2.5];

fn bridge() -> Bridge {
    // The paper's controller 1, as when the log and its digest were made, pinned whatever
    // the bridge's default.
    let c = BridgeConfig { apf: fieldpilot::control::apf::ApfParams::default(), shaping: None, ..BridgeConfig::new(1) };
    let mut b = Bridge::try_new(c, Quadrotor::new(VehicleParams::cf2x())).unwrap();
    b.set_goal(fieldpilot::frames::ned_to_enu(&Vec3::from(GOAL_NED)), 0.0, &mut Vec::new());
    b
}

fn digest(out: &[Msg]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for msg in out {
        if let Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(s)) = msg {
            for v in [s.q[0], s.q[1], s.q[2], s.q[3], s.thrust] {
                for b in v.to_bits().to_le_bytes() {
                    h = (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
                }
            }
            for b in s.time_boot_ms.to_le_bytes() {
                h = (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
            }
        }
    }
    h
}

#[test]
fn a_committed_onboard_tlog_replayed_through_the_bridge_gives_its_setpoints() {
    const GOLDEN: u64 = 0x5fd2837c35e507c3;
    let bytes = std::fs::read(LOG).unwrap();
    let (records, st) = tlog::read(&bytes);
    assert_eq!(st.rejected(), 0, "every frame of the log decodes");
    let count = |id: u32| records.iter().filter(|r| r.frame.msg.message_id() == id).count();
    let odometry = count(331);
    let (heartbeats, closest) = (count(0), count(11037));
    assert!(odometry >= 100 && heartbeats >= 3 && closest > 0, "a 3 s log: {odometry} {heartbeats} {closest}");
    let mut b = bridge();
    let mut out = Vec::new();
    let t0 = records[0].time_us;
    let mut last_state = None;
    for r in &records {
        let now = (r.time_us - t0) as f64 * 1e-6;
        if let Msg::Std(m::MavMessage::ODOMETRY(o)) = &r.frame.msg {
            last_state = Some([o.x, o.y, o.z]);
        }
        b.handle(&r.frame.msg, r.frame.header.system_id as u8, r.frame.header.component_id, now, &mut out);
        b.tick(now, &mut out);
    }
    let setpoints: Vec<u32> = out
        .iter()
        .filter_map(|msg| match msg {
            Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(s)) => Some(s.time_boot_ms),
            _ => None,
        })
        .collect();
    let stamps: Vec<u32> = records
        .iter()
        .filter_map(|r| match &r.frame.msg {
            Msg::Std(m::MavMessage::ODOMETRY(o)) => Some((o.time_usec / 1000) as u32),
            _ => None,
        })
        .collect();
    // The first tick's state is not answered: it is closed by LOCAL_POSITION_NED (ODOMETRY
    // arrives later in the tick and repeats its time), before that tick's first proximity
    // message, so the bridge does not yet fly. Every later state is answered once.
    assert_eq!(setpoints, stamps[1..], "every state answered once, stamped with its own time");
    let e = b.estimate().unwrap();
    let ned = fieldpilot::frames::enu_to_ned(&e.position_m);
    let last = last_state.unwrap();
    assert!((0..3).all(|k| (ned[k] - f64::from(last[k])).abs() < 1e-6), "{ned} vs {last:?}");
    let h = digest(&out);
    println!(
        "tlog replay: {} records, {odometry} ODOMETRY, {} setpoints, digest {h:#018x}",
        records.len(),
        setpoints.len()
    );
    assert_eq!(h, GOLDEN, "the bridge answers the log differently (see this file's header)");
}

/// Makes the log: the corridor world's vehicle 1 in the air, a bridge flying 3 m south (between the pillars), 3 s
/// in-process; every message the simulator's onboard link delivered to the bridge is
/// written, in order, with the simulated time.
#[test]
#[ignore]
fn make_the_log() {
    let world = World::from_file(std::path::Path::new("missions/worlds/corridor.toml")).unwrap().only_vehicle(0);
    let mut cfg = SitlConfig::new(world, Quadrotor::new(VehicleParams::cf2x()));
    cfg.start_on_ground = false;
    cfg.unix_boot_us = EPOCH_US;
    let mut lb = Loopback::new(Sitl::try_new(cfg).unwrap(), vec![bridge()], LoopbackConfig::default());
    let mut log = Vec::new();
    let mut seq = 0u8;
    while lb.sitl.time_s() < 3.0 {
        lb.step(&mut |d: Direction, msg: &Msg, t: f64| {
            if d == Direction::ToBridge(0) {
                let t_us = EPOCH_US + (t * 1e6).round() as u64;
                let f = encode_v2(MavHeader { system_id: 1, component_id: 1, sequence: seq }, msg);
                seq = seq.wrapping_add(1);
                tlog::write_record(&mut log, t_us, &f).unwrap();
            }
            true
        });
    }
    std::fs::create_dir_all("tests/data").unwrap();
    std::fs::write(LOG, &log).unwrap();
    println!("wrote {LOG}: {} bytes", log.len());
}
