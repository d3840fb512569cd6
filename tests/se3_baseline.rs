//! The SE(3) geometric baseline: flies the paper's crossing vehicles to their targets,
//! converges from many initial conditions, and is bitwise repeatable.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use fieldpilot::control::{Controller, PositionTarget, Se3Controller, Se3Gains};
use fieldpilot::math::{Vec3, quaternion_from_euler_zyx};
use fieldpilot::sim::{Outcome, Sim, SimConfig, TrialLimits, run_trial};
use fieldpilot::vehicle::{Quadrotor, RigidBodyState, VehicleParams};
use fieldpilot::world::World;
use fieldpilot::world::scenario::{CrossingParams, crossing};

fn cf2x() -> Quadrotor {
    Quadrotor::new(VehicleParams::cf2x())
}

fn se3(n: usize, model: &Quadrotor) -> Vec<Box<dyn Controller>> {
    (0..n).map(|_| Box::new(Se3Controller::new(model.clone())) as Box<dyn Controller>).collect()
}

#[test]
fn flies_each_crossing_vehicle_to_its_target_with_obstacles_removed() {
    // GIVEN the paper's (0.7, 12) crossing world for several seeds, cylinders removed
    let model = cf2x();
    for seed in [0, 3, 17] {
        let w = crossing(&CrossingParams::paper(0.7, 12), seed).unwrap().without_obstacles();
        for i in 0..w.vehicles.len() {
            // WHEN each vehicle flies alone with the SE(3) controller
            let solo = w.only_vehicle(i);
            let limits = TrialLimits { settle_steps: 100, ..TrialLimits::default() };
            let r = run_trial(&solo, &model, &mut se3(1, &model), SimConfig::default(), limits);
            let v = &r.vehicles[0];
            // THEN it reaches within 0.1 m, never collides, and settles close to the target
            assert!(matches!(v.outcome, Outcome::Reached { .. }), "seed {seed} vehicle {i}: {}", v.outcome);
            assert!(v.final_error_m < 0.01, "seed {seed} vehicle {i}: final error {}", v.final_error_m);
            let first = &v.path_m[0];
            assert!((first - Vec3::from(solo.vehicles[0].start_m)).norm() < 1e-12);
        }
    }
}

#[test]
fn same_seed_gives_bitwise_identical_trials() {
    // All three vehicles together in the full (0.7, 15) forest: the baseline has no
    // avoidance, so this also exercises collisions; the point is repeatability.
    let model = cf2x();
    let run = |seed| {
        let w = crossing(&CrossingParams::paper(0.7, 15), seed).unwrap();
        run_trial(&w, &model, &mut se3(3, &model), SimConfig::default(), TrialLimits::default())
    };
    let (a, b, c) = (run(5), run(5), run(6));
    for (va, vb) in a.vehicles.iter().zip(&b.vehicles) {
        assert_eq!(va.outcome, vb.outcome);
        assert_eq!(va.path_m.len(), vb.path_m.len());
        for (p, q) in va.path_m.iter().zip(&vb.path_m) {
            assert!(p.iter().zip(q.iter()).all(|(x, y)| x.to_bits() == y.to_bits()));
        }
    }
    assert!(a.vehicles.iter().zip(&c.vehicles).any(|(x, y)| x.path_m != y.path_m), "another seed, another world");
}

/// Flies one vehicle from `s0` towards `target` for `steps` control steps.
fn fly(
    model: &Quadrotor,
    ctrl: &mut Se3Controller,
    s0: RigidBodyState,
    target: &PositionTarget,
    steps: usize,
) -> RigidBodyState {
    let w = World::new("free", vec![], vec![]);
    let mut w = w;
    w.room.floor_m = -1e6;
    w.room.ceiling_m = 1e6;
    w.vehicles.push(fieldpilot::world::VehicleSpec {
        name: "v".into(),
        start_m: [0.0, 0.0, 0.0],
        start_yaw_rad: 0.0,
        target_m: [0.0, 0.0, 0.0],
        target_yaw_rad: 0.0,
    });
    let mut sim = Sim::new(w, model, SimConfig::default());
    sim.set_state(0, s0);
    let dt = sim.config().control_dt();
    for _ in 0..steps {
        let c = ctrl.update(sim.vehicles()[0].state(), target, dt);
        sim.step(&[c]);
    }
    *sim.vehicles()[0].state()
}

#[test]
fn all_zero_case_stays_put() {
    // GIVEN hovering exactly at the target, WHEN controlled, THEN nothing moves.
    let model = cf2x();
    let mut c = Se3Controller::new(model.clone());
    let s0 = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 2.0), 0.0, model.params().hover_rpm());
    let end = fly(&model, &mut c, s0, &PositionTarget::hold(Vec3::new(0.0, 0.0, 2.0), 0.0), 200);
    assert!((end.position_m - Vec3::new(0.0, 0.0, 2.0)).norm() < 1e-9);
}

#[test]
fn converges_from_every_pair_of_initial_conditions() {
    // GIVEN offsets and tilts in every combination, WHEN flown for 8 s towards the
    // origin at heading 1 rad, THEN position, velocity and heading converge.
    let model = cf2x();
    let target = PositionTarget::hold(Vec3::zeros(), 1.0);
    for offset in [Vec3::new(3.0, -2.0, 1.0), Vec3::new(-5.0, 0.0, -1.0), Vec3::new(0.0, 0.0, 0.0)] {
        for (roll, pitch, yaw) in [(0.0, 0.0, 0.0), (0.5, -0.4, 3.0), (-0.8, 0.8, -2.0)] {
            let mut s0 = RigidBodyState::at_rest(offset, 0.0, model.params().hover_rpm());
            s0.attitude = quaternion_from_euler_zyx(roll, pitch, yaw);
            s0.body_rate_radps = Vec3::new(2.0, -1.0, 0.5);
            let mut c = Se3Controller::new(model.clone());
            let end = fly(&model, &mut c, s0, &target, 400);
            assert!(end.position_m.norm() < 0.01, "{offset} {roll} {pitch}: {}", end.position_m);
            assert!(end.velocity_mps.norm() < 0.01);
            let (_, _, y) = fieldpilot::math::euler_zyx(&end.attitude);
            assert!((y - 1.0).abs() < 1e-3, "heading {y}");
        }
    }
}

#[test]
fn integral_term_removes_the_offset_of_a_wrong_mass() {
    // GIVEN a controller that believes the vehicle is 10 % lighter than it is
    let truth = cf2x();
    let mut believed = VehicleParams::cf2x();
    believed.body.mass_kg *= 0.9;
    let start = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 2.0), 0.0, truth.params().hover_rpm());
    let target = PositionTarget::hold(Vec3::new(0.0, 0.0, 2.0), 0.0);
    // WHEN flown without and with the integral term for 10 s
    let mut pd = Se3Controller::new(Quadrotor::new(believed.clone()));
    let sag = fly(&truth, &mut pd, start, &target, 500).position_m.z - 2.0;
    let gains = Se3Gains { integral: 4.0, ..Se3Gains::default() };
    let mut pid = Se3Controller::try_new(Quadrotor::new(believed), gains).unwrap();
    let fixed = fly(&truth, &mut pid, start, &target, 500).position_m.z - 2.0;
    // THEN PD sags by ≈ 0.1 g / k_x and PID does not
    assert!(sag < -0.1, "PD sag {sag}");
    assert!(fixed.abs() < 0.01, "PID error {fixed}");
    assert!(Se3Controller::try_new(cf2x(), Se3Gains { position: f64::NAN, ..Se3Gains::default() }).is_err());
}
