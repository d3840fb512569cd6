//! The force shaping of fieldpilot's method, beyond the paper (issue #15): the paper's APF
//! layer (Eq. 21–25, [`crate::control::apf`], which knows nothing of it) with its force
//! reshaped so that the vehicle does not stall in front of a gap it fits through; the
//! avoidance layer ([`crate::control::avoidance`]) puts the two together. Local and reactive: it uses only the readings within the sensing range, the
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
//! 4. **Safety and smoothness** — see [`ShapingParams::keep_clear_m`] and the rates.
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

use crate::control::apf::{self, ApfParams};
use crate::error::ConfigError;
use crate::math::Vec3;
use crate::math::radial_tangential;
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

impl Repulsion for ApfParams {
    fn force_of(&self, p: &Vec3, r: &ProximityReading) -> Vec3 {
        apf::repulsive_force_of(p, r, self)
    }

    fn rate_of(&self, p: &Vec3, v: &Vec3, r: &ProximityReading) -> Vec3 {
        apf::repulsive_force_rate_of(p, v, r, self)
    }

    fn clip_m(&self) -> f64 {
        self.clip_m
    }
}

/// Parameters of fieldpilot's force shaping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapingParams {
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
    /// Rule 7 (issue #29, item 4; 0 = off, the default for now): where the lane to the target
    /// is free, the radial error Eq. (21) clips at up to this (m) instead of d_c, so the
    /// cascade flies faster (0.58 m/s at d_c = 0.5 m, 1.07 m/s at 1 m: `natural_velocity`).
    /// It grows from d_c with the lane free for 0.5 m to all of it free for 1.5 m, never
    /// past the target, not while escaping; rule 5 still brakes on what comes into range.
    pub cruise_clip_m: f64,
    /// Rule 8 (issue #29, item 3): an estimate that arrives late (the trial's estimator's
    /// delay, the bridge's `FP_EST_DELAY`) is flown forward to now through the vehicle's model
    /// with the commands sent since (`control::predict`); with no delay it does nothing.
    pub predict: bool,
    /// Rule 9 (issue #29, item 3): the time constant (s) of the disturbance observer that
    /// takes what the vehicle's model does not explain of the estimate's velocity (wind's drag,
    /// a payload) as an acceleration, and the cascade's force leans against it
    /// (`control::predict`); 0 = off.
    pub observe_s: f64,
}

impl Default for ShapingParams {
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
            cruise_clip_m: 0.0,
            predict: true,
            observe_s: 1.0,
        }
    }
}

impl ShapingParams {
    /// Checks every value.
    ///
    /// # Errors
    /// [`ConfigError`] naming the bad parameter.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (n, v) in [
            ("cruise_clip_m", self.cruise_clip_m),
            ("observe_s", self.observe_s),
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
pub fn blocking_weight(p: &Vec3, ahead: &Vec3, length_m: f64, r: &ProximityReading, fp: &ShapingParams) -> f64 {
    weight_of_circle(p, ahead, length_m, circle_of(p, r), fp)
}

/// [`blocking_weight`] for an obstacle circle already found.
fn weight_of_circle(p: &Vec3, ahead: &Vec3, length_m: f64, (centre, radius): (Vec3, f64), fp: &ShapingParams) -> f64 {
    let rel = Vec3::new(centre.x - p.x, centre.y - p.y, 0.0);
    let s = rel.dot(ahead).clamp(0.0, length_m.max(0.0));
    let clearance = (rel - ahead * s).norm() - radius;
    ((fp.half_width_m + fp.blend_m - clearance) / fp.blend_m).clamp(0.0, 1.0)
}

/// The obstacle's circle in the horizontal plane: centre and radius (radius 0 and the
/// closest point for a flat or unknown surface, or when the vehicle is inside).
/// Rule 7: how much further than d_c (`clip_m`) the radial error may reach (m): with the lane
/// of the corridor's half-width to the target free for `free` metres ahead, the clip grows
/// from d_c (free ≤ 0.75 m) to `cruise_clip_m` (free for the whole 2 m sensing range), never
/// past the remaining distance to the target, and not at all while another vehicle is sensed;
/// a flat or unknown surface ahead (closer to the target than the vehicle's side) ends the
/// lane at its distance.
fn rule7_cruise(p: &Vec3, way: &Way, obstacles: &[ProximityReading], fp: &ShapingParams, clip_m: f64) -> f64 {
    let (near, far): (f64, f64) = (0.75, 2.0);
    let mut free = far;
    for r in obstacles {
        if matches!(r.id, crate::sensors::ObstacleId::Vehicle(_)) {
            // Another vehicle moves: a free lane now says nothing of its closing speed.
            return 0.0;
        }
        if !r.surface_radius_m.is_finite() {
            // A flat or unknown surface (a wall, a box, a scan cluster): its closest point does
            // not say where it crosses the lane; ahead of the vehicle, it ends the lane there.
            let d = Vec3::new(r.closest_point_m.x - p.x, r.closest_point_m.y - p.y, 0.0);
            if d.dot(&way.ahead) > 0.0 {
                free = free.min(r.horizontal_distance_m);
            }
            continue;
        }
        let (c, radius) = circle_of(p, r);
        let d = Vec3::new(c.x - p.x, c.y - p.y, 0.0);
        let along = d.dot(&way.ahead);
        let lateral = (d - way.ahead * along).norm();
        if along > 0.0 && lateral < radius + fp.half_width_m {
            let reach = radius + fp.half_width_m;
            free = free.min((along - (reach * reach - lateral * lateral).max(0.0).sqrt()).max(0.0));
        }
    }
    let share = ((free - near) / (far - near)).clamp(0.0, 1.0);
    ((fp.cruise_clip_m - clip_m) * share).min((way.goal_m - clip_m).max(0.0))
}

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
    params: ShapingParams,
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
fn rule5_brake(p: &Vec3, v: &Vec3, obstacles: &[ProximityReading], fp: &ShapingParams, max_m: f64) -> Vec3 {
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

/// The way to the target at one step: Eq. (17)'s frame of the error (h away from the target,
/// T(h) across), the distance, and where the velocity points.
#[derive(Debug, Clone, Copy)]
struct Way {
    h: Vec3,
    t: Vec3,
    /// −h: towards the target.
    ahead: Vec3,
    /// Horizontal distance to the target (m).
    goal_m: f64,
    /// Horizontal speed (m/s) and its direction (`ahead` when still).
    speed: f64,
    heading: Vec3,
}

impl Way {
    fn new(v: &Vec3, e_d: &Vec3) -> Self {
        let (h, t) = radial_tangential(e_d);
        let ahead = -h;
        let speed = v.xy().norm();
        let heading = if speed > 1e-6 { Vec3::new(v.x / speed, v.y / speed, 0.0) } else { ahead };
        Self { h, t, ahead, goal_m: e_d.xy().norm(), speed, heading }
    }
}

/// What the obstacles add up to on one step ([`Shaper::obstacle_sums`]).
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    /// The shaped sum, before the capped pass-back, the side and the escape.
    f: Vec3,
    /// The bounded Eq. (23) sum, unshaped.
    raw: Vec3,
    /// v_tar of Eq. (22) for the shaped force: each F_i's analytic rate (the Hessian,
    /// [`Repulsion::rate_of`]) with the same part dropped as from F_i. The rules' own
    /// decisions (the side, the escape, the caps) are not motion of the obstacles.
    rate: Vec3,
    side_evidence: f64,
    side_push: f64,
    blocking: usize,
    /// Push-back of the obstacles beside the way (capped by the caller).
    pass_back: f64,
    /// Repulsion on either side of the way (for the escape's freer side).
    lateral: f64,
}

impl Shaper {
    /// A shaper with fresh memory.
    pub fn new(params: ShapingParams) -> Self {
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

    /// The force that pushes the target (replaces Eq. 23's sum), after a step of `dt`, with
    /// its rate (the target velocity of Eq. 22) and what the rules decided. The rules in
    /// order: each obstacle's bounded push (6) weighed by the corridor (1), the side (2), the
    /// escape (3), the safety fade (4), the slew, the brake (5).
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
        let way = Way::new(v, e_d);
        let sums = self.obstacle_sums(p, v, &way, obstacles, a);
        let mut f = sums.f;
        f += way.h * sums.pass_back.min(fp.pass_back_share * a.clip_m());
        if let Some(push) = self.rule2_side(&way, &sums) {
            f += push;
        }
        if let Some(push) = self.rule3_escape(&way, sums.lateral) {
            f += push;
        }
        if fp.cruise_clip_m > a.clip_m() && self.escape.is_none() {
            f -= way.h * rule7_cruise(p, &way, obstacles, &fp, a.clip_m());
        }
        let extra = self.rule4_keep_clear(p, f - sums.raw, obstacles, way.speed);
        self.slew(extra, dt);
        let brake = rule5_brake(p, v, obstacles, &fp, fp.brake_max_share * a.clip_m());
        (
            sums.raw + self.extra + brake,
            bounded(sums.rate, fp.target_speed_max_mps),
            ShapeInfo { blocking: sums.blocking, escaping: self.escape.is_some() },
        )
    }

    /// Rules 6 and 1, obstacle by obstacle: each F_i bounded (its rate scaled alike), its
    /// push-back weighed by how much it blocks the way (to the target, or where the velocity
    /// goes), and the evidence the side and the escape decide on.
    fn obstacle_sums(&self, p: &Vec3, v: &Vec3, way: &Way, obstacles: &[ProximityReading], a: &impl Repulsion) -> Sums {
        let fp = &self.params;
        let (h, t) = (way.h, way.t);
        let mut s = Sums::default();
        let bound = fp.bound_share * a.clip_m();
        for r in obstacles {
            let fi = a.force_of(p, r);
            if fi == Vec3::zeros() {
                continue;
            }
            let n = fi.norm();
            let scale = if bound > 0.0 && n > bound { bound / n } else { 1.0 };
            let fi = fi * scale;
            s.lateral += fi.dot(&t);
            s.raw += fi;
            let circle = circle_of(p, r);
            let b = if fp.corridor || fp.side_gain > 0.0 {
                let to_goal = weight_of_circle(p, &way.ahead, way.goal_m, circle, fp);
                let moving = weight_of_circle(p, &way.heading, way.speed * fp.lookahead_s, circle, fp);
                to_goal.max(moving)
            } else {
                0.0
            };
            let back = fi.dot(&h).max(0.0);
            let ri = a.rate_of(p, v, r) * scale;
            if fp.corridor {
                s.f += fi - h * (back * (1.0 - b));
                s.pass_back += back * (1.0 - b);
                s.rate += if back > 0.0 { ri - h * (ri.dot(&h) * (1.0 - b)) } else { ri };
            } else {
                s.f += fi;
                s.rate += ri;
            }
            if b > 0.0 {
                s.blocking += 1;
                let offset = (circle.0 - p).dot(&t);
                s.side_evidence -= b * fi.norm() * offset.signum() * offset.abs().min(1.0);
                s.side_push += b * fi.norm();
            }
        }
        s
    }

    /// Rule 2: the sideways push of the obstacles blocking the way, all to one side. The side
    /// is chosen when something first blocks the way and kept while the way stays blocked (a
    /// side chosen anew at every step dithers between two obstacles); with no clear evidence
    /// it stays as it was.
    fn rule2_side(&mut self, way: &Way, sums: &Sums) -> Option<Vec3> {
        let fp = &self.params;
        if !(fp.side_gain > 0.0 && sums.side_push > 0.0) {
            return None;
        }
        if self.time_s - self.last_blocked_s > SIDE_MEMORY_S && sums.side_evidence.abs() > 0.05 {
            self.side = sums.side_evidence.signum();
        }
        self.last_blocked_s = self.time_s;
        Some(way.t * (self.side * (fp.side_gain * sums.side_push).min(fp.side_max_m)))
    }

    /// Rule 3: the escape in force (ramped in and out), or a new one after `stall_time_s`
    /// without progress — never once the vehicle has been near its target.
    fn rule3_escape(&mut self, way: &Way, lateral: f64) -> Option<Vec3> {
        let fp = self.params;
        let stalled_s = self.progress(way.goal_m);
        self.arrived |= way.goal_m <= fp.near_goal_m;
        if let Some(esc) = self.escape {
            let age = self.time_s - esc.start_s;
            if age >= fp.escape_time_s {
                self.escape = None;
                self.best_distance_m = way.goal_m;
                self.best_time_s = self.time_s;
                return None;
            }
            let ramp = 0.5;
            let k = (age / ramp).min(1.0).min((fp.escape_time_s - age) / ramp).max(0.0);
            return Some(esc.direction * (fp.escape_push_m * k));
        }
        if fp.stall_time_s > 0.0 && stalled_s >= fp.stall_time_s && !self.arrived {
            // To the side with less repulsion (`lateral` > 0: obstacles push towards +T, they
            // are on the −T side); the other way if the last escape did not help.
            let freer = if lateral >= 0.0 { 1.0 } else { -1.0 };
            let side = if self.escapes_in_a_row > 0 { -self.last_escape_side } else { freer };
            self.escape = Some(Escape { direction: way.t * side, start_s: self.time_s });
            self.last_escape_side = side;
            self.escapes_in_a_row += 1;
            self.escapes += 1;
        }
        None
    }

    /// Rule 4: the shaping's change `wanted` never pushes the target towards an obstacle
    /// closer than `keep_clear_m` + `clear_band_m`; the part that does fades to nothing at
    /// `keep_clear_m` (the paper's own repulsion is left as it is). Fast, the vehicle is left
    /// to the paper's force (whose push-back slows it in clutter): the rules exist to get a
    /// slow or stalled vehicle going.
    fn rule4_keep_clear(&self, p: &Vec3, wanted: Vec3, obstacles: &[ProximityReading], speed: f64) -> Vec3 {
        let fp = &self.params;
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
        if fp.fast_mps > fp.slow_mps {
            extra *= ((fp.fast_mps - speed) / (fp.fast_mps - fp.slow_mps)).clamp(0.0, 1.0);
        }
        extra
    }

    /// The applied change follows the wanted one at most `shaping_rate_mps` fast.
    fn slew(&mut self, extra: Vec3, dt: f64) {
        let step = extra - self.extra;
        let max_step = self.params.shaping_rate_mps * dt;
        self.extra += if step.norm() > max_step { step * (max_step / step.norm()) } else { step };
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
mod tests;
