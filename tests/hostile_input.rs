//! Hostile input into the simulator's and the bridge's message handling (issue #7, bounded
//! here; `FP_FUZZ_CASES=100000 cargo test --release --test hostile_input` for a long run):
//! random bytes and valid frames with hostile field values (NaN/inf, huge counts, every
//! command id, names without NUL) never panic, never make the simulated state non-finite,
//! and never make the bridge send a non-finite setpoint; rejections are counted.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use fieldpilot::bridge::{Bridge, BridgeConfig};
use fieldpilot::sitl::{Outgoing, Sitl, SitlConfig, SitlStats};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use fieldpilot::wire::Msg;
use fieldpilot::wire::dialect::{own, std_msgs as m};
use fieldpilot::wire::frame::{Frame, RxStats, decode, encode_v2};
use fieldpilot::wire::messages::{odometry, px4_heartbeat};
use fieldpilot::world::{Cylinder, VehicleSpec, World};
use mavlink::{MavHeader, MavlinkVersion};
use num_traits::FromPrimitive;
use proptest::prelude::*;

fn world() -> World {
    let v = |n: &str, x: f64| VehicleSpec {
        name: n.into(),
        start_m: [x, 0.0, 2.5],
        start_yaw_rad: 0.0,
        target_m: [x, 5.0, 2.5],
        target_yaw_rad: 0.0,
    };
    World::new("t", vec![v("a", 0.0), v("b", 3.0)], vec![Cylinder { x_m: 1.5, y_m: 2.0, radius_m: 0.5, height_m: 5.0 }])
}

/// f32 values a hostile sender would pick.
fn hostile_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        Just(f32::NAN),
        Just(f32::INFINITY),
        Just(f32::NEG_INFINITY),
        Just(f32::MAX),
        Just(-f32::MAX),
        Just(0.0f32),
        Just(1.0f32),
        Just(-1.0f32),
        Just(21196.0f32),
        -1e6f32..1e6f32,
        -2.0f32..2.0f32,
    ]
}

fn name16() -> impl Strategy<Value = [u8; 16]> {
    prop_oneof![
        proptest::array::uniform16(any::<u8>()),
        Just(*b"MIS_TAKEOFF_ALTX"),
        Just(*b"FP_LAMBDA\0\0\0\0\0\0\0"),
        Just(*b"COM_OF_LOSS_T\0\0\0"),
    ]
}

fn hostile_msg() -> impl Strategy<Value = Msg> {
    let cmd = (0u16..1200, proptest::array::uniform7(hostile_f32()), 0u8..4, 0u8..255).prop_map(|(c, p, sys, comp)| {
        Msg::Std(m::MavMessage::COMMAND_LONG(m::COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command: m::MavCmd::from_u16(c).unwrap_or(m::MavCmd::MAV_CMD_DO_SET_MODE),
            target_system: sys,
            target_component: comp,
            confirmation: 0,
        }))
    });
    let att = (proptest::array::uniform4(hostile_f32()), hostile_f32(), 0u8..=255, any::<u32>()).prop_map(
        |(q, t, mask, ms)| {
            Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(m::SET_ATTITUDE_TARGET_DATA {
                time_boot_ms: ms,
                q,
                body_roll_rate: t,
                body_pitch_rate: t,
                body_yaw_rate: t,
                thrust: t,
                target_system: 1,
                target_component: 1,
                type_mask: m::AttitudeTargetTypemask::from_bits_truncate(mask),
                thrust_body: [t; 3],
            }))
        },
    );
    let pos = (proptest::array::uniform6(hostile_f32()), any::<u16>(), 0u8..20).prop_map(|(v, mask, frame)| {
        Msg::Std(m::MavMessage::SET_POSITION_TARGET_LOCAL_NED(m::SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: 0,
            x: v[0],
            y: v[1],
            z: v[2],
            vx: v[3],
            vy: v[4],
            vz: v[5],
            afx: 0.0,
            afy: 0.0,
            afz: 0.0,
            yaw: v[0],
            yaw_rate: 0.0,
            type_mask: m::PositionTargetTypemask::from_bits_truncate(mask),
            target_system: 1,
            target_component: if frame % 2 == 0 { 1 } else { 196 },
            coordinate_frame: m::MavFrame::from_u8(frame).unwrap_or(m::MavFrame::MAV_FRAME_LOCAL_NED),
        }))
    });
    let motors = (any::<u8>(), proptest::array::uniform8(hostile_f32())).prop_map(|(count, u)| {
        Msg::Own(own::MavMessage::FIELDPILOT_MOTOR_SETPOINT(own::FIELDPILOT_MOTOR_SETPOINT_DATA {
            time_boot_ms: 0,
            target_system: 1,
            target_component: 1,
            count,
            flags: own::FieldpilotMotorSetpointFlags::empty(),
            motors: u,
        }))
    });
    let count = any::<u16>().prop_map(|c| {
        Msg::Std(m::MavMessage::MISSION_COUNT(m::MISSION_COUNT_DATA {
            count: c,
            target_system: 1,
            target_component: 1,
            mission_type: m::MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        }))
    });
    let item = (
        any::<u16>(),
        0u16..500,
        0u8..20,
        proptest::array::uniform4(hostile_f32()),
        any::<i32>(),
        any::<i32>(),
        hostile_f32(),
    )
        .prop_map(|(seq, c, frame, p, x, y, z)| {
            Msg::Std(m::MavMessage::MISSION_ITEM_INT(m::MISSION_ITEM_INT_DATA {
                param1: p[0],
                param2: p[1],
                param3: p[2],
                param4: p[3],
                x,
                y,
                z,
                seq: seq % 4,
                command: m::MavCmd::from_u16(c).unwrap_or(m::MavCmd::MAV_CMD_NAV_WAYPOINT),
                target_system: 1,
                target_component: 1,
                frame: m::MavFrame::from_u8(frame).unwrap_or(m::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT),
                current: 0,
                autocontinue: 1,
                mission_type: m::MavMissionType::MAV_MISSION_TYPE_MISSION,
            }))
        });
    let param = (name16(), hostile_f32(), 0u8..2).prop_map(|(id, v, which)| {
        Msg::Std(m::MavMessage::PARAM_SET(m::PARAM_SET_DATA {
            param_value: v,
            target_system: 1,
            target_component: if which == 0 { 1 } else { 196 },
            param_id: id.into(),
            param_type: m::MavParamType::MAV_PARAM_TYPE_REAL32,
        }))
    });
    let read = (name16(), any::<i16>()).prop_map(|(id, idx)| {
        Msg::Std(m::MavMessage::PARAM_REQUEST_READ(m::PARAM_REQUEST_READ_DATA {
            param_index: idx,
            target_system: 1,
            target_component: 1,
            param_id: id.into(),
        }))
    });
    let od = (proptest::array::uniform32(any::<u16>()), hostile_f32(), hostile_f32(), any::<u8>()).prop_map(
        |(d, inc, off, i8)| {
            let mut distances = [u16::MAX; 72];
            distances[..32].copy_from_slice(&d);
            Msg::Std(m::MavMessage::OBSTACLE_DISTANCE(m::OBSTACLE_DISTANCE_DATA {
                time_usec: 0,
                distances,
                min_distance: 0,
                max_distance: 200,
                sensor_type: m::MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
                increment: i8,
                increment_f: inc,
                angle_offset: off,
                frame: m::MavFrame::MAV_FRAME_BODY_FRD,
            }))
        },
    );
    let odo = (proptest::array::uniform4(hostile_f32()), proptest::array::uniform6(hostile_f32()), any::<u64>())
        .prop_map(|(q, v, t)| odometry(t, [v[0], v[1], v[2]], q, [v[3], v[4], v[5]], [v[0], 0.0, 0.0]));
    let o3d = (proptest::array::uniform3(hostile_f32()), hostile_f32(), any::<u32>(), any::<u16>()).prop_map(
        |(p, mx, t, id)| {
            Msg::Std(m::MavMessage::OBSTACLE_DISTANCE_3D(m::OBSTACLE_DISTANCE_3D_DATA {
                time_boot_ms: if t % 3 == 0 { t } else { t % 100 },
                x: p[0],
                y: p[1],
                z: p[2],
                min_distance: 0.0,
                max_distance: mx,
                obstacle_id: if id % 2 == 0 { 1 } else { id },
                sensor_type: m::MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
                frame: m::MavFrame::MAV_FRAME_BODY_FRD,
            }))
        },
    );
    prop_oneof![cmd, att, pos, motors, count, item, param, read, od, odo, o3d]
}

/// Cases per property: 300 in the test command, `FP_FUZZ_CASES` for long runs.
fn cases() -> u32 {
    std::env::var("FP_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(300)
}

fn no_nan_setpoint(out: &[Msg]) -> bool {
    out.iter().all(|msg| match msg {
        Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(s)) => {
            s.q.iter().all(|x| x.is_finite()) && s.thrust.is_finite() && (0.0..=1.0).contains(&s.thrust)
        }
        Msg::Own(own::MavMessage::FIELDPILOT_MOTOR_SETPOINT(s)) => {
            s.motors[..4].iter().all(|x| x.is_finite() && (0.0..=1.0).contains(x))
        }
        _ => true,
    })
}

/// How a frame is damaged on the way.
#[derive(Debug, Clone)]
enum Damage {
    None,
    /// Cut after this many bytes (mod the frame length).
    Truncate(usize),
    /// This byte (mod the length) XORed with a non-zero mask.
    Flip(usize, u8),
    /// The length byte replaced.
    Length(u8),
    /// The signed flag set with 13 random bytes of "signature".
    FakeSignature([u8; 13]),
}

fn damage() -> impl Strategy<Value = Damage> {
    prop_oneof![
        3 => Just(Damage::None),
        1 => any::<usize>().prop_map(Damage::Truncate),
        1 => (any::<usize>(), 1u8..=255).prop_map(|(i, x)| Damage::Flip(i, x)),
        1 => any::<u8>().prop_map(Damage::Length),
        1 => proptest::array::uniform13(any::<u8>()).prop_map(Damage::FakeSignature),
    ]
}

/// The message as a MAVLink 1 (ids < 256 only) or 2 frame, damaged.
fn wire(hdr: MavHeader, msg: &Msg, v1: bool, d: &Damage) -> Vec<u8> {
    use mavlink::Message as _;
    let mut b = if v1 && msg.message_id() < 256 {
        let mut raw = mavlink_core::MAVLinkV1MessageRaw::new();
        raw.serialize_message(hdr, msg);
        raw.raw_bytes().to_vec()
    } else {
        encode_v2(hdr, msg)
    };
    let n = b.len();
    match d {
        Damage::None => {}
        Damage::Truncate(k) => b.truncate(k % n),
        Damage::Flip(i, x) => b[i % n] ^= x,
        Damage::Length(l) => b[1] = *l,
        Damage::FakeSignature(sig) => {
            if b[0] == 0xFD {
                b[2] |= 1;
                b.extend_from_slice(sig);
            }
        }
    }
    b
}

/// What a case did, summed over a long run.
#[derive(Debug, Default)]
struct Counts {
    cases: u64,
    bytes: u64,
    rx: RxStats,
    sim_frames: u64,
    sim: SitlStats,
    bridge_msgs: u64,
    bridge_setpoints: u64,
    bridge_withheld: u64,
    bridge_obstacles_dropped: u64,
    largest_output: usize,
}

/// Random bytes, then the messages as damaged v1/v2 frames, through the codec into the sim,
/// then the messages themselves; the sim steps in between. Err on a broken invariant.
fn sim_case(msgs: &[(Msg, bool, Damage)], garbage: &[u8], c: &mut Counts) -> Result<(), String> {
    let mut cfg = SitlConfig::new(world(), Quadrotor::new(VehicleParams::cf2x()));
    cfg.start_on_ground = false;
    let mut s = Sitl::try_new(cfg).map_err(|e| e.0)?;
    let mut out: Vec<Outgoing> = Vec::new();
    let hdr = MavHeader { system_id: 245, component_id: 190, sequence: 0 };
    let mut bytes = garbage.to_vec();
    for (msg, v1, d) in msgs {
        bytes.extend(wire(hdr, msg, *v1, d));
    }
    let mut frames = Vec::new();
    let st = decode(&bytes, &mut frames);
    if st.frames as usize != frames.len() {
        return Err(format!("{} frames counted, {} decoded", st.frames, frames.len()));
    }
    if st.skipped_bytes as usize > bytes.len() {
        return Err("more bytes skipped than given".into());
    }
    c.bytes += bytes.len() as u64;
    c.rx.add(&st);
    for (k, f) in frames.iter().enumerate() {
        s.handle(k % 4, f, &mut out);
        if k % 3 == 0 {
            s.step(&mut out);
        }
    }
    for (msg, _, _) in msgs {
        s.handle(0, &Frame { header: hdr, version: MavlinkVersion::V2, msg: msg.clone(), signed: false }, &mut out);
    }
    for _ in 0..20 {
        s.step(&mut out);
    }
    c.sim_frames += (frames.len() + msgs.len()) as u64;
    c.sim.add(&s.stats());
    c.largest_output = c.largest_output.max(out.len());
    if let Some(v) = s.sim().vehicles().iter().find(|v| !v.state().is_finite()) {
        return Err(format!("non-finite state {:?}", v.state()));
    }
    if out.len() >= 1_000_000 {
        return Err(format!("unbounded output: {}", out.len()));
    }
    Ok(())
}

/// A well-behaved autopilot's tick k: heartbeat (OFFBOARD, armed), one obstacle reading and
/// the state, so the bridge under test is really flying and producing setpoints.
fn good_tick(k: usize) -> [Msg; 3] {
    let t_ms = 20 * (k as u32 + 1);
    [
        px4_heartbeat(
            6 << 16,
            m::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
            m::MavState::MAV_STATE_ACTIVE,
        ),
        Msg::Std(m::MavMessage::OBSTACLE_DISTANCE_3D(m::OBSTACLE_DISTANCE_3D_DATA {
            time_boot_ms: t_ms,
            x: 0.9,
            y: 0.3,
            z: 0.0,
            min_distance: 0.0,
            max_distance: 2.0,
            obstacle_id: 3,
            sensor_type: m::MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
            frame: m::MavFrame::MAV_FRAME_BODY_FRD,
        })),
        odometry(u64::from(t_ms) * 1000, [0.0, 0.01 * k as f32, -2.5], [1.0, 0.0, 0.0, 0.0], [0.0, 0.2, 0.0], [0.0; 3]),
    ]
}

/// The messages into a bridge flying to a goal, between the ticks of a well-behaved
/// autopilot, for both outputs; Err on a non-finite or out-of-range setpoint.
fn bridge_case(msgs: &[Msg], c: &mut Counts) -> Result<(), String> {
    for output in [fieldpilot::bridge::Output::Attitude, fieldpilot::bridge::Output::Actuators] {
        let mut cfg = BridgeConfig::new(1);
        cfg.output = output;
        let mut b = Bridge::try_new(cfg, Quadrotor::new(VehicleParams::cf2x())).map_err(|e| e.0)?;
        let mut out = Vec::new();
        b.set_goal(fieldpilot::math::Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
        // `fieldpilot sim` says who it is (actuator output is refused on anything else).
        let version = Msg::Std(m::MavMessage::AUTOPILOT_VERSION(m::AUTOPILOT_VERSION_DATA {
            flight_custom_version: *b"fieldplt",
            ..m::AUTOPILOT_VERSION_DATA::default()
        }));
        b.handle(&version, 1, 1, 0.0, &mut out);
        for (k, msg) in msgs.iter().enumerate() {
            let t = k as f64 * 0.02;
            for g in good_tick(k) {
                b.handle(&g, 1, 1, t, &mut out);
            }
            b.handle(msg, 1, 1, t, &mut out);
            b.tick(t, &mut out);
            if !no_nan_setpoint(&out) {
                return Err(format!("{out:?}"));
            }
            out.clear();
        }
        let st = b.stats();
        c.bridge_msgs += msgs.len() as u64;
        c.bridge_setpoints += st.setpoints;
        c.bridge_withheld += st.withheld;
        c.bridge_obstacles_dropped += st.obstacles_dropped;
    }
    Ok(())
}

fn framed() -> impl Strategy<Value = Vec<(Msg, bool, Damage)>> {
    proptest::collection::vec((hostile_msg(), any::<bool>(), damage()), 1..40)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn the_sim_survives_hostile_and_damaged_frames(msgs in framed(), garbage in proptest::collection::vec(any::<u8>(), 0..300)) {
        let mut c = Counts::default();
        sim_case(&msgs, &garbage, &mut c).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn the_bridge_never_sends_a_non_finite_setpoint(msgs in proptest::collection::vec(hostile_msg(), 1..60)) {
        let mut c = Counts::default();
        bridge_case(&msgs, &mut c).map_err(TestCaseError::fail)?;
    }
}

#[test]
fn the_bridge_harness_really_flies() {
    // Guard against a vacuous property: with harmless messages in between, the bridge of
    // `bridge_case` sends a setpoint for every tick, with both outputs.
    let harmless: Vec<Msg> = (0..30).map(|k| good_tick(k)[0].clone()).collect();
    let mut c = Counts::default();
    bridge_case(&harmless, &mut c).unwrap();
    assert!(c.bridge_setpoints >= 50, "{c:?}");
}

/// The long run with counts (opt-in): `FP_FUZZ_SECONDS=1800 cargo test --release --test
/// hostile_input -- --ignored --nocapture` (seed from `FP_FUZZ_SEED`, default 1). Generates
/// cases from the same strategies until the time is up, prints every counter each minute and
/// at the end, and fails with the case's index on the first broken invariant or panic.
#[test]
#[ignore]
fn long_fuzz_run_with_counts() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::{RngAlgorithm, TestRng, TestRunner};
    let secs: f64 = std::env::var("FP_FUZZ_SECONDS").ok().and_then(|v| v.parse().ok()).unwrap_or(60.0);
    let seed: u64 = std::env::var("FP_FUZZ_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(1);
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    let mut runner =
        TestRunner::new_with_rng(ProptestConfig::default(), TestRng::from_seed(RngAlgorithm::ChaCha, &key));
    let sim_in = (framed(), proptest::collection::vec(any::<u8>(), 0..300));
    let bridge_in = proptest::collection::vec(hostile_msg(), 1..60);
    let mut c = Counts::default();
    let t0 = std::time::Instant::now();
    let mut next_report = 60.0;
    while t0.elapsed().as_secs_f64() < secs {
        let (msgs, garbage) = sim_in.new_tree(&mut runner).unwrap().current();
        let bmsgs = bridge_in.new_tree(&mut runner).unwrap().current();
        let k = c.cases;
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            sim_case(&msgs, &garbage, &mut c)?;
            bridge_case(&bmsgs, &mut c)
        }));
        match r {
            Ok(Ok(())) => {}
            Ok(Err(e)) => panic!("case {k} (seed {seed}): {e}"),
            Err(_) => panic!("case {k} (seed {seed}) panicked"),
        }
        c.cases += 1;
        if t0.elapsed().as_secs_f64() >= next_report {
            next_report += 60.0;
            println!("fuzz {:.0} s: {c:?}", t0.elapsed().as_secs_f64());
        }
    }
    println!("fuzz done in {:.0} s, seed {seed}: {c:?}", t0.elapsed().as_secs_f64());
    assert!(c.cases > 0 && c.rx.frames > 0 && c.rx.rejected() > 0 && c.bridge_setpoints > 0);
}
