//! fieldpilot's avoidance, beyond the paper (issue #15): the paper's APF layer (Eq. 21–25)
//! with its force reshaped so that the vehicle does not stall in front of a gap it fits
//! through. Local and reactive: it uses only the readings within the sensing range, the
//! vehicle's position and its target; the shipped DRL cascade chases the pushed target as
//! in the paper.
//!
//! Six rules, the switchable ones measured one by one in `docs/fieldpilot.md`:
//!
//! 1. **Corridor** — an obstacle pushes the target back (the part of F_i along h, Eq. 21's
//!    F_repᵀh > 0) only if it is in the corridor the vehicle needs on its straight way to
//!    the target: the segment from p to the target, widened by `half_width_m` (the collision
//!    radius plus a margin). The lateral part of every F_i stays, so between two cylinders
//!    the vehicle is centred, and a gap wider than 2 × `half_width_m` no longer holds it
//!    off in an Eq. (21) equilibrium. The weight goes from 1 inside the corridor to 0 at
//!    `blend_m` outside it, so F_rep — and its time difference, v_tar of Eq. (22) — stays
//!    continuous.
//! 2. **Chosen side** — an obstacle in the corridor also pushes sideways (`side_gain` |F_i|
//!    along ±T(h)), every blocking obstacle to the same side: away from their weighted
//!    centre, kept (hysteresis) until the evidence for the other side is clearly larger.
//!    This breaks the head-on symmetry that holds the paper's method in front of a cylinder
//!    or another vehicle; with nothing to choose between, the side is +T(h) for every
//!    vehicle, so two vehicles meeting head-on pass each other the same way.
//! 3. **Escape** — no progress: if the distance to the target has not shrunk by
//!    `stall_progress_m` for `stall_time_s`, the target is pushed `escape_push_m` to the
//!    freer side (less repulsion) for `escape_time_s`, ramped in and out; a second stall in a
//!    row escapes to the other side.
//! 4. **Safety and smoothness** — see [`FieldpilotParams::keep_clear_m`] and the rates.
//! 5. **Brake** — closing on any reading faster than √(2 a (d − keep_clear)) pushes the target
//!    away from it by `brake_gain_s` per m/s of excess, at most `brake_max_share` × d_c in
//!    all: a vehicle freed from the push-back no longer reaches the speed v̄ allows on its
//!    way into a cylinder.
//! 6. **Bound** — each obstacle's F_i (Eq. 23) is at most `bound_share` × d_c long (its rate
//!    scaled with it), and the target velocity (Eq. 22) at most `target_speed_max_mps`.
//!    Eq. (23) grows as 1/d² and its rate as 1/d³: a vehicle 0.1–0.3 m from one cylinder had
//!    its target pushed up to 5 m and a target velocity of 10–80 m/s, and was flung across the
//!    gap into the next cylinder at 1–2.8 m/s — every one of the 21 collisions of 200
//!    dense-forest trials was such a rebound (docs/fieldpilot.md). Bounded at d_c, one obstacle
//!    alone never makes Eq. (21)'s e_rad negative: it stops the vehicle and the other rules
//!    turn it aside; only the brake (rule 5, outside the bound) backs it away. Bounding the sum
//!    instead of each F_i was measured too: it scales the side push and the escape down with
//!    the repulsion and parks the vehicle at e_rad = 0 in front of gaps.
//!
//! Ideas measured and not kept are listed in `docs/fieldpilot.md` with their numbers.

use crate::control::drl::radial_tangential;
use crate::error::ConfigError;
use crate::math::Vec3;
use crate::sensors::ProximityReading;

/// The paper's per-obstacle repulsion the shaping starts from — Eq. (23), its analytic rate
/// (Eq. 22) and d_c — as the APF layer ([`crate::control::apf::ApfParams`]) provides it.
pub trait Repulsion {
    /// F_i of Eq. (23) at `p`.
    fn force_of(&self, p: &Vec3, r: &ProximityReading) -> Vec3;
    /// Ḟ_i at `p` moving at `v` (the Hessian form of Eq. 22).
    fn rate_of(&self, p: &Vec3, v: &Vec3, r: &ProximityReading) -> Vec3;
    /// The clipping bound d_c of Eq. (21) (m).
    fn clip_m(&self) -> f64;
}

/// Parameters of fieldpilot's force shaping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldpilotParams {
    /// Half-width of the corridor the vehicle needs (m): collision radius 0.06 m of the
    /// Crazyflie plus a 0.14 m margin. A gap narrower than twice this still pushes it back
    /// (as far as rule 6 lets each obstacle push).
    pub half_width_m: f64,
    /// Width of the band outside the corridor over which an obstacle's push-back fades (m).
    pub blend_m: f64,
    /// Rule 1 on/off.
    pub corridor: bool,
    /// Rule 1: an obstacle also counts as in the corridor when it lies within the
    /// half-width of where the current velocity takes the vehicle in this many seconds.
    pub lookahead_s: f64,
    /// Rule 1: the push-back of the obstacles outside the corridor is not dropped but
    /// capped at this share of d_c, so the vehicle slows down beside obstacles but never
    /// stops (Eq. 21's e^rad stays ≥ (1 − share) d_c). 0 = dropped.
    pub pass_back_share: f64,
    /// Rule 2's sideways push per unit of a blocking obstacle's |F_i| (0 = off).
    pub side_gain: f64,
    /// Rule 2: the sideways push is at most this (m).
    pub side_max_m: f64,
    /// Rule 3: no progress for this long starts an escape (s; 0 = off). `FP_STALL_T`.
    pub stall_time_s: f64,
    /// Rule 3: the distance to the target must shrink by this much to count as progress (m).
    pub stall_progress_m: f64,
    /// Rule 3: how long an escape lasts (s).
    pub escape_time_s: f64,
    /// Rule 3: how far the escape pushes the target sideways (m).
    pub escape_push_m: f64,
    /// How fast the shaping's change to Eq. (23)'s force may move the target (m/s): the
    /// rules decide in steps (a side chosen, an escape started), and their time difference
    /// would reach the DRL states as a target velocity spike through Eq. (22).
    pub shaping_rate_mps: f64,
    /// Below this horizontal speed the shaping acts in full (m/s).
    pub slow_mps: f64,
    /// At and above this speed the shaping is off, the paper's force alone (m/s; at most
    /// `slow_mps` = never off).
    pub fast_mps: f64,
    /// Safety: the shaping's push towards an obstacle fades out between
    /// `keep_clear_m` + `clear_band_m` and `keep_clear_m` from it (m).
    pub keep_clear_m: f64,
    /// See `keep_clear_m` (m).
    pub clear_band_m: f64,
    /// Rule 3: within this distance of the target no escape starts (m): near the goal the
    /// vehicle is slow because it arrives. Once it has been this close, no escape starts
    /// until the target changes: a vehicle holding its goal is not stalled when its position
    /// estimate wanders further out (as PX4 SIH's does with its simulated GPS noise).
    pub near_goal_m: f64,
    /// Rule 5: the deceleration the vehicle is assumed to brake at (m/s²; 0 = off): closing
    /// on an obstacle faster than it could stop before `keep_clear_m` pushes the target back.
    /// A speed envelope more than a braking model: 0.25 gives √(0.5 d) — 0.71 m/s towards a
    /// surface 1 m away, 0.39 m/s at 0.3 m (measured best of 0.1–3, docs/fieldpilot.md).
    pub brake_accel_mps2: f64,
    /// Rule 5: the push-back per m/s of closing speed over the stoppable one (s).
    pub brake_gain_s: f64,
    /// Rule 5: the brake's push is at most this share of d_c (its length, m, over d_c).
    pub brake_max_share: f64,
    /// Rule 6: each obstacle's F_i (Eq. 23) is at most this share of d_c long (0 = unbounded,
    /// as in the paper).
    pub bound_share: f64,
    /// Rule 6: the target velocity v_tar (Eq. 22) is at most this fast (m/s; 0 = unbounded).
    pub target_speed_max_mps: f64,
}

impl Default for FieldpilotParams {
    fn default() -> Self {
        Self {
            half_width_m: 0.2,
            blend_m: 0.1,
            corridor: true,
            lookahead_s: 1.0,
            pass_back_share: 0.5,
            side_gain: 1.0,
            side_max_m: 0.5,
            stall_time_s: 2.0,
            stall_progress_m: 0.2,
            escape_time_s: 4.0,
            escape_push_m: 0.6,
            near_goal_m: 0.5,
            brake_accel_mps2: 0.25,
            brake_gain_s: 1.5,
            brake_max_share: 4.0,
            bound_share: 1.0,
            target_speed_max_mps: 0.6,
            shaping_rate_mps: 1.0,
            slow_mps: 0.8,
            fast_mps: 1.5,
            keep_clear_m: 0.15,
            clear_band_m: 0.35,
        }
    }
}

impl FieldpilotParams {
    /// Checks every value.
    ///
    /// # Errors
    /// [`ConfigError`] naming the bad parameter.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (n, v) in [
            ("half_width_m", self.half_width_m),
            ("blend_m", self.blend_m),
            ("lookahead_s", self.lookahead_s),
            ("pass_back_share", self.pass_back_share),
            ("side_gain", self.side_gain),
            ("side_max_m", self.side_max_m),
            ("stall_time_s", self.stall_time_s),
            ("stall_progress_m", self.stall_progress_m),
            ("escape_time_s", self.escape_time_s),
            ("escape_push_m", self.escape_push_m),
            ("near_goal_m", self.near_goal_m),
            ("brake_accel_mps2", self.brake_accel_mps2),
            ("brake_gain_s", self.brake_gain_s),
            ("brake_max_share", self.brake_max_share),
            ("bound_share", self.bound_share),
            ("target_speed_max_mps", self.target_speed_max_mps),
            ("shaping_rate_mps", self.shaping_rate_mps),
            ("slow_mps", self.slow_mps),
            ("fast_mps", self.fast_mps),
            ("keep_clear_m", self.keep_clear_m),
            ("clear_band_m", self.clear_band_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ConfigError(format!("fieldpilot.{n} must be finite and >= 0 (got {v})")));
            }
        }
        if self.blend_m == 0.0 || self.clear_band_m == 0.0 {
            return Err(ConfigError("fieldpilot.blend_m and clear_band_m must be > 0 (the force would jump)".into()));
        }
        Ok(())
    }
}

/// How much of reading `r` lies in the corridor from `p` along the unit `ahead` for
/// `length_m`: 1 within `half_width_m` of the segment, fading to 0 at `blend_m` beyond.
/// A cylinder (finite surface radius) is judged by its circle, anything else by its
/// closest point.
pub fn blocking_weight(p: &Vec3, ahead: &Vec3, length_m: f64, r: &ProximityReading, fp: &FieldpilotParams) -> f64 {
    weight_of_circle(p, ahead, length_m, circle_of(p, r), fp)
}

/// [`blocking_weight`] for an obstacle circle already found.
fn weight_of_circle(
    p: &Vec3,
    ahead: &Vec3,
    length_m: f64,
    (centre, radius): (Vec3, f64),
    fp: &FieldpilotParams,
) -> f64 {
    let rel = Vec3::new(centre.x - p.x, centre.y - p.y, 0.0);
    let s = rel.dot(ahead).clamp(0.0, length_m.max(0.0));
    let clearance = (rel - ahead * s).norm() - radius;
    ((fp.half_width_m + fp.blend_m - clearance) / fp.blend_m).clamp(0.0, 1.0)
}

/// The obstacle's circle in the horizontal plane: centre and radius (radius 0 and the
/// closest point for a flat or unknown surface, or when the vehicle is inside).
fn circle_of(p: &Vec3, r: &ProximityReading) -> (Vec3, f64) {
    let o = r.closest_point_m;
    let e = Vec3::new(p.x - o.x, p.y - o.y, 0.0);
    let n = e.norm();
    if r.surface_radius_m.is_finite() && n > 0.0 {
        (o - e * (r.surface_radius_m / n), r.surface_radius_m)
    } else {
        (o, 0.0)
    }
}

/// A blocking episode ends after this long without an obstacle in the corridor (s); the
/// next one chooses its side afresh.
const SIDE_MEMORY_S: f64 = 1.0;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Escape {
    /// +1: along +T(h), −1: along −T(h) (T of the moment the escape started, kept fixed).
    direction: Vec3,
    start_s: f64,
}

/// fieldpilot's shaping of one vehicle's APF force, with its memory (the chosen side,
/// progress, the escape in force).
#[derive(Debug, Clone, PartialEq)]
pub struct Shaper {
    params: FieldpilotParams,
    time_s: f64,
    /// +1 or −1: the side (along T(h)) blocking obstacles are passed on.
    side: f64,
    best_distance_m: f64,
    best_time_s: f64,
    escape: Option<Escape>,
    /// The side of the last escape (the next one in a row goes the other way).
    last_escape_side: f64,
    escapes_in_a_row: u32,
    /// When an obstacle last blocked the way (s).
    last_blocked_s: f64,
    /// The shaping's change to Eq. (23)'s force, as applied (slew-limited).
    extra: Vec3,
    /// Escapes started since the reset (for status and the tables).
    pub escapes: u32,
    /// The vehicle has been within `near_goal_m` of this target (no more escapes for it).
    arrived: bool,
}

/// What the shaping decided on one step (for status messages and plots).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapeInfo {
    /// Obstacles with a blocking weight above 0.
    pub blocking: usize,
    /// An escape is in force.
    pub escaping: bool,
}

/// The horizontal unit vector from `p` towards a reading's closest point (`None` when they
/// coincide: the vehicle is on the surface).
fn towards(p: &Vec3, r: &ProximityReading) -> Option<Vec3> {
    let toward = Vec3::new(r.closest_point_m.x - p.x, r.closest_point_m.y - p.y, 0.0);
    let n = toward.norm();
    (n > 0.0).then(|| toward / n)
}

/// Rule 5: for every obstacle the vehicle closes on faster than it could stop before
/// `keep_clear_m` (v² = 2 a d at `brake_accel_mps2`), a push of the target away from it,
/// `brake_gain_s` per m/s of excess; at most `max_m` in all. Zero when the rule is off.
fn brake(p: &Vec3, v: &Vec3, obstacles: &[ProximityReading], fp: &FieldpilotParams, max_m: f64) -> Vec3 {
    let mut out = Vec3::zeros();
    if fp.brake_accel_mps2 <= 0.0 {
        return out;
    }
    for r in obstacles {
        let Some(u) = towards(p, r) else { continue };
        let closing = v.dot(&u);
        let room = (r.horizontal_distance_m - fp.keep_clear_m).max(0.0);
        let stoppable = (2.0 * fp.brake_accel_mps2 * room).sqrt();
        if closing > stoppable {
            out -= u * (fp.brake_gain_s * (closing - stoppable));
        }
    }
    bounded(out, max_m)
}

/// `x` shortened to at most `max` long (`max` = 0: unbounded).
fn bounded(x: Vec3, max: f64) -> Vec3 {
    let n = x.norm();
    if max > 0.0 && n > max { x * (max / n) } else { x }
}

impl Shaper {
    /// A shaper with fresh memory.
    pub fn new(params: FieldpilotParams) -> Self {
        Self {
            params,
            time_s: 0.0,
            side: 1.0,
            best_distance_m: f64::INFINITY,
            best_time_s: 0.0,
            escape: None,
            last_escape_side: -1.0,
            escapes_in_a_row: 0,
            extra: Vec3::zeros(),
            last_blocked_s: f64::NEG_INFINITY,
            escapes: 0,
            arrived: false,
        }
    }

    /// Forgets everything (a new flight or a new target).
    pub fn reset(&mut self) {
        *self = Self::new(self.params);
    }

    /// The force that pushes the target (replaces Eq. 23's sum), after a step of `dt`.
    pub fn force(
        &mut self,
        p: &Vec3,
        v: &Vec3,
        e_d: &Vec3,
        obstacles: &[ProximityReading],
        a: &impl Repulsion,
        dt: f64,
    ) -> (Vec3, Vec3, ShapeInfo) {
        let fp = self.params;
        self.time_s += dt;
        let (h, t) = radial_tangential(e_d);
        let ahead = -h;
        let goal_m = e_d.xy().norm();
        let speed = v.xy().norm();
        let heading = if speed > 1e-6 { Vec3::new(v.x / speed, v.y / speed, 0.0) } else { ahead };
        let mut f = Vec3::zeros();
        let mut raw = Vec3::zeros();
        // v_tar of Eq. (22) for the shaped force: each F_i's analytic rate (the Hessian,
        // [`Repulsion::rate_of`]) with the same part dropped as from F_i. The rules'
        // own decisions (the side, the escape, the caps) are not motion of the obstacles.
        let mut rate = Vec3::zeros();
        let mut side_evidence = 0.0;
        let mut side_push = 0.0;
        let mut blocking = 0;
        // Push-back of the obstacles beside the way (capped below).
        let mut pass_back = 0.0;
        // Repulsion on either side of the way (for the escape's freer side).
        let mut lateral = 0.0;
        // Rule 6: each F_i at most this long, its rate scaled alike.
        let bound = fp.bound_share * a.clip_m();
        for r in obstacles {
            let fi = a.force_of(p, r);
            if fi == Vec3::zeros() {
                continue;
            }
            let n = fi.norm();
            let scale = if bound > 0.0 && n > bound { bound / n } else { 1.0 };
            let fi = fi * scale;
            lateral += fi.dot(&t);
            raw += fi;
            let circle = circle_of(p, r);
            let b = if fp.corridor || fp.side_gain > 0.0 {
                let to_goal = weight_of_circle(p, &ahead, goal_m, circle, &fp);
                let moving = weight_of_circle(p, &heading, speed * fp.lookahead_s, circle, &fp);
                to_goal.max(moving)
            } else {
                0.0
            };
            let back = fi.dot(&h).max(0.0);
            let ri = a.rate_of(p, v, r) * scale;
            if fp.corridor {
                f += fi - h * (back * (1.0 - b));
                pass_back += back * (1.0 - b);
                rate += if back > 0.0 { ri - h * (ri.dot(&h) * (1.0 - b)) } else { ri };
            } else {
                f += fi;
                rate += ri;
            }
            if b > 0.0 {
                blocking += 1;
                let offset = (circle.0 - p).dot(&t);
                side_evidence -= b * fi.norm() * offset.signum() * offset.abs().min(1.0);
                side_push += b * fi.norm();
            }
        }
        f += h * pass_back.min(fp.pass_back_share * a.clip_m());
        if fp.side_gain > 0.0 && side_push > 0.0 {
            // The side is chosen when something first blocks the way and kept while the way
            // stays blocked (a side chosen anew at every step dithers between two
            // obstacles); with no clear evidence it stays as it was.
            if self.time_s - self.last_blocked_s > SIDE_MEMORY_S && side_evidence.abs() > 0.05 {
                self.side = side_evidence.signum();
            }
            self.last_blocked_s = self.time_s;
            f += t * (self.side * (fp.side_gain * side_push).min(fp.side_max_m));
        }
        let stalled_s = self.progress(goal_m);
        self.arrived |= goal_m <= fp.near_goal_m;
        if let Some(esc) = self.escape {
            let age = self.time_s - esc.start_s;
            if age >= fp.escape_time_s {
                self.escape = None;
                self.best_distance_m = goal_m;
                self.best_time_s = self.time_s;
            } else {
                let ramp = 0.5;
                let k = (age / ramp).min(1.0).min((fp.escape_time_s - age) / ramp).max(0.0);
                f += esc.direction * (fp.escape_push_m * k);
            }
        } else if fp.stall_time_s > 0.0 && stalled_s >= fp.stall_time_s && !self.arrived {
            // To the side with less repulsion (`lateral` > 0: obstacles push towards +T, they
            // are on the −T side); the other way if the last escape did not help.
            let freer = if lateral >= 0.0 { 1.0 } else { -1.0 };
            let side = if self.escapes_in_a_row > 0 { -self.last_escape_side } else { freer };
            self.escape = Some(Escape { direction: t * side, start_s: self.time_s });
            self.last_escape_side = side;
            self.escapes_in_a_row += 1;
            self.escapes += 1;
        }
        // Safety: the shaping never pushes the target towards an obstacle closer than
        // `keep_clear_m` + `clear_band_m`; the part of it that does fades to nothing at
        // `keep_clear_m` (the paper's own repulsion is left as it is).
        let wanted = f - raw;
        let mut extra = wanted;
        for r in obstacles {
            let d = r.horizontal_distance_m;
            if d >= fp.keep_clear_m + fp.clear_band_m {
                continue;
            }
            let Some(u) = towards(p, r) else { continue };
            let push = wanted.dot(&u);
            if push > 0.0 {
                let keep = ((d - fp.keep_clear_m) / fp.clear_band_m).clamp(0.0, 1.0);
                extra -= u * (push * (1.0 - keep));
            }
        }
        // Fast, the vehicle is left to the paper's force (whose push-back slows it down in
        // clutter): the rules exist to get a slow or stalled vehicle going.
        if fp.fast_mps > fp.slow_mps {
            extra *= ((fp.fast_mps - speed) / (fp.fast_mps - fp.slow_mps)).clamp(0.0, 1.0);
        }
        let step = extra - self.extra;
        let max_step = fp.shaping_rate_mps * dt;
        self.extra += if step.norm() > max_step { step * (max_step / step.norm()) } else { step };
        let brake = brake(p, v, obstacles, &fp, fp.brake_max_share * a.clip_m());
        (
            raw + self.extra + brake,
            bounded(rate, fp.target_speed_max_mps),
            ShapeInfo { blocking, escaping: self.escape.is_some() },
        )
    }

    /// Tracks the best distance to the target; returns the time without progress.
    fn progress(&mut self, goal_m: f64) -> f64 {
        if goal_m < self.best_distance_m - self.params.stall_progress_m || !self.best_distance_m.is_finite() {
            self.best_distance_m = goal_m;
            self.best_time_s = self.time_s;
            if self.escape.is_none() {
                self.escapes_in_a_row = 0;
            }
        }
        self.time_s - self.best_time_s
    }
}

#[cfg(test)]
mod tests {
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
    fn unbounded() -> FieldpilotParams {
        FieldpilotParams { bound_share: 0.0, target_speed_max_mps: 0.0, ..Default::default() }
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
        let fp = FieldpilotParams { stall_time_s: 0.0, ..Default::default() };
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
        let only_rule1 = FieldpilotParams { side_gain: 0.0, stall_time_s: 0.0, ..unbounded() };
        let f = settled(&mut Shaper::new(only_rule1), &p, &e_d(&p), &obs, &a);
        assert!((f.dot(&h) - paper.dot(&h)).abs() < 1e-9, "{} vs {}", f.dot(&h), paper.dot(&h));
        // With rule 6 each cylinder pushes back with its F_i shortened to d_c: the sum of the
        // two bounded pushes' parts along h, no more (here below d_c: 0.22 m from both
        // surfaces the vehicle is no longer held off this gap, only slowed).
        let bounded = FieldpilotParams { side_gain: 0.0, stall_time_s: 0.0, ..Default::default() };
        let f = settled(&mut Shaper::new(bounded), &p, &e_d(&p), &obs, &a);
        let expect: f64 = obs.iter().map(|r| a.force_of(&p, r).normalize().dot(&h) * a.clip_m).sum();
        assert!(paper.dot(&h) > 2.0 * a.clip_m && (f.dot(&h) - expect).abs() < 1e-9, "{} vs {expect}", f.dot(&h));
        assert!(f.y.abs() < 1e-9, "still centred ({})", f.y);
    }

    #[test]
    fn rule2_a_cylinder_dead_ahead_is_passed_on_a_chosen_side_with_a_bounded_push() {
        let a = ApfParams::default();
        // Rule 2 alone: no escape (rule 3) while the force settles.
        let fp = FieldpilotParams { stall_time_s: 0.0, ..Default::default() };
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
        let fp = FieldpilotParams::default();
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
        assert!(FieldpilotParams { blend_m: 0.0, ..fp }.validate().is_err());
        assert!(FieldpilotParams { stall_time_s: f64::NAN, ..fp }.validate().is_err());
    }

    #[test]
    fn rule5_closing_faster_than_the_envelope_pushes_the_target_back_and_nothing_else_does() {
        let fp = FieldpilotParams::default();
        let w = world(&[(1.0, 0.0, 0.3)]);
        let p = Vec3::new(0.0, 0.0, 1.0);
        let obs = sense(&w, &p);
        // 0.7 m from the surface: the envelope is √(2 · 0.25 · (0.7 − 0.15)) ≈ 0.524 m/s.
        let envelope = (2.0 * fp.brake_accel_mps2 * (0.7 - fp.keep_clear_m)).sqrt();
        let towards = brake(&p, &Vec3::new(0.7, 0.0, 0.0), &obs, &fp, 0.5);
        assert!((towards - Vec3::new(-fp.brake_gain_s * (0.7 - envelope), 0.0, 0.0)).norm() < 1e-12, "{towards:?}");
        // Slower than the envelope, moving away or past: nothing.
        assert_eq!(brake(&p, &Vec3::new(0.5, 0.0, 0.0), &obs, &fp, 0.5), Vec3::zeros());
        assert_eq!(brake(&p, &Vec3::new(-2.0, 0.0, 0.0), &obs, &fp, 0.5), Vec3::zeros());
        assert_eq!(brake(&p, &Vec3::new(0.0, 2.0, 0.0), &obs, &fp, 0.5), Vec3::zeros());
        // At most d_c, and off when the rule is.
        assert!((brake(&p, &Vec3::new(3.0, 0.0, 0.0), &obs, &fp, 0.5).norm() - 0.5).abs() < 1e-12);
        let off = FieldpilotParams { brake_accel_mps2: 0.0, ..fp };
        assert_eq!(brake(&p, &Vec3::new(3.0, 0.0, 0.0), &obs, &off, 0.5), Vec3::zeros());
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
        let fp = FieldpilotParams { stall_time_s: 0.0, side_gain: 0.0, brake_accel_mps2: 0.0, ..Default::default() };
        let w = world(&[(0.0, 1.12, 1.0)]);
        // 0.12 m from the surface, moving towards it at 1 m/s; the target far along +x.
        let p = Vec3::new(0.0, 0.0, 2.5);
        let v = Vec3::new(0.0, 1.0, 0.0);
        let obs = sense(&w, &p);
        let paper = repulsive_force(&p, &obs, &a);
        assert!(paper.norm() > 20.0 * a.clip_m, "Eq. (23) at 0.12 m: {}", paper.norm());
        let (f, v_tar, _) = Shaper::new(fp).force(&p, &v, &e_d(&p), &obs, &a, 0.02);
        let (f0, v_tar0, _) = Shaper::new(FieldpilotParams { bound_share: 0.0, target_speed_max_mps: 0.0, ..fp })
            .force(&p, &v, &e_d(&p), &obs, &a, 0.02);
        assert!((f.norm() - fp.bound_share * a.clip_m).abs() < 1e-12, "|F| = {}", f.norm());
        assert!((f.normalize() - f0.normalize()).norm() < 1e-12, "the direction is kept");
        assert!(
            v_tar0.norm() > 10.0 && (v_tar.norm() - fp.target_speed_max_mps).abs() < 1e-12,
            "{v_tar0:?} -> {v_tar:?}"
        );
        // The brake comes on top of the bound: closing at 1 m/s it backs the vehicle away.
        let braking = FieldpilotParams { brake_accel_mps2: 0.25, ..fp };
        let (fb, _, _) = Shaper::new(braking).force(&p, &v, &e_d(&p), &obs, &a, 0.02);
        assert!(fb.y < -fp.bound_share * a.clip_m, "brake beyond the bound: {fb:?}");
        // 1.5 m off the surface the force is far below d_c: the bound changes nothing.
        let far = Vec3::new(0.0, -1.38, 2.5);
        let obs = sense(&w, &far);
        let (f, r, _) = Shaper::new(fp).force(&far, &v, &e_d(&far), &obs, &a, 0.02);
        let (f0, r0, _) = Shaper::new(FieldpilotParams { bound_share: 0.0, target_speed_max_mps: 0.0, ..fp }).force(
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
        let fp = FieldpilotParams::default();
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
        let escaped =
            (0..steps).any(|_| s.force(&out, &Vec3::zeros(), &e_d(&out), &sense(&w, &out), &a, 0.02).2.escaping);
        assert!(escaped);
    }
}
