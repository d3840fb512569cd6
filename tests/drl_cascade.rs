//! The DRL cascade with the shipped policies: frames and signs, and training determinism.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use fieldpilot::control::drl::desired_roll_pitch;
use fieldpilot::control::{Controller, DrlCascade, DrlPolicies, PositionTarget};
use fieldpilot::frames::attitude_enu_flu_to_ned_frd;
use fieldpilot::math::{Vec3, euler_zyx};
use fieldpilot::train::td3::Td3Config;
use fieldpilot::train::{TrainConfig, train_angular};
use fieldpilot::vehicle::{Quadrotor, RigidBodyState, VehicleParams};

fn cf2x() -> Quadrotor {
    Quadrotor::new(VehicleParams::cf2x())
}

fn fly(target: Vec3, steps: usize) -> Vec<RigidBodyState> {
    let model = cf2x();
    let mut c = DrlCascade::shipped(model.clone());
    let mut s = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 2.5), 0.0, model.params().hover_rpm());
    let t = PositionTarget::hold(target, 0.0);
    let mut out = vec![s];
    for _ in 0..steps {
        let cmd = c.update(&s, &t, 0.02);
        let rpm = cmd.steady_state_rpm(model.params()).unwrap();
        for _ in 0..10 {
            s = model.step(&s, &rpm, 0.002);
        }
        out.push(s);
    }
    out
}

#[test]
fn shipped_policies_load_and_have_the_papers_shapes() {
    let p = DrlPolicies::shipped();
    assert_eq!((p.angular.inputs(), p.vertical.inputs(), p.horizontal.inputs()), (2, 2, 6));
    assert!(p.angular.odd && p.horizontal.odd && !p.vertical.odd);
    for n in [&p.angular, &p.vertical, &p.horizontal] {
        assert_eq!(n.outputs(), 1);
        let widths: Vec<usize> = n.net.layers().iter().map(|l| l.outputs).collect();
        assert_eq!(widths, vec![32, 32, 1], "2 hidden layers × 32, one output");
    }
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("policies");
    assert_eq!(DrlPolicies::from_dir(&dir).unwrap(), p, "from_dir reads the same files");
}

#[test]
fn a_target_ahead_in_x_pitches_towards_x_nose_down() {
    // GIVEN a target 2 m in +x, WHEN the cascade flies 0.3 s,
    // THEN it pitched towards +x (positive pitch in the paper's frame = nose down,
    // negative pitch in NED/FRD as PX4 reports it) and moved towards +x.
    let traj = fly(Vec3::new(2.0, 0.0, 2.5), 15);
    let s = traj.last().unwrap();
    let (_, pitch, _) = euler_zyx(&s.attitude);
    assert!(pitch > 0.05, "pitch {pitch}");
    let (_, pitch_ned, _) = euler_zyx(&attitude_enu_flu_to_ned_frd(&s.attitude));
    assert!(pitch_ned < -0.05, "NED pitch {pitch_ned}");
    assert!(s.velocity_mps.x > 0.0);
    // Eq. (14) itself: a force towards +x gives +pitch, towards +y gives −roll (yaw 0).
    let (r, p) = desired_roll_pitch(&Vec3::new(0.1, 0.0, 0.26), 0.0);
    assert!(p > 0.0 && r.abs() < 1e-12);
    let (r, p) = desired_roll_pitch(&Vec3::new(0.0, 0.1, 0.26), 0.0);
    assert!(r < 0.0 && p.abs() < 1e-12);
}

#[test]
fn a_target_to_the_left_rolls_towards_plus_y() {
    let traj = fly(Vec3::new(0.0, 2.0, 2.5), 15);
    let s = traj.last().unwrap();
    let (roll, _, _) = euler_zyx(&s.attitude);
    assert!(roll < -0.05, "roll {roll}: left (+y) means right side up, negative roll");
    assert!(s.velocity_mps.y > 0.0);
}

#[test]
fn hover_at_the_target_stays_put_and_a_climb_goes_up() {
    let traj = fly(Vec3::new(0.0, 0.0, 2.5), 100);
    let end = traj.last().unwrap();
    assert!((end.position_m - Vec3::new(0.0, 0.0, 2.5)).norm() < 0.1, "{}", end.position_m);
    let traj = fly(Vec3::new(0.0, 0.0, 3.5), 25);
    assert!(traj.last().unwrap().velocity_mps.z > 0.0);
}

#[test]
fn training_is_bitwise_repeatable_for_a_seed() {
    let cfg = TrainConfig {
        episodes: 4,
        td3: Td3Config { batch_size: 64, ..Td3Config::default() },
        ..TrainConfig::default()
    };
    let model = cf2x();
    let a = train_angular(&model, &cfg, &mut |_| {});
    let b = train_angular(&model, &cfg, &mut |_| {});
    assert!(a.updates > 0);
    assert_eq!(a.actor, b.actor);
    let c = train_angular(&model, &TrainConfig { seed: 2, ..cfg }, &mut |_| {});
    assert_ne!(a.actor, c.actor);
}
