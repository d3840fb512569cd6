//! The shaping's rules, each on the geometry that sets it off.

use super::*;
use crate::control::apf::{ApfParams, repulsive_force};
use crate::sensors::{Vehicle2d, ideal_proximity};
use crate::world::{Cylinder, World};

fn world(cylinders: &[(f64, f64, f64)]) -> World {
    let c = cylinders.iter().map(|&(x, y, r)| Cylinder { x_m: x, y_m: y, radius_m: r, height_m: 5.0 }).collect();
    World::new("t", vec![], c)
}

fn sense(w: &World, p: &Vec3) -> Vec<ProximityReading> {
    let mut out = Vec::new();
    ideal_proximity(w, p, &[] as &[Vehicle2d], 2.0, &mut out);
    out
}

/// The shaped force after enough steps for the slew limit to settle.
fn settled(s: &mut Shaper, p: &Vec3, e_d: &Vec3, obs: &[ProximityReading], a: &ApfParams) -> Vec3 {
    let mut f = Vec3::zeros();
    for _ in 0..200 {
        f = s.force(p, &Vec3::zeros(), e_d, obs, a, 0.02).0;
    }
    f
}

/// The defaults without rule 6 (the tests of rules 1–4 compare with Eq. 23's own force).
fn unbounded() -> ShapingParams {
    ShapingParams { bound_share: 0.0, target_speed_max_mps: 0.0, ..Default::default() }
}

// The target is 8 m along +x; h = e_d/|e_d| points back along −x.
const TARGET_X: f64 = 8.0;

fn e_d(p: &Vec3) -> Vec3 {
    p - Vec3::new(TARGET_X, 0.0, p.z)
}

#[test]
fn rule1_a_gap_the_vehicle_fits_through_no_longer_holds_it_off() {
    // Two r = 1 m cylinders with a 0.7 m surface gap (d_min of the densest forests) on
    // the way; the vehicle 0.5 m before the gap's line, on its centre line.
    let w = world(&[(1.0, 1.35, 1.0), (1.0, -1.35, 1.0)]);
    let p = Vec3::new(0.5, 0.0, 2.5);
    let (obs, a) = (sense(&w, &p), ApfParams::default());
    let (h, _) = radial_tangential(&e_d(&p));
    // The paper's Eq. (23): the push-back exceeds d_c, so Eq. (21)'s e^rad < 0 — the
    // Eq. (21) equilibrium in front of the gap (issue #15).
    let paper = repulsive_force(&p, &obs, &a);
    assert!(paper.dot(&h) > a.clip_m, "paper push-back {}", paper.dot(&h));
    let fp = ShapingParams { stall_time_s: 0.0, ..Default::default() };
    let f = settled(&mut Shaper::new(fp), &p, &e_d(&p), &obs, &a);
    // Eq. (21)'s e^rad stays positive: no equilibrium (the cap, a little above it where
    // the safety fade keeps part of the push-back of an obstacle this close).
    assert!(f.dot(&h) < 0.6 * a.clip_m, "push-back {}", f.dot(&h));
    assert!(f.y.abs() < 1e-9, "symmetric gap: no sideways push ({})", f.y);
    // Rule 1 only: the side rule has nothing to do here (nothing blocks).
    assert_eq!(Shaper::new(fp).force(&p, &Vec3::zeros(), &e_d(&p), &obs, &a, 0.02).2.blocking, 0);
}

#[test]
fn rule1_a_gap_narrower_than_the_corridor_still_holds_the_vehicle_off() {
    // 0.3 m gap < 2 × 0.2 m: both cylinders are in the corridor, their push-back stays.
    let w = world(&[(1.0, 1.15, 1.0), (1.0, -1.15, 1.0)]);
    let p = Vec3::new(0.6, 0.0, 2.5);
    let (obs, a) = (sense(&w, &p), ApfParams::default());
    let (h, _) = radial_tangential(&e_d(&p));
    let paper = repulsive_force(&p, &obs, &a);
    let only_rule1 = ShapingParams { side_gain: 0.0, stall_time_s: 0.0, ..unbounded() };
    let f = settled(&mut Shaper::new(only_rule1), &p, &e_d(&p), &obs, &a);
    assert!((f.dot(&h) - paper.dot(&h)).abs() < 1e-9, "{} vs {}", f.dot(&h), paper.dot(&h));
    // With rule 6 each cylinder pushes back with its F_i shortened to d_c: the sum of the
    // two bounded pushes' parts along h, no more (here below d_c: 0.22 m from both
    // surfaces the vehicle is no longer held off this gap, only slowed).
    let bounded = ShapingParams { side_gain: 0.0, stall_time_s: 0.0, ..Default::default() };
    let f = settled(&mut Shaper::new(bounded), &p, &e_d(&p), &obs, &a);
    let expect: f64 = obs.iter().map(|r| a.force_of(&p, r).normalize().dot(&h) * a.clip_m).sum();
    assert!(paper.dot(&h) > 2.0 * a.clip_m && (f.dot(&h) - expect).abs() < 1e-9, "{} vs {expect}", f.dot(&h));
    assert!(f.y.abs() < 1e-9, "still centred ({})", f.y);
}

#[test]
fn rule2_a_cylinder_dead_ahead_is_passed_on_a_chosen_side_with_a_bounded_push() {
    let a = ApfParams::default();
    // Rule 2 alone: no escape (rule 3) while the force settles.
    let fp = ShapingParams { stall_time_s: 0.0, ..Default::default() };
    let p = Vec3::new(0.0, 0.0, 2.5);
    let (_, t) = radial_tangential(&e_d(&p));
    // Dead ahead: no evidence either way, the default side (+T).
    let w = world(&[(1.5, 0.0, 1.0)]);
    let obs = sense(&w, &p);
    let f = settled(&mut Shaper::new(fp), &p, &e_d(&p), &obs, &a);
    let side = f.dot(&t) - repulsive_force(&p, &obs, &a).dot(&t);
    assert!(side > 0.0 && side <= fp.side_max_m + 1e-9, "sideways push {side}");
    // Centred 0.3 m to +T: the side is away from it (−T), and it is kept while the
    // cylinder blocks even when the vehicle drifts past its centre line.
    let w = world(&[(1.5, 0.3 * t.y, 1.0)]);
    let mut s = Shaper::new(fp);
    let f = settled(&mut s, &p, &e_d(&p), &sense(&w, &p), &a);
    assert!(f.dot(&t) < 0.0, "goes round on the free side: {}", f.dot(&t));
    let q = Vec3::new(0.0, 0.4 * t.y, 2.5);
    let f = settled(&mut s, &q, &e_d(&q), &sense(&w, &q), &a);
    let side = f.dot(&t) - repulsive_force(&q, &sense(&w, &q), &a).dot(&t);
    assert!(side < 0.0, "the chosen side is kept: {side}");
}

#[test]
fn rule3_no_progress_for_stall_t_starts_an_escape_to_the_freer_side_then_the_other() {
    let a = ApfParams::default();
    let fp = ShapingParams::default();
    // A cylinder ahead and a little to −T: the freer side is +T.
    let p = Vec3::new(0.0, 0.0, 2.5);
    let (_, t) = radial_tangential(&e_d(&p));
    let w = world(&[(1.3, -0.2 * t.y, 1.0)]);
    let obs = sense(&w, &p);
    let mut s = Shaper::new(fp);
    let steps = (fp.stall_time_s / 0.02).round() as usize;
    for k in 0..steps - 2 {
        assert!(!s.force(&p, &Vec3::zeros(), &e_d(&p), &obs, &a, 0.02).2.escaping, "no escape at step {k}");
    }
    let mut escaping_at = None;
    for k in 0..10 {
        if s.force(&p, &Vec3::zeros(), &e_d(&p), &obs, &a, 0.02).2.escaping {
            escaping_at = Some(k);
            break;
        }
    }
    assert!(escaping_at.is_some(), "an escape after {} s without progress", fp.stall_time_s);
    assert_eq!(s.escapes, 1);
    let first = s.escape.unwrap().direction;
    assert!(first.dot(&t) > 0.0, "to the freer side");
    // Still no progress after the escape: the next one goes the other way.
    for _ in 0..((fp.escape_time_s + fp.stall_time_s) / 0.02) as usize + 5 {
        s.force(&p, &Vec3::zeros(), &e_d(&p), &obs, &a, 0.02);
    }
    assert_eq!(s.escapes, 2);
    assert!(s.escape.unwrap().direction.dot(&first) < 0.0, "the other side");
    // Near the target no escape starts.
    let near = Vec3::new(TARGET_X - 0.3, 0.0, 2.5);
    let mut s = Shaper::new(fp);
    for _ in 0..500 {
        s.force(&near, &Vec3::zeros(), &e_d(&near), &[], &a, 0.02);
    }
    assert_eq!(s.escapes, 0);
}

#[test]
fn the_blocking_weight_fades_continuously_and_the_shaping_moves_the_target_at_a_bounded_rate() {
    let fp = unbounded();
    let p = Vec3::new(0.0, 0.0, 2.5);
    let ahead = Vec3::x();
    let mut last = 1.0;
    for k in 0..=60 {
        // A cylinder 1.5 m ahead, its centre moved sideways 1 cm at a time.
        let y = 1.0 + 0.01 * f64::from(k);
        let w = world(&[(1.5, y, 1.0)]);
        let b = sense(&w, &p).first().map_or(0.0, |r| blocking_weight(&p, &ahead, 8.0, r, &fp));
        assert!(b <= last + 1e-12 && (last - b) <= 0.01 / fp.blend_m + 1e-9, "k = {k}: {last} -> {b}");
        last = b;
    }
    assert_eq!(last, 0.0);
    // A side chosen, an escape begun: the target moves at most shaping_rate_mps.
    let a = ApfParams::default();
    let w = world(&[(1.3, 0.0, 1.0)]);
    let obs = sense(&w, &p);
    let mut s = Shaper::new(fp);
    let raw = repulsive_force(&p, &obs, &a);
    let mut prev = raw;
    for _ in 0..400 {
        let f = s.force(&p, &Vec3::zeros(), &e_d(&p), &obs, &a, 0.02).0;
        assert!(((f - raw) - (prev - raw)).norm() <= fp.shaping_rate_mps * 0.02 + 1e-12);
        prev = f;
    }
    assert!(ShapingParams { blend_m: 0.0, ..fp }.validate().is_err());
    assert!(ShapingParams { stall_time_s: f64::NAN, ..fp }.validate().is_err());
}

#[test]
fn rule5_closing_faster_than_the_envelope_pushes_the_target_back_and_nothing_else_does() {
    let fp = ShapingParams::default();
    let w = world(&[(1.0, 0.0, 0.3)]);
    let p = Vec3::new(0.0, 0.0, 1.0);
    let obs = sense(&w, &p);
    // 0.7 m from the surface: the envelope is √(2 · 0.25 · (0.7 − 0.15)) ≈ 0.524 m/s.
    let envelope = (2.0 * fp.brake_accel_mps2 * (0.7 - fp.keep_clear_m)).sqrt();
    let towards = rule5_brake(&p, &Vec3::new(0.7, 0.0, 0.0), &obs, &fp, 0.5);
    assert!((towards - Vec3::new(-fp.brake_gain_s * (0.7 - envelope), 0.0, 0.0)).norm() < 1e-12, "{towards:?}");
    // Slower than the envelope, moving away or past: nothing.
    assert_eq!(rule5_brake(&p, &Vec3::new(0.5, 0.0, 0.0), &obs, &fp, 0.5), Vec3::zeros());
    assert_eq!(rule5_brake(&p, &Vec3::new(-2.0, 0.0, 0.0), &obs, &fp, 0.5), Vec3::zeros());
    assert_eq!(rule5_brake(&p, &Vec3::new(0.0, 2.0, 0.0), &obs, &fp, 0.5), Vec3::zeros());
    // At most d_c, and off when the rule is.
    assert!((rule5_brake(&p, &Vec3::new(3.0, 0.0, 0.0), &obs, &fp, 0.5).norm() - 0.5).abs() < 1e-12);
    let off = ShapingParams { brake_accel_mps2: 0.0, ..fp };
    assert_eq!(rule5_brake(&p, &Vec3::new(3.0, 0.0, 0.0), &obs, &off, 0.5), Vec3::zeros());
}

#[test]
fn the_shaping_never_pushes_the_target_towards_an_obstacle_within_keep_clear() {
    let a = ApfParams::default();
    let fp = unbounded();
    // Stalled with a cylinder 0.1 m to the side the escape would take.
    let p = Vec3::new(0.0, 0.0, 2.5);
    let (_, t) = radial_tangential(&e_d(&p));
    let side = world(&[(0.0, 1.1 * t.y, 1.0), (1.2, -0.5 * t.y, 0.3)]);
    let obs = sense(&side, &p);
    let mut s = Shaper::new(fp);
    let raw = repulsive_force(&p, &obs, &a);
    for _ in 0..400 {
        let f = s.force(&p, &Vec3::zeros(), &e_d(&p), &obs, &a, 0.02).0;
        let extra = f - raw;
        assert!(extra.dot(&t) <= 1e-9, "towards the close cylinder: {}", extra.dot(&t));
    }
}

#[test]
fn rule6_bounds_the_push_and_the_target_velocity_near_a_surface_and_changes_nothing_far_off() {
    let a = ApfParams::default();
    let fp = ShapingParams {
        stall_time_s: 0.0,
        side_gain: 0.0,
        brake_accel_mps2: 0.0,
        cruise_clip_m: 0.0,
        ..Default::default()
    };
    let w = world(&[(0.0, 1.12, 1.0)]);
    // 0.12 m from the surface, moving towards it at 1 m/s; the target far along +x.
    let p = Vec3::new(0.0, 0.0, 2.5);
    let v = Vec3::new(0.0, 1.0, 0.0);
    let obs = sense(&w, &p);
    let paper = repulsive_force(&p, &obs, &a);
    assert!(paper.norm() > 20.0 * a.clip_m, "Eq. (23) at 0.12 m: {}", paper.norm());
    let (f, v_tar, _) = Shaper::new(fp).force(&p, &v, &e_d(&p), &obs, &a, 0.02);
    let (f0, v_tar0, _) = Shaper::new(ShapingParams { bound_share: 0.0, target_speed_max_mps: 0.0, ..fp }).force(
        &p,
        &v,
        &e_d(&p),
        &obs,
        &a,
        0.02,
    );
    assert!((f.norm() - fp.bound_share * a.clip_m).abs() < 1e-12, "|F| = {}", f.norm());
    assert!((f.normalize() - f0.normalize()).norm() < 1e-12, "the direction is kept");
    assert!(v_tar0.norm() > 10.0 && (v_tar.norm() - fp.target_speed_max_mps).abs() < 1e-12, "{v_tar0:?} -> {v_tar:?}");
    // The brake comes on top of the bound: closing at 1 m/s it backs the vehicle away.
    let braking = ShapingParams { brake_accel_mps2: 0.25, ..fp };
    let (fb, _, _) = Shaper::new(braking).force(&p, &v, &e_d(&p), &obs, &a, 0.02);
    assert!(fb.y < -fp.bound_share * a.clip_m, "brake beyond the bound: {fb:?}");
    // 1.5 m off the surface the force is far below d_c: the bound changes nothing.
    let far = Vec3::new(0.0, -1.38, 2.5);
    let obs = sense(&w, &far);
    let (f, r, _) = Shaper::new(fp).force(&far, &v, &e_d(&far), &obs, &a, 0.02);
    let (f0, r0, _) = Shaper::new(ShapingParams { bound_share: 0.0, target_speed_max_mps: 0.0, ..fp }).force(
        &far,
        &v,
        &e_d(&far),
        &obs,
        &a,
        0.02,
    );
    assert!(f.norm() > 0.0 && f == f0 && r == r0);
}

#[test]
fn rule3_no_escape_once_the_vehicle_has_been_near_its_goal_until_the_goal_changes() {
    let a = ApfParams::default();
    let fp = ShapingParams::default();
    // A cylinder beside the way; the vehicle first 0.3 m from its target, then held still
    // 0.8 m from it (an estimate that wandered): no progress, but it has arrived.
    let w = world(&[(TARGET_X - 0.8, 0.6, 0.3)]);
    let near = Vec3::new(TARGET_X - 0.3, 0.0, 2.5);
    let out = Vec3::new(TARGET_X - 0.8, 0.0, 2.5);
    let mut s = Shaper::new(fp);
    s.force(&near, &Vec3::zeros(), &e_d(&near), &sense(&w, &near), &a, 0.02);
    let steps = (3.0 * fp.stall_time_s / 0.02) as usize;
    for k in 0..steps {
        assert!(!s.force(&out, &Vec3::zeros(), &e_d(&out), &sense(&w, &out), &a, 0.02).2.escaping, "step {k}");
    }
    // The same wait without having arrived (a fresh target): it escapes.
    let mut fresh = Shaper::new(fp);
    let escaped =
        (0..steps).any(|_| fresh.force(&out, &Vec3::zeros(), &e_d(&out), &sense(&w, &out), &a, 0.02).2.escaping);
    assert!(escaped, "0.8 m out without having arrived is a stall");
    // A new target (reset) forgets the arrival.
    s.reset();
    let escaped = (0..steps).any(|_| s.force(&out, &Vec3::zeros(), &e_d(&out), &sense(&w, &out), &a, 0.02).2.escaping);
    assert!(escaped);
}

#[test]
fn rule7_a_free_lane_lets_the_radial_error_reach_the_cruise_clip_and_an_obstacle_on_it_takes_it_back() {
    let a = ApfParams::default();
    // (No escape: the vehicle of the test stands still.)
    let fp = ShapingParams { cruise_clip_m: 1.0, stall_time_s: 0.0, ..Default::default() };
    let p = Vec3::new(0.0, 0.0, 2.5);
    let (h, _) = radial_tangential(&e_d(&p));
    // Nothing sensed: the lane is free, and Eq. (21)'s e^rad = d_c − F·h reaches 1 m.
    let f = settled(&mut Shaper::new(fp), &p, &e_d(&p), &[], &a);
    assert!((a.clip_m - f.dot(&h) - 1.0).abs() < 1e-9, "e_rad {}", a.clip_m - f.dot(&h));
    // Off (the default): no pull at all.
    let off = ShapingParams { cruise_clip_m: 0.0, ..fp };
    assert_eq!(settled(&mut Shaper::new(off), &p, &e_d(&p), &[], &a), Vec3::zeros());
    // An r = 0.3 m cylinder on the way, its centre 1.5 m ahead: the 0.2 m lane meets it
    // 1.5 − 0.5 = 1.0 m ahead, so the clip grows by (1.0 − 0.75) / 1.25 of the 0.5 m: 0.1 m.
    let w = world(&[(1.5, 0.0, 0.3)]);
    let obs = sense(&w, &p);
    assert!((rule7_cruise(&p, &Way::new(&Vec3::zeros(), &e_d(&p)), &obs, &fp, a.clip_m) - 0.1).abs() < 1e-9);
    // A wall's closest point 1.2 m away, off to the side but ahead: the lane ends there, (1.2 −
    // 0.75) / 1.25 of the 0.5 m.
    let wall = ProximityReading {
        id: crate::sensors::ObstacleId::Box(0),
        closest_point_m: Vec3::new(0.72, 0.96, 2.5),
        horizontal_distance_m: 1.2,
        surface_radius_m: f64::INFINITY,
    };
    let got = rule7_cruise(&p, &Way::new(&Vec3::zeros(), &e_d(&p)), &[wall], &fp, a.clip_m);
    assert!((got - 0.18).abs() < 1e-9, "{got}");
    // Another vehicle in range, even beside the way: no cruise.
    let mut other = sense(&world(&[]), &p);
    other.push(ProximityReading {
        id: crate::sensors::ObstacleId::Vehicle(1),
        closest_point_m: Vec3::new(0.0, 1.5, 2.5),
        horizontal_distance_m: 1.5,
        surface_radius_m: 0.06,
    });
    assert_eq!(rule7_cruise(&p, &Way::new(&Vec3::zeros(), &e_d(&p)), &other, &fp, a.clip_m), 0.0);
    // The same cylinder 0.6 m beside the way does not block the lane: the full 0.5 m.
    let beside = sense(&world(&[(1.3, 1.1, 0.3)]), &p);
    assert!((rule7_cruise(&p, &Way::new(&Vec3::zeros(), &e_d(&p)), &beside, &fp, a.clip_m) - 0.5).abs() < 1e-9);
    // 0.7 m from the target the clip never reaches past it: 0.2 m more at most.
    let near = Vec3::new(TARGET_X - 0.7, 0.0, 2.5);
    assert!((rule7_cruise(&near, &Way::new(&Vec3::zeros(), &e_d(&near)), &[], &fp, a.clip_m) - 0.2).abs() < 1e-9);
}
