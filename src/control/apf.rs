//! The paper's APF layer (§4.2–4.3): the repulsive force of Eq. (23) pushes the target
//! seen by the motion controllers (Eq. 21), the target's velocity is the time derivative of
//! the repulsive force (Eq. 22), its radial part is cancelled when it points towards the
//! target (Eq. 24), and the horizontal controller states are rebuilt from both (Eq. 25).
//!
//! Pure functions plus one small stateful helper ([`Apf`]) that keeps the previous force
//! for the time difference. Horizontal geometry only, as in the paper (cylinders are
//! vertical; d_i is the horizontal distance).

use crate::error::ConfigError;
use crate::math::Vec3;
use crate::sensors::ProximityReading;

/// Controller variants of the paper's §5.2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ApfVariant {
    /// 1: the full method — target velocity with radial cancellation (Eq. 22–25).
    #[default]
    Full,
    /// 2: target velocity without the radial cancellation of Eq. (24).
    NoRadialCancellation,
    /// 3: repulsion pushes the target position only; no velocity terms.
    NoVelocity,
}

/// How v_tar = Ḟ_rep (Eq. 22) is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TargetVelocityMethod {
    /// The paper's choice: the time difference of F_rep between control steps.
    #[default]
    TimeDifference,
    /// The analytic form −Σ H_i v with the Hessian of each obstacle's potential.
    Hessian,
}

/// APF parameters; defaults are the paper's §5.2 values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApfParams {
    /// λ of Eq. (23), scales the repulsion (m³: F_rep is added to position errors in metres).
    /// Paper: 0.18.
    pub lambda: f64,
    /// Sensing range d (m); obstacles farther than d do not repel. Paper: 2.
    pub sensing_range_m: f64,
    /// Clipping bound d_c of the radial error (m), Eq. (19)/(21). Paper: 0.5.
    pub clip_m: f64,
    /// v̄, the velocity bound set for testing (m/s). Paper: 2.
    pub v_bar_mps: f64,
    /// ṽ, the trained controllers' natural velocity bound (m/s). Paper: 1.5.
    pub v_tilde_mps: f64,
    /// Controller variant.
    pub variant: ApfVariant,
    /// Target velocity by time difference or by the Hessian.
    pub target_velocity: TargetVelocityMethod,
    /// Smallest d_i used in Eq. (23) (m): keeps the force finite when a reading is at or
    /// inside the surface (d_i = 0 would be infinite). 1 mm.
    pub min_distance_m: f64,
    /// Beyond the paper — the GNRON fix §6.1 proposes: within this horizontal distance of the
    /// target (m) the repulsion is damped by (|e_h|/r_g)², so obstacles next to a goal cannot
    /// hold the vehicle off it (after Ge & Cui's goal-distance factor, the paper's ref. 29).
    /// 0 = off (the paper's method).
    pub gnron_radius_m: f64,
    /// Beyond the paper — a vortex term (§6.1, the paper's refs. 36, 37): each obstacle's force that
    /// pushes away from the target (F_iᵀh > 0) gets `vortex_gain ·` F_i turned 90°
    /// counter-clockwise (seen from above, ENU), so the vehicle slides round obstacles and out
    /// of U-shaped traps instead of stalling head-on. 0 = off (the paper's method).
    pub vortex_gain: f64,
}

impl Default for ApfParams {
    fn default() -> Self {
        Self {
            lambda: 0.18,
            sensing_range_m: 2.0,
            clip_m: 0.5,
            v_bar_mps: 2.0,
            v_tilde_mps: 1.5,
            variant: ApfVariant::Full,
            target_velocity: TargetVelocityMethod::TimeDifference,
            min_distance_m: 1e-3,
            gnron_radius_m: 0.0,
            vortex_gain: 0.0,
        }
    }
}

impl ApfParams {
    /// Checks every value.
    ///
    /// # Errors
    /// [`ConfigError`] naming the bad parameter.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (n, v) in [
            ("lambda", self.lambda),
            ("sensing_range_m", self.sensing_range_m),
            ("clip_m", self.clip_m),
            ("v_bar_mps", self.v_bar_mps),
            ("v_tilde_mps", self.v_tilde_mps),
            ("min_distance_m", self.min_distance_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError(format!("apf.{n} must be finite and > 0 (got {v})")));
            }
        }
        for (n, v) in [("gnron_radius_m", self.gnron_radius_m), ("vortex_gain", self.vortex_gain)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ConfigError(format!("apf.{n} must be finite and >= 0 (got {v})")));
            }
        }
        if self.min_distance_m >= self.sensing_range_m {
            return Err(ConfigError("apf.min_distance_m must be below apf.sensing_range_m".into()));
        }
        Ok(())
    }

    /// The velocity scale ṽ/v̄ of Eq. (18).
    pub fn velocity_scale(&self) -> f64 {
        self.v_tilde_mps / self.v_bar_mps
    }
}

/// Unit vector e_i/|e_i| of a reading, horizontal (None when o_i coincides with p).
fn away(p: &Vec3, r: &ProximityReading) -> Option<Vec3> {
    let e = Vec3::new(p.x - r.closest_point_m.x, p.y - r.closest_point_m.y, 0.0);
    let n = e.norm();
    (n > 0.0).then(|| e / n)
}

/// Eq. (23) for one reading: `F_i = λ (1/d_i² − 1/d²) e_i/|e_i|` if d_i ≤ d, else 0.
pub fn repulsive_force_of(p: &Vec3, r: &ProximityReading, a: &ApfParams) -> Vec3 {
    let d_i = r.horizontal_distance_m.max(a.min_distance_m);
    if d_i > a.sensing_range_m {
        return Vec3::zeros();
    }
    match away(p, r) {
        Some(u) => u * (a.lambda * (1.0 / (d_i * d_i) - 1.0 / (a.sensing_range_m * a.sensing_range_m))),
        None => Vec3::zeros(),
    }
}

/// F_rep = Σ_i F_i over every reading (Eq. 23); other vehicles repel like cylinders.
pub fn repulsive_force(p: &Vec3, obstacles: &[ProximityReading], a: &ApfParams) -> Vec3 {
    obstacles.iter().map(|r| repulsive_force_of(p, r, a)).sum()
}

/// The force that pushes the target: Eq. (23) summed over the readings, plus the optional
/// vortex term, times the optional GNRON damping (both off by default: then this is exactly
/// [`repulsive_force`]). `e_d = p − p_d` gives the direction to the target.
pub fn shaped_force(p: &Vec3, e_d: &Vec3, obstacles: &[ProximityReading], a: &ApfParams) -> Vec3 {
    if a.vortex_gain == 0.0 && a.gnron_radius_m == 0.0 {
        return repulsive_force(p, obstacles, a);
    }
    let (h, _) = crate::math::radial_tangential(e_d);
    let mut f = Vec3::zeros();
    for r in obstacles {
        let fi = repulsive_force_of(p, r, a);
        f += fi;
        if a.vortex_gain > 0.0 && fi.dot(&h) > 0.0 {
            f += Vec3::new(-fi.y, fi.x, 0.0) * a.vortex_gain;
        }
    }
    f * gnron_damping(e_d, a)
}

/// The GNRON damping factor min(1, (|e_h|/r_g)²) (1 when off).
pub fn gnron_damping(e_d: &Vec3, a: &ApfParams) -> f64 {
    if a.gnron_radius_m == 0.0 {
        return 1.0;
    }
    let q = e_d.xy().norm() / a.gnron_radius_m;
    (q * q).min(1.0)
}

/// The analytic Eq. (22) for static obstacles: `Ḟ_rep = Σ_i (∂F_i/∂p) v`, where for a
/// surface of radius R at horizontal distance d_i (u = e_i/|e_i|, r = d_i + R):
/// `∂F_i/∂p = g'(d_i) u uᵀ + g(d_i) (I − u uᵀ) / r`, `g(x) = λ (1/x² − 1/d²)`,
/// `g'(x) = −2λ/x³` (the Jacobian of F = −∇U is −H, so this is −Σ H_i v). A flat or
/// unknown surface (R = ∞) keeps only the radial term.
pub fn repulsive_force_rate(p: &Vec3, v: &Vec3, obstacles: &[ProximityReading], a: &ApfParams) -> Vec3 {
    obstacles.iter().map(|r| repulsive_force_rate_of(p, v, r, a)).sum()
}

/// One reading's term of [`repulsive_force_rate`].
pub fn repulsive_force_rate_of(p: &Vec3, v: &Vec3, r: &ProximityReading, a: &ApfParams) -> Vec3 {
    let vh = Vec3::new(v.x, v.y, 0.0);
    let d_i = r.horizontal_distance_m.max(a.min_distance_m);
    if d_i > a.sensing_range_m {
        return Vec3::zeros();
    }
    let Some(u) = away(p, r) else { return Vec3::zeros() };
    let g = a.lambda * (1.0 / (d_i * d_i) - 1.0 / (a.sensing_range_m * a.sensing_range_m));
    let g1 = -2.0 * a.lambda / (d_i * d_i * d_i);
    let radial = u * (g1 * u.dot(&vh));
    let tangential = if r.surface_radius_m.is_finite() {
        (vh - u * u.dot(&vh)) * (g / (d_i + r.surface_radius_m))
    } else {
        Vec3::zeros()
    };
    radial + tangential
}

/// The radial/tangential frame and the pushed errors of Eq. (17) and (21).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PushedErrors {
    /// h = e_h/|e_h| (Eq. 17), world x at the target.
    pub h: Vec3,
    /// T(h) = h × [0, 0, −1].
    pub t: Vec3,
    /// e^rad = clip(e_dᵀh, 0, d_c) − F_repᵀh (Eq. 21): clip first, then push.
    pub e_rad: f64,
    /// e^tan = −F_repᵀT(h) (Eq. 21).
    pub e_tan: f64,
}

/// Eq. (17) and (21) for the error e_d = p − p_d (world) and the repulsive force.
pub fn pushed_errors(e_d: &Vec3, f_rep: &Vec3, clip_m: f64) -> PushedErrors {
    let (h, t) = crate::math::radial_tangential(e_d);
    PushedErrors { h, t, e_rad: e_d.dot(&h).clamp(0.0, clip_m) - f_rep.dot(&h), e_tan: -f_rep.dot(&t) }
}

/// Eq. (24): `v_rad = v_tar` if `hᵀ v_tar > 0`, else 0 — the radial part of the target's
/// velocity is dropped when it points towards the target.
pub fn radial_target_velocity(v_tar: &Vec3, h: &Vec3) -> Vec3 {
    if h.dot(v_tar) > 0.0 { *v_tar } else { Vec3::zeros() }
}

/// The velocity entries of s^rad and s^tan, Eq. (25) (variant 1), or their variant-2/3
/// forms: returns `((ṽ/v̄)(v − v_rad)ᵀh, (ṽ/v̄)(v − v_tar)ᵀT(h))` with v_rad = v_tar for
/// variant 2 and v_tar = 0 for variant 3.
pub fn velocity_entries(v: &Vec3, v_tar: &Vec3, e: &PushedErrors, a: &ApfParams) -> (f64, f64) {
    let k = a.velocity_scale();
    let vh = Vec3::new(v.x, v.y, 0.0);
    let (v_rad, v_t) = match a.variant {
        ApfVariant::Full => (radial_target_velocity(v_tar, &e.h), *v_tar),
        ApfVariant::NoRadialCancellation => (*v_tar, *v_tar),
        ApfVariant::NoVelocity => (Vec3::zeros(), Vec3::zeros()),
    };
    (k * (vh - v_rad).dot(&e.h), k * (vh - v_t).dot(&e.t))
}

/// What pushes the target in a step: Eq. (23)'s force or a layer's shaping of it, and the
/// target velocity that layer gives with it (its own rate: its decisions move no obstacle), or
/// `None` for the paper's (Eq. 22, by time difference or Hessian).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Push {
    /// The force (m).
    pub force: Vec3,
    /// Its rate, when the layer above knows it (m/s).
    pub rate: Option<Vec3>,
}

/// What the APF layer computed for one control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApfOutput {
    /// F_rep (Eq. 23).
    pub repulsive_force: Vec3,
    /// v_tar (Eq. 22); zero for variant 3.
    pub target_velocity: Vec3,
    /// Frame and pushed errors (Eq. 17, 21).
    pub errors: PushedErrors,
    /// Velocity entries of s^rad and s^tan (Eq. 25).
    pub velocity_rad: f64,
    /// See `velocity_rad`.
    pub velocity_tan: f64,
}

/// The APF layer of one vehicle: remembers the previous F_rep for the time difference.
#[derive(Debug, Clone)]
pub struct Apf {
    params: ApfParams,
    previous_force: Option<Vec3>,
}

impl Apf {
    /// An APF layer with validated parameters.
    ///
    /// # Errors
    /// [`ConfigError`] for invalid parameters.
    pub fn try_new(params: ApfParams) -> Result<Self, ConfigError> {
        params.validate()?;
        Ok(Self { params, previous_force: None })
    }

    /// The parameters.
    pub fn params(&self) -> &ApfParams {
        &self.params
    }

    /// Forgets the previous force (start of a flight).
    pub fn reset(&mut self) {
        self.previous_force = None;
    }

    /// One control step at position `p`, velocity `v`, error `e_d = p − p_d`, with the
    /// obstacles sensed now; `dt` is the control period. The first step after a reset has
    /// no previous force, so its time-difference target velocity is zero.
    pub fn step(&mut self, p: &Vec3, v: &Vec3, e_d: &Vec3, obstacles: &[ProximityReading], dt: f64) -> ApfOutput {
        let force = shaped_force(p, e_d, obstacles, &self.params);
        self.step_with(p, v, e_d, obstacles, Push { force, rate: None }, dt)
    }

    /// [`Self::step`] with the push given (a layer above that shapes Eq. 23's sum,
    /// `control::avoidance`); Eq. (21)–(25) as the paper.
    pub fn step_with(
        &mut self,
        p: &Vec3,
        v: &Vec3,
        e_d: &Vec3,
        obstacles: &[ProximityReading],
        push: Push,
        dt: f64,
    ) -> ApfOutput {
        let Push { force: f, rate } = push;
        let a = &self.params;
        let v_tar = match (a.variant, a.target_velocity) {
            (ApfVariant::NoVelocity, _) => Vec3::zeros(),
            _ if rate.is_some() => rate.unwrap_or_default(),
            // The Hessian is that of Eq. (23); with the extras on it covers their Eq. 23 part.
            (_, TargetVelocityMethod::Hessian) => repulsive_force_rate(p, v, obstacles, a) * gnron_damping(e_d, a),
            (_, TargetVelocityMethod::TimeDifference) => self.previous_force.map_or(Vec3::zeros(), |f0| (f - f0) / dt),
        };
        self.previous_force = Some(f);
        let errors = pushed_errors(e_d, &f, a.clip_m);
        let (velocity_rad, velocity_tan) = velocity_entries(v, &v_tar, &errors, a);
        ApfOutput { repulsive_force: f, target_velocity: v_tar, errors, velocity_rad, velocity_tan }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::{ObstacleId, Vehicle2d, ideal_proximity};
    use crate::world::{Cylinder, World};

    fn cylinder_world(x: f64, y: f64, r: f64) -> World {
        World::new("t", vec![], vec![Cylinder { x_m: x, y_m: y, radius_m: r, height_m: 5.0 }])
    }

    fn sense(w: &World, p: &Vec3) -> Vec<ProximityReading> {
        let mut out = Vec::new();
        ideal_proximity(w, p, &[] as &[Vehicle2d], 2.0, &mut out);
        out
    }

    #[test]
    fn eq23_repulsion_points_away_fades_to_zero_at_d_and_decreases_with_distance() {
        let a = ApfParams::default();
        let w = cylinder_world(0.0, 0.0, 1.0);
        let mut last = f64::INFINITY;
        for k in 1..=20 {
            let d = 0.1 * f64::from(k);
            let p = Vec3::new(1.0 + d, 0.0, 2.0);
            let f = repulsive_force(&p, &sense(&w, &p), &a);
            assert!(f.x >= 0.0 && f.y.abs() < 1e-15, "points away from the obstacle");
            let expect = 0.18 * (1.0 / (d * d) - 1.0 / 4.0);
            assert!((f.x - expect).abs() < 1e-12, "d = {d}: {} vs {expect}", f.x);
            assert!(f.norm() <= last);
            last = f.norm();
        }
        assert!(last < 1e-12, "zero at the sensing range");
        let far = Vec3::new(3.5, 0.0, 2.0);
        assert_eq!(repulsive_force(&far, &sense(&w, &far), &a), Vec3::zeros());
    }

    #[test]
    fn eq21_clips_before_pushing() {
        // Target 10 m away along +x (e_d = −10 x̂ ⇒ h = −x̂), repulsion 0.3 m along h.
        let e_d = Vec3::new(-10.0, 0.0, 0.0);
        let f = Vec3::new(-0.3, 0.0, 0.0);
        let e = pushed_errors(&e_d, &f, 0.5);
        assert_eq!(e.h, Vec3::new(-1.0, 0.0, 0.0));
        // clip(10, 0, 0.5) − 0.3 = 0.2; clipping after the push would give 0.5, no effect.
        assert!((e.e_rad - 0.2).abs() < 1e-12);
        assert!(e.e_tan.abs() < 1e-12);
        // A sideways force shows up only in the tangential error: T(h) = h × (0, 0, −1) = −ŷ here.
        let e = pushed_errors(&e_d, &Vec3::new(0.0, 0.4, 0.0), 0.5);
        assert!((e.t - Vec3::new(0.0, -1.0, 0.0)).norm() < 1e-15);
        assert!((e.e_tan - 0.4).abs() < 1e-12 && (e.e_rad - 0.5).abs() < 1e-12);
    }

    #[test]
    fn eq24_cancels_the_radial_target_velocity_only_when_it_points_towards_the_target() {
        let h = Vec3::new(1.0, 0.0, 0.0); // the vehicle is on the +x side of its target
        let away_from_target = Vec3::new(0.5, 0.2, 0.0);
        let towards_target = Vec3::new(-0.5, 0.2, 0.0);
        assert_eq!(radial_target_velocity(&away_from_target, &h), away_from_target);
        assert_eq!(radial_target_velocity(&towards_target, &h), Vec3::zeros());
        assert_eq!(radial_target_velocity(&Vec3::new(0.0, 1.0, 0.0), &h), Vec3::zeros(), "h·v = 0 is cancelled too");
    }

    #[test]
    fn eq25_velocity_entries_per_variant() {
        let e = pushed_errors(&Vec3::new(2.0, 0.0, 0.0), &Vec3::zeros(), 0.5);
        let v = Vec3::new(-1.0, 0.5, 0.3);
        let v_tar = Vec3::new(-0.4, 0.2, 0.0); // points towards the target (h = +x)
        let mut a = ApfParams::default();
        let k = 0.75;
        // Variant 1: radial part cancelled (h·v_tar < 0), tangential kept.
        let (r, t) = velocity_entries(&v, &v_tar, &e, &a);
        assert!((r - k * v.dot(&e.h)).abs() < 1e-12);
        assert!((t - k * (v - v_tar).dot(&e.t)).abs() < 1e-12);
        // Variant 2: no cancellation.
        a.variant = ApfVariant::NoRadialCancellation;
        let (r2, _) = velocity_entries(&v, &v_tar, &e, &a);
        assert!((r2 - k * (-1.0 + 0.4)).abs() < 1e-12);
        // Variant 3: plain scaled velocity.
        a.variant = ApfVariant::NoVelocity;
        assert_eq!(velocity_entries(&v, &v_tar, &e, &a), (-k, k * v.dot(&e.t)));
    }

    #[test]
    fn eq22_hessian_matches_the_time_difference() {
        // GIVEN a vehicle moving past two cylinders, WHEN F_rep is differenced over a tiny
        // step, THEN it agrees with the analytic rate (Hessian · v).
        let a = ApfParams::default();
        let w = World::new(
            "t",
            vec![],
            vec![
                Cylinder { x_m: 0.0, y_m: 0.0, radius_m: 1.0, height_m: 5.0 },
                Cylinder { x_m: 2.5, y_m: 1.5, radius_m: 0.9, height_m: 5.0 },
            ],
        );
        for (p, v) in [
            (Vec3::new(1.4, 0.5, 2.0), Vec3::new(0.3, 1.1, 0.0)),
            (Vec3::new(1.2, -0.9, 2.0), Vec3::new(-0.7, 0.2, 0.4)),
        ] {
            let h = 1e-6;
            let p2 = p + v * h;
            let fd = (repulsive_force(&p2, &sense(&w, &p2), &a) - repulsive_force(&p, &sense(&w, &p), &a)) / h;
            let an = repulsive_force_rate(&p, &v, &sense(&w, &p), &a);
            assert!((fd - an).norm() < 1e-4 * (1.0 + an.norm()), "fd {fd} vs analytic {an}");
        }
    }

    #[test]
    fn apf_step_differences_forces_and_other_vehicles_repel() {
        let mut apf = Apf::try_new(ApfParams::default()).unwrap();
        let w = World::new("t", vec![], vec![]);
        let others = [Vehicle2d { index: 1, position_m: Vec3::new(1.0, 0.0, 2.0), radius_m: 0.06 }];
        let mut obs = Vec::new();
        let p0 = Vec3::new(0.0, 0.0, 2.0);
        ideal_proximity(&w, &p0, &others, 2.0, &mut obs);
        assert_eq!(obs[0].id, ObstacleId::Vehicle(1));
        let o0 = apf.step(&p0, &Vec3::zeros(), &Vec3::new(-5.0, 0.0, 0.0), &obs, 0.02);
        assert!(o0.repulsive_force.x < 0.0, "pushed away from the other vehicle");
        assert_eq!(o0.target_velocity, Vec3::zeros(), "no previous force on the first step");
        let p1 = Vec3::new(0.1, 0.0, 2.0);
        ideal_proximity(&w, &p1, &others, 2.0, &mut obs);
        let o1 = apf.step(&p1, &Vec3::new(5.0, 0.0, 0.0), &Vec3::new(-4.9, 0.0, 0.0), &obs, 0.02);
        let expect = (o1.repulsive_force - o0.repulsive_force) / 0.02;
        assert!((o1.target_velocity - expect).norm() < 1e-12);
        assert!(ApfParams { clip_m: -1.0, ..ApfParams::default() }.validate().is_err());
    }

    #[test]
    fn extras_are_off_by_default_and_shape_the_force_when_on() {
        let w = cylinder_world(0.0, 0.0, 1.0);
        let p = Vec3::new(1.5, 0.0, 2.0);
        let obs = sense(&w, &p);
        // Target straight through the cylinder: the obstacle pushes away from it (+x = +h).
        let e_d = Vec3::new(6.5, 0.0, 0.0);
        let plain = repulsive_force(&p, &obs, &ApfParams::default());
        assert_eq!(shaped_force(&p, &e_d, &obs, &ApfParams::default()), plain);
        let v = ApfParams { vortex_gain: 1.0, ..ApfParams::default() };
        let f = shaped_force(&p, &e_d, &obs, &v);
        assert!((f.x - plain.x).abs() < 1e-15 && (f.y - plain.x).abs() < 1e-15, "turned 90° CCW and added: {f}");
        // With the target on this side the force pulls no one away from it: no vortex.
        let e_near = Vec3::new(-3.0, 0.0, 0.0);
        assert_eq!(shaped_force(&p, &e_near, &obs, &v), plain);
        // GNRON damping: (|e|/r_g)² inside r_g, 1 outside.
        let g = ApfParams { gnron_radius_m: 1.0, ..ApfParams::default() };
        let close = Vec3::new(0.5, 0.0, 0.0);
        assert!((shaped_force(&p, &close, &obs, &g) - plain * 0.25).norm() < 1e-15);
        assert_eq!(shaped_force(&p, &e_d, &obs, &g), plain);
        assert!(ApfParams { vortex_gain: f64::NAN, ..ApfParams::default() }.validate().is_err());
        assert!(ApfParams { gnron_radius_m: -1.0, ..ApfParams::default() }.validate().is_err());
    }

    /// The largest push-back F_repᵀh met on the axis of a gap `gap` m wide between two
    /// cylinders of radius `r`, flying towards a target far beyond it.
    fn gap_push(gap: f64, r: f64) -> f64 {
        let c = gap / 2.0 + r;
        let w = World::new(
            "gap",
            vec![],
            vec![
                Cylinder { x_m: -c, y_m: 0.0, radius_m: r, height_m: 5.0 },
                Cylinder { x_m: c, y_m: 0.0, radius_m: r, height_m: 5.0 },
            ],
        );
        let a = ApfParams::default();
        let e_d = Vec3::new(0.0, 10.0, 0.0); // the target is 10 m ahead (−y) of the gap line
        (1..400)
            .map(|k| {
                let p = Vec3::new(0.0, 0.005 * f64::from(k), 2.0);
                let f = repulsive_force(&p, &sense(&w, &p), &a);
                pushed_errors(&(e_d + p), &f, a.clip_m).h.dot(&f)
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn with_the_papers_lambda_and_d_c_narrow_gaps_are_equilibria() {
        // Eq. 21: the vehicle stalls where F_repᵀh reaches d_c. On a gap's axis the two
        // cylinders' lateral pushes cancel and their push-back adds up, so a gap is passable
        // only if the push-back stays below d_c = 0.5 m all the way in. This is why the
        // d_min = 0.7 forests are much harder here than in the paper (README, Table 2).
        assert!(gap_push(0.7, 1.0) > 0.5, "r = 1 m, 0.7 m gap: {}", gap_push(0.7, 1.0));
        assert!(gap_push(0.9, 1.0) < 0.5, "r = 1 m, 0.9 m gap: {}", gap_push(0.9, 1.0));
        assert!(gap_push(0.6, 0.4) > 0.5 && gap_push(1.0, 0.4) < 0.5);
    }
}
