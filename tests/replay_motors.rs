//! Acceptance of `fieldpilot replay-motors` (issue: the flying core): hover holds, a 5 %
//! rpm excess follows constant-acceleration kinematics, and differential schedules turn
//! the vehicle the right way by the right amount, in the paper's frame and in NED/FRD.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use common::{Csv, fieldpilot, scratch_dir};
use fieldpilot::vehicle::VehicleParams;
use std::path::Path;

fn write_schedule(dir: &Path, name: &str, rows: &[(f64, [f64; 4])]) -> String {
    let mut s = String::from("t_s,rpm1,rpm2,rpm3,rpm4\n");
    for (t, r) in rows {
        s.push_str(&format!("{t},{},{},{},{}\n", r[0], r[1], r[2], r[3]));
    }
    let p = dir.join(name);
    std::fs::write(&p, s).unwrap();
    p.display().to_string()
}

fn replay(dir: &Path, schedule: &str, extra: &[&str]) -> Csv {
    let out = dir.join(format!("out-{}.csv", extra.join("_").replace(['=', ',', '/'], "-")));
    let out_s = out.display().to_string();
    let mut args = vec!["replay-motors", "--schedule", schedule, "--out", &out_s];
    args.extend_from_slice(extra);
    let o = fieldpilot(&args);
    assert!(o.status.success(), "replay failed: {}", String::from_utf8_lossy(&o.stderr));
    Csv::read(&out)
}

#[test]
fn hover_rpm_holds_altitude_within_a_millimetre_over_two_seconds() {
    // GIVEN all motors at the hover rpm and instantaneous motors
    let dir = scratch_dir("hover");
    let h = VehicleParams::cf2x().hover_rpm();
    let s = write_schedule(&dir, "hover.csv", &[(0.0, [h; 4]), (2.0, [h; 4])]);
    // WHEN the schedule is replayed from 1 m
    let csv = replay(&dir, &s, &["--motor-time-constant", "0", "--init", "position=0,0,1"]);
    // THEN every row stays within 1 mm of 1 m, and there are 2 s × 50 Hz + 1 rows
    assert_eq!(csv.rows.len(), 101);
    let z = csv.col("z_enu_m");
    let worst = csv.rows.iter().map(|r| (r[z] - 1.0).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-3, "altitude drifted {worst} m");
    assert!((csv.last("t_s") - 2.0).abs() < 1e-12);
}

#[test]
fn five_percent_over_hover_matches_constant_acceleration() {
    let dir = scratch_dir("climb");
    let p = VehicleParams::cf2x();
    let r = 1.05 * p.hover_rpm();
    let s = write_schedule(&dir, "climb.csv", &[(0.0, [r; 4]), (2.0, [r; 4])]);
    let csv = replay(&dir, &s, &["--motor-time-constant", "0"]);
    // f = 4 C_T (1.05 Ω_h)² = 1.05² m g  ⇒  a = g (1.05² − 1)
    let a = p.body.gravity_mps2 * (1.05f64.powi(2) - 1.0);
    let expect = 0.5 * a * 2.0 * 2.0;
    let z = csv.last("z_enu_m");
    assert!((z - expect).abs() < 1e-4, "z(2 s) = {z}, kinematics {expect}");
    assert!((csv.last("vz_enu_mps") - a * 2.0).abs() < 1e-4);
    // The same flight in NED goes negative-down.
    let ned = replay(&dir, &s, &["--motor-time-constant", "0", "--frame", "ned"]);
    assert!((ned.last("z_ned_m") + expect).abs() < 1e-4);
}

/// Replays `hover ± delta` on the given motors for `t` s and returns the final row.
fn differential(dir: &Path, name: &str, plus: [bool; 4], delta: f64, t: f64, frame: &str) -> (Csv, f64) {
    let h = VehicleParams::cf2x().hover_rpm();
    let rpm: [f64; 4] = std::array::from_fn(|i| if plus[i] { h + delta } else { h - delta });
    let s = write_schedule(dir, name, &[(0.0, rpm), (t, rpm)]);
    let csv = replay(dir, &s, &["--motor-time-constant", "0", "--init", "position=0,0,2", "--frame", frame]);
    (csv, h)
}

#[test]
fn differential_schedules_roll_pitch_and_yaw_with_the_right_sign_and_magnitude() {
    let dir = scratch_dir("diff");
    let p = VehicleParams::cf2x();
    let (ct, cd) = (p.rotor.thrust_coefficient_n_per_rpm2, p.rotor.torque_coefficient_nm_per_rpm2);
    let arm = p.body.arm_length_m / 2f64.sqrt();
    let j = p.body.inertia_kg_m2;
    let (delta, t) = (200.0, 0.2);
    // Single-axis rotation with constant body torque: angle = α t² / 2 exactly.
    let expect = |torque: f64, inertia: f64| 0.5 * torque / inertia * t * t;

    // Left rotors (3, 4) up, right (1, 2) down: roll right-side down = +roll (Eq. 5 row 2).
    let (csv, h) = differential(&dir, "roll.csv", [false, false, true, true], delta, t, "enu");
    let dsq = 2.0 * ((h + delta).powi(2) - (h - delta).powi(2));
    let roll = expect(arm * ct * dsq, j[0]);
    assert!((csv.last("roll_rad") - roll).abs() < 1e-6 * roll, "{} vs {roll}", csv.last("roll_rad"));
    assert!(csv.last("pitch_rad").abs() < 1e-9 && csv.last("yaw_rad").abs() < 1e-9);
    let (ned, _) = differential(&dir, "roll.csv", [false, false, true, true], delta, t, "ned");
    assert!((ned.last("roll_rad") - roll).abs() < 1e-6 * roll, "roll keeps its sign in FRD");

    // Rear rotors (2, 3) up: nose down = +pitch in the paper's frame, −pitch in NED/FRD.
    let (csv, _) = differential(&dir, "pitch.csv", [false, true, true, false], delta, t, "enu");
    let pitch = expect(arm * ct * dsq, j[1]);
    assert!((csv.last("pitch_rad") - pitch).abs() < 1e-6 * pitch);
    assert!(csv.last("x_enu_m") > 0.0, "nose down accelerates forward (+x at yaw 0)");
    let (ned, _) = differential(&dir, "pitch.csv", [false, true, true, false], delta, t, "ned");
    assert!((ned.last("pitch_rad") + pitch).abs() < 1e-6 * pitch);
    assert!(ned.last("q_frd_radps") < 0.0);

    // Rotors 2, 4 (clockwise props) up, 1, 3 down: +yaw (counter-clockwise from above).
    let (csv, _) = differential(&dir, "yaw.csv", [false, true, false, true], delta, t, "enu");
    let yaw = expect(cd * dsq, j[2]);
    assert!((csv.last("yaw_rad") - yaw).abs() < 1e-6 * yaw);
    let (ned, _) = differential(&dir, "yaw.csv", [false, true, false, true], delta, t, "ned");
    // The NED run starts facing north (NED yaw 0); turning counter-clockwise seen from
    // above decreases the NED heading.
    assert!((ned.last("yaw_rad") + yaw).abs() < 1e-6 * yaw.abs().max(1.0), "{} vs {}", ned.last("yaw_rad"), -yaw);
}

#[test]
fn pwm_schedules_and_motor_lag() {
    // PWM rows go through rpm = 0.2685 pwm + 4070.3; with T_m = 15 ms the rotors lag.
    let dir = scratch_dir("pwm");
    let p = VehicleParams::cf2x();
    let pwm = p.rpm_to_pwm(p.hover_rpm());
    let sched = dir.join("pwm.csv");
    std::fs::write(&sched, format!("t_s,pwm1,pwm2,pwm3,pwm4\n0,{pwm},{pwm},{pwm},{pwm}\n1,{pwm},{pwm},{pwm},{pwm}\n"))
        .unwrap();
    let s = sched.display().to_string();
    let h = p.hover_rpm();
    let csv = replay(
        &dir,
        &s,
        &["--init", "position=0,0,1", "--init", &format!("rpm={},{},{},{}", 0.9 * h, 0.9 * h, 0.9 * h, 0.9 * h)],
    );
    let rpm1 = csv.col("rpm1");
    // After one 20 ms row: Ω = h − 0.1 h · exp(−0.02 / 0.015).
    let expect = h - 0.1 * h * (-0.02f64 / 0.015).exp();
    assert!((csv.rows[1][rpm1] - expect).abs() < 0.05, "{} vs {expect}", csv.rows[1][rpm1]);
    assert!(csv.last("z_enu_m") < 1.0, "lagging rotors lose height");
}

#[test]
fn bad_inputs_give_clear_errors() {
    let dir = scratch_dir("bad");
    let sched = dir.join("bad.csv");
    std::fs::write(&sched, "t_s,rpm1,rpm2,rpm3,rpm4\n0,1,2,3\n").unwrap();
    let out = dir.join("o.csv").display().to_string();
    let o = fieldpilot(&["replay-motors", "--schedule", &sched.display().to_string(), "--out", &out]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("line 2") && err.contains("5 columns"), "{err}");
    let good = write_schedule(&dir, "g.csv", &[(0.0, [1.0; 4]), (0.1, [1.0; 4])]);
    for (args, needle) in [
        (vec!["--init", "speed=1,2,3"], "unknown initial-state key"),
        (vec!["--physics-hz", "510"], "integer multiple"),
        (vec!["--motor-time-constant", "-1"], "time_constant_s"),
        (vec!["--vehicle", "/nonexistent/v.toml"], "cannot read"),
    ] {
        let mut a = vec!["replay-motors", "--schedule", &good, "--out", &out];
        a.extend(args);
        let o = fieldpilot(&a);
        assert_eq!(o.status.code(), Some(1));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle), "expected {needle:?} in {err}");
    }
}
