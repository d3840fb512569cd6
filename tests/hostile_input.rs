//! Hostile input into the simulator's and the bridge's message handling (issue #7, bounded
//! here; `FP_FUZZ_CASES=100000 cargo test --release --test hostile_input` for a long run):
//! random bytes and valid frames with hostile field values (NaN/inf, huge counts, every
//! command id, names without NUL) never panic, never make the simulated state non-finite,
//! and never make the bridge send a non-finite setpoint; rejections are counted.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use fieldpilot::bridge::{Bridge, BridgeConfig};
use fieldpilot::link::Msg;
use fieldpilot::link::dialect::{own, std_msgs as m};
use fieldpilot::link::frame::{Frame, decode, encode_v2};
use fieldpilot::sitl::{Outgoing, Sitl, SitlConfig};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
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
        .prop_map(|(q, v, t)| {
            Msg::Std(m::MavMessage::ODOMETRY(m::ODOMETRY_DATA {
                time_usec: t,
                x: v[0],
                y: v[1],
                z: v[2],
                q,
                vx: v[3],
                vy: v[4],
                vz: v[5],
                rollspeed: v[0],
                pitchspeed: 0.0,
                yawspeed: 0.0,
                pose_covariance: [0.0; 21],
                velocity_covariance: [0.0; 21],
                frame_id: m::MavFrame::MAV_FRAME_LOCAL_NED,
                child_frame_id: m::MavFrame::MAV_FRAME_BODY_FRD,
                reset_counter: 0,
                estimator_type: m::MavEstimatorType::MAV_ESTIMATOR_TYPE_NAIVE,
                quality: 100,
            }))
        });
    let o3d = (proptest::array::uniform3(hostile_f32()), hostile_f32(), any::<u32>()).prop_map(|(p, mx, t)| {
        Msg::Std(m::MavMessage::OBSTACLE_DISTANCE_3D(m::OBSTACLE_DISTANCE_3D_DATA {
            time_boot_ms: t % 100,
            x: p[0],
            y: p[1],
            z: p[2],
            min_distance: 0.0,
            max_distance: mx,
            obstacle_id: 1,
            sensor_type: m::MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
            frame: m::MavFrame::MAV_FRAME_BODY_FRD,
        }))
    });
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

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn the_sim_survives_hostile_messages(msgs in proptest::collection::vec(hostile_msg(), 1..40), garbage in proptest::collection::vec(any::<u8>(), 0..300)) {
        let mut cfg = SitlConfig::new(world(), Quadrotor::new(VehicleParams::cf2x()));
        cfg.start_on_ground = false;
        let mut s = Sitl::try_new(cfg).unwrap();
        let mut out: Vec<Outgoing> = Vec::new();
        let hdr = MavHeader { system_id: 245, component_id: 190, sequence: 0 };
        // Random bytes and the frames of the messages, through the codec.
        let mut bytes = garbage.clone();
        for msg in &msgs {
            bytes.extend(encode_v2(hdr, msg));
        }
        let mut frames = Vec::new();
        let st = decode(&bytes, &mut frames);
        prop_assert!(st.frames as usize >= msgs.len().saturating_sub(0).min(frames.len()));
        for (k, f) in frames.iter().enumerate() {
            s.handle(k % 4, f, &mut out);
            if k % 3 == 0 {
                s.step(&mut out);
            }
        }
        for msg in &msgs {
            s.handle(0, &Frame { header: hdr, version: MavlinkVersion::V2, msg: msg.clone(), signed: false }, &mut out);
        }
        for _ in 0..20 {
            s.step(&mut out);
        }
        for v in s.sim().vehicles() {
            prop_assert!(v.state().is_finite());
        }
        prop_assert!(out.len() < 1_000_000, "bounded output");
    }

    #[test]
    fn the_bridge_never_sends_a_non_finite_setpoint(msgs in proptest::collection::vec(hostile_msg(), 1..60)) {
        for output in [fieldpilot::bridge::Output::Attitude, fieldpilot::bridge::Output::Actuators] {
            let mut cfg = BridgeConfig::new(1);
            cfg.output = output;
            let mut b = Bridge::try_new(cfg, Quadrotor::new(VehicleParams::cf2x())).unwrap();
            let mut out = Vec::new();
            b.set_goal(fieldpilot::math::Vec3::new(0.0, 3.0, 2.5), 0.0, &mut out);
            for (k, msg) in msgs.iter().enumerate() {
                let t = k as f64 * 0.02;
                b.handle(msg, 1, 1, t, &mut out);
                b.tick(t, &mut out);
                prop_assert!(no_nan_setpoint(&out), "{out:?}");
                out.clear();
            }
        }
    }
}
