//! Equation-level tests of the vehicle model (paper Eq. 3–5).

use super::*;
use crate::frames::flu_to_frd;
use crate::math::Vec3;
use nalgebra::UnitQuaternion;
use proptest::prelude::*;

fn model_with_lag(tm: f64) -> Quadrotor {
    let mut p = VehicleParams::cf2x();
    p.motor.time_constant_s = tm;
    Quadrotor::new(p)
}

fn fly(q: &Quadrotor, s0: RigidBodyState, rpm: [f64; 4], seconds: f64, dt: f64) -> RigidBodyState {
    let n = (seconds / dt).round() as usize;
    (0..n).fold(s0, |s, _| q.step(&s, &rpm, dt))
}

#[test]
fn hover_equilibrium_at_sqrt_mg_over_4kf() {
    // GIVEN the cf2x at rest with every rotor at sqrt(m g / (4 k_f))
    let q = model_with_lag(0.0);
    let p = q.params();
    let hover = (p.body.mass_kg * p.body.gravity_mps2 / (4.0 * p.rotor.thrust_coefficient_n_per_rpm2)).sqrt();
    assert_eq!(hover, p.hover_rpm());
    let s = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 1.0), 0.3, hover);
    // WHEN Eq. (3) is evaluated
    let (lin, ang) = q.accelerations(&s);
    // THEN both accelerations vanish (Eq. 3 with f = m g, tau = 0 by Eq. 5)
    assert!(lin.norm() < 1e-12, "{lin}");
    assert!(ang.norm() < 1e-12, "{ang}");
    // AND 2 s of flight stay within a micrometre
    let end = fly(&q, s, [hover; 4], 2.0, 0.002);
    assert!((end.position_m - s.position_m).norm() < 1e-6);
}

#[test]
fn free_fall_follows_constant_gravity() {
    // GIVEN rotors stopped, WHEN 1.5 s pass, THEN z = z0 - g t^2 / 2 (RK4 is exact here)
    let q = model_with_lag(0.0);
    let s = RigidBodyState::at_rest(Vec3::new(1.0, 2.0, 30.0), 0.0, 0.0);
    let end = fly(&q, s, [0.0; 4], 1.5, 0.002);
    let g = q.params().body.gravity_mps2;
    assert!((end.position_m.z - (30.0 - 0.5 * g * 1.5 * 1.5)).abs() < 1e-9);
    assert!((end.velocity_mps.z + g * 1.5).abs() < 1e-9);
    assert!((end.position_m.x - 1.0).abs() < 1e-15 && (end.position_m.y - 2.0).abs() < 1e-15);
}

#[test]
fn motor_lag_step_response_is_first_order() {
    // GIVEN T_m = 15 ms and rotors at hover, WHEN the target steps to 1.2 × hover,
    // THEN Omega(t) = Omega_ss + (Omega_0 - Omega_ss) exp(-t / T_m) (Eq. 4)
    let tm = 0.015;
    let q = model_with_lag(tm);
    let h = q.params().hover_rpm();
    let target = 1.2 * h;
    let mut s = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 10.0), 0.0, h);
    let dt = 0.002;
    for k in 1..=50 {
        s = q.step(&s, &[target; 4], dt);
        let t = f64::from(k) * dt;
        let expect = target + (h - target) * (-t / tm).exp();
        assert!((s.rotor_rpm[0] - expect).abs() < 1e-3 * h * 1e-2, "t={t}: {} vs {expect}", s.rotor_rpm[0]);
    }
    // After one time constant the rotor covered 1 - 1/e of the step.
    let mut s = RigidBodyState::at_rest(Vec3::zeros(), 0.0, h);
    s = fly(&q, s, [target; 4], tm, tm / 30.0);
    let frac = (s.rotor_rpm[0] - h) / (target - h);
    assert!((frac - (1.0 - (-1.0f64).exp())).abs() < 1e-6, "{frac}");
}

#[test]
fn instantaneous_motors_when_time_constant_is_zero() {
    let q = model_with_lag(0.0);
    let s = RigidBodyState::at_rest(Vec3::zeros(), 0.0, 0.0);
    let s = q.step(&s, &[12_345.0; 4], 0.002);
    assert_eq!(s.rotor_rpm, [12_345.0; 4]);
}

/// Angular acceleration (body FLU) when rotor `i` spins `delta` rpm above hover.
fn response_to_motor(i: usize, delta: f64) -> Vec3 {
    let q = model_with_lag(0.0);
    let h = q.params().hover_rpm();
    let mut s = RigidBodyState::at_rest(Vec3::zeros(), 0.0, h);
    s.rotor_rpm[i] += delta;
    q.accelerations(&s).1
}

#[test]
fn eq5_signs_of_roll_pitch_yaw_for_each_motor_in_paper_frame_and_frd() {
    // Expected signs from the rows of Eq. (5): roll (-,-,+,+), pitch (-,+,+,-), yaw (-,+,-,+).
    let roll = [-1.0, -1.0, 1.0, 1.0];
    let pitch = [-1.0, 1.0, 1.0, -1.0];
    let yaw = [-1.0, 1.0, -1.0, 1.0];
    let q = model_with_lag(0.0);
    let p = q.params();
    let h = p.hover_rpm();
    let d = 100.0;
    for i in 0..4 {
        let a = response_to_motor(i, d);
        assert_eq!(a.x.signum(), roll[i], "roll sign, motor {}", i + 1);
        assert_eq!(a.y.signum(), pitch[i], "pitch sign, motor {}", i + 1);
        assert_eq!(a.z.signum(), yaw[i], "yaw sign, motor {}", i + 1);
        // Magnitudes: dOmega^2 = (h + d)^2 - h^2 through Eq. (5), divided by J.
        let dsq = (h + d).powi(2) - h * h;
        let arm = p.body.arm_length_m / 2f64.sqrt() * p.rotor.thrust_coefficient_n_per_rpm2;
        let j = p.body.inertia_kg_m2;
        assert!((a.x.abs() - arm * dsq / j[0]).abs() < 1e-9);
        assert!((a.y.abs() - arm * dsq / j[1]).abs() < 1e-9);
        assert!((a.z.abs() - p.rotor.torque_coefficient_nm_per_rpm2 * dsq / j[2]).abs() < 1e-9);
        // In FRD (PX4): roll keeps its sign, pitch and yaw flip.
        let frd = flu_to_frd(&a);
        assert_eq!(frd.x.signum(), roll[i]);
        assert_eq!(frd.y.signum(), -pitch[i]);
        assert_eq!(frd.z.signum(), -yaw[i]);
    }
    // Physical reading: more thrust on the rear rotors (2, 3) pitches the nose DOWN in the
    // paper's frame, which PX4 (FRD) reports as a negative pitch rate.
    let rear = response_to_motor(1, d) + response_to_motor(2, d);
    assert!(rear.y > 0.0 && flu_to_frd(&rear).y < 0.0);
    // More thrust on the left rotors (3, 4) rolls right-side down: positive roll in both frames.
    let left = response_to_motor(2, d) + response_to_motor(3, d);
    assert!(left.x > 0.0 && flu_to_frd(&left).x > 0.0);
}

#[test]
fn gyroscopic_term_minus_omega_cross_j_omega() {
    // GIVEN omega = (a, 0, c) and no torque, WHEN Eq. (3) is evaluated,
    // THEN J_y w_dot_y = -(omega x J omega)_y = a c (J_z - J_x)
    let q = model_with_lag(0.0);
    let h = q.params().hover_rpm();
    let mut s = RigidBodyState::at_rest(Vec3::zeros(), 0.0, h);
    let (a, c) = (3.0, -5.0);
    s.body_rate_radps = Vec3::new(a, 0.0, c);
    let ang = q.accelerations(&s).1;
    let j = q.params().body.inertia_kg_m2;
    let expect = a * c * (j[2] - j[0]) / j[1];
    assert!((ang.y - expect).abs() < 1e-9 * expect.abs(), "{} vs {expect}", ang.y);
    assert!(ang.x.abs() < 1e-12 && ang.z.abs() < 1e-12);
    // With equal x/y inertia, a spin about a body principal axis stays torque-free.
    s.body_rate_radps = Vec3::new(0.0, 0.0, 7.0);
    assert!(q.accelerations(&s).1.norm() < 1e-12);
}

#[test]
fn tilted_thrust_accelerates_horizontally() {
    // R F rotates the thrust: a level-yawed vehicle pitched nose down (+pitch, paper frame)
    // by 0.2 rad accelerates towards +x at g tan(0.2) when f = m g / cos(0.2).
    let q = model_with_lag(0.0);
    let p = q.params();
    let pitch: f64 = 0.2;
    let rpm = (p.weight_n() / pitch.cos() / (4.0 * p.rotor.thrust_coefficient_n_per_rpm2)).sqrt();
    let mut s = RigidBodyState::at_rest(Vec3::zeros(), 0.0, rpm);
    s.attitude = UnitQuaternion::from_euler_angles(0.0, pitch, 0.0);
    let (lin, _) = q.accelerations(&s);
    assert!((lin.x - p.body.gravity_mps2 * pitch.tan()).abs() < 1e-12);
    assert!(lin.z.abs() < 1e-12);
}

proptest! {
    #[test]
    fn attitude_stays_a_rotation(w in prop::array::uniform3(-30.0..30.0f64),
                                 rpm in prop::array::uniform4(9_000.0..21_000.0f64),
                                 steps in 1usize..400) {
        let q = model_with_lag(0.015);
        let mut s = RigidBodyState::at_rest(Vec3::zeros(), 0.0, 14_000.0);
        s.body_rate_radps = Vec3::new(w[0], w[1], w[2]);
        for _ in 0..steps {
            s = q.step(&s, &rpm, 0.002);
        }
        prop_assert!((s.attitude.quaternion().norm() - 1.0).abs() < 1e-12);
        let r = s.attitude.to_rotation_matrix();
        let m = r.matrix();
        prop_assert!((m.transpose() * m - nalgebra::Matrix3::identity()).abs().max() < 1e-12);
        prop_assert!((m.determinant() - 1.0).abs() < 1e-12);
    }
}

#[test]
fn rk4_converges_with_the_physics_rate() {
    // GIVEN an aggressive open-loop manoeuvre (unequal rotors, spinning start),
    // WHEN it is integrated at 500 Hz and at 4 kHz for 1 s,
    // THEN the two agree to well under a millimetre: 500 Hz is converged for this model.
    let q = model_with_lag(0.015);
    let h = q.params().hover_rpm();
    let mut s0 = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 2.0), 0.2, h);
    s0.body_rate_radps = Vec3::new(1.0, -2.0, 0.5);
    let rpm = [1.1 * h, 0.95 * h, 1.02 * h, 0.9 * h];
    let coarse = fly(&q, s0, rpm, 1.0, 1.0 / 500.0);
    let fine = fly(&q, s0, rpm, 1.0, 1.0 / 4000.0);
    let dp = (coarse.position_m - fine.position_m).norm();
    assert!(dp < 1e-5, "500 Hz vs 4 kHz: {dp} m");
    assert!(coarse.attitude.angle_to(&fine.attitude) < 1e-6);
}

/// A state from 16 numbers in [-1, 1]: anywhere in a room, any attitude, fast rates.
fn arbitrary_state(u: &[f64; 16], hover: f64) -> RigidBodyState {
    let q = nalgebra::Quaternion::new(u[6], u[7], u[8], u[9]);
    let attitude = if q.norm() > 1e-3 { UnitQuaternion::from_quaternion(q) } else { UnitQuaternion::identity() };
    RigidBodyState {
        position_m: Vec3::new(10.0 * u[0], 10.0 * u[1], 2.0 + u[2]),
        velocity_mps: Vec3::new(3.0 * u[3], 3.0 * u[4], 3.0 * u[5]),
        attitude,
        body_rate_radps: Vec3::new(20.0 * u[10], 20.0 * u[11], 20.0 * u[12]),
        rotor_rpm: [hover * (1.0 + 0.3 * u[13]), hover * (1.0 + 0.3 * u[14]), hover * (1.0 + 0.3 * u[15]), hover],
    }
}

proptest! {
    // Issue #16: four vehicles per call give bitwise the one-at-a-time RK4 step of
    // Eq. (3)-(5), with and without motor lag and body drag, over many steps.
    #[test]
    fn stepping_lanes_is_bitwise_stepping_one_at_a_time(
        u in prop::collection::vec(prop::array::uniform16(-1.0..1.0f64), 4),
        cmd in prop::collection::vec(prop::array::uniform4(0.0..1.0f64), 4),
        tm in prop::sample::select(vec![0.0, 0.015, 0.05]),
        drag in prop::sample::select(vec![[0.0; 3], [0.01, 0.02, 0.03]]),
        steps in 1usize..40,
    ) {
        let mut p = VehicleParams::cf2x();
        p.motor.time_constant_s = tm;
        p.aero.linear_drag_n_per_mps = drag;
        let model = Quadrotor::new(p);
        let h = model.params().hover_rpm();
        let lm = lanes::LaneModel::new(&model);
        let mut one: [RigidBodyState; lanes::LANES] = std::array::from_fn(|l| arbitrary_state(&u[l], h));
        let rpm: [[f64; 4]; lanes::LANES] = std::array::from_fn(|l| cmd[l].map(|c| h * (0.5 + c)));
        let mut four = one;
        for _ in 0..steps {
            for (s, r) in one.iter_mut().zip(&rpm) {
                *s = model.step(s, r, 0.002);
            }
            four = lanes::step_lanes(&lm, four.each_ref(), rpm.each_ref(), 0.002, false);
        }
        for l in 0..lanes::LANES {
            // Debug formatting prints every f64 exactly: equal text is equal bits.
            prop_assert_eq!(format!("{:?}", four[l]), format!("{:?}", one[l]), "lane {}", l);
        }
    }
}
