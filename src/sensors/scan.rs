//! A lidar-like horizontal scan in the shape of MAVLink's OBSTACLE_DISTANCE (msg 330).
//!
//! - Element j covers the 5° sector centred `angle_offset + j·increment` degrees clockwise
//!   from the vehicle's heading, seen from above (body FRD at zero tilt, the frame the
//!   sim will send, `MAV_FRAME_BODY_FRD`). The scan plane is horizontal at the vehicle's
//!   height: a gimbal-levelled 2-D lidar, or a body-fixed one at small tilt.
//! - Each element is the closest return inside its sector (the minimum over the sector,
//!   as PX4 and ArduPilot bin a dense scan), truncated to whole centimetres so it is never
//!   farther than the truth.
//! - `max_distance + 1` means nothing within range; `UINT16_MAX` means unknown (dropout,
//!   or an element beyond `sectors`). Returns closer than `min_distance` read as
//!   `min_distance`.

use super::proximity::Vehicle2d;
use crate::error::ConfigError;
use crate::math::{Vec3, surely_beyond, wrap_pi};
use crate::rng::{ComponentRng, bernoulli, standard_normal};
use crate::world::World;
use crate::world::shape::{P2, sector_min};

/// OBSTACLE_DISTANCE's "unknown / not used" value.
pub const OBSTACLE_DISTANCE_UNKNOWN: u16 = u16::MAX;

/// Scanner settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanConfig {
    /// Number of sectors used (≤ 72).
    pub sectors: usize,
    /// Sector width (deg), OBSTACLE_DISTANCE `increment`.
    pub increment_deg: f64,
    /// Angle of element 0 clockwise from the heading (deg), `angle_offset`.
    pub angle_offset_deg: f64,
    /// Closest measurable range (m), `min_distance`.
    pub min_distance_m: f64,
    /// Farthest measurable range (m), `max_distance`; default the paper's d = 2 m.
    pub max_distance_m: f64,
    /// Standard deviation of Gaussian range noise (m); 0 = exact.
    pub noise_std_m: f64,
    /// Probability that an element is lost (reported unknown); 0 = never.
    pub dropout_probability: f64,
}

impl Default for ScanConfig {
    /// 72 × 5°, 0–2 m, no noise, no dropout.
    fn default() -> Self {
        Self {
            sectors: 72,
            increment_deg: 5.0,
            angle_offset_deg: 0.0,
            min_distance_m: 0.0,
            max_distance_m: 2.0,
            noise_std_m: 0.0,
            dropout_probability: 0.0,
        }
    }
}

impl ScanConfig {
    /// Checks the settings.
    ///
    /// # Errors
    /// A message naming the bad field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let e = |m: &str| Err(ConfigError(m.into()));
        if self.sectors == 0 || self.sectors > 72 {
            return e("scan.sectors must be in 1..=72");
        }
        if !(self.increment_deg > 0.0 && self.increment_deg * self.sectors as f64 <= 360.0 + 1e-9) {
            return e("scan.increment_deg must be > 0 and sectors × increment ≤ 360");
        }
        if !self.angle_offset_deg.is_finite() {
            return e("scan.angle_offset_deg must be finite");
        }
        if !(self.min_distance_m >= 0.0 && self.max_distance_m > self.min_distance_m && self.max_distance_m < 655.0) {
            return e("scan distances must satisfy 0 <= min < max < 655 m");
        }
        if !(self.noise_std_m >= 0.0 && self.noise_std_m.is_finite()) {
            return e("scan.noise_std_m must be finite and >= 0");
        }
        if !(0.0..=1.0).contains(&self.dropout_probability) {
            return e("scan.dropout_probability must be in [0, 1]");
        }
        Ok(())
    }
}

/// One scan, field for field what OBSTACLE_DISTANCE carries.
#[derive(Debug, Clone, PartialEq)]
pub struct Scan {
    /// Ranges (cm); see the module docs for the special values.
    pub distances_cm: [u16; 72],
    /// Sector width (deg).
    pub increment_deg: f64,
    /// Angle of element 0 (deg, clockwise from the heading).
    pub angle_offset_deg: f64,
    /// `min_distance` (cm).
    pub min_distance_cm: u16,
    /// `max_distance` (cm).
    pub max_distance_cm: u16,
}

impl Scan {
    /// Decoded range of element j (m), or `None` for unknown / nothing in range.
    pub fn range_m(&self, j: usize) -> Option<f64> {
        let d = *self.distances_cm.get(j)?;
        if d == OBSTACLE_DISTANCE_UNKNOWN || d > self.max_distance_cm { None } else { Some(f64::from(d) / 100.0) }
    }
}

/// Range along the closest direction of a sector to a circle, or `None` when the sector
/// misses it. `delta` is the smallest angle between the sector and the centre direction.
fn sector_range(dist: f64, radius: f64, delta: f64) -> Option<f64> {
    if dist <= radius {
        return Some(0.0);
    }
    let s = dist * delta.sin();
    if delta >= std::f64::consts::FRAC_PI_2 || s >= radius {
        return None;
    }
    Some(dist * delta.cos() - (radius * radius - s * s).sqrt())
}

/// A sector's reading in cm from its nearest range `best` (m, ∞ when nothing is in it):
/// range noise when on and something is in range, max + 1 beyond range, then dropout.
fn encode_sector(mut best: f64, cfg: &ScanConfig, min_cm: u16, max_cm: u16, rng: &mut ComponentRng) -> u16 {
    if best.is_finite() && cfg.noise_std_m > 0.0 {
        best = (best + cfg.noise_std_m * standard_normal(rng)).max(0.0);
    }
    let mut slot = if best > cfg.max_distance_m {
        max_cm.saturating_add(1)
    } else {
        // The 1e-6 cm guard keeps exact centimetres (1.0 m = 100 cm) from flooring to 99.
        ((best.max(cfg.min_distance_m) * 100.0 + 1e-6).floor() as u16).clamp(min_cm, max_cm)
    };
    if cfg.dropout_probability > 0.0 && bernoulli(rng, cfg.dropout_probability) {
        slot = OBSTACLE_DISTANCE_UNKNOWN;
    }
    slot
}

/// One obstacle as the scan sees it.
struct Circle {
    dist: f64,
    bearing: f64,
    radius: f64,
    /// Unit vector to its centre.
    ux: f64,
    uy: f64,
    /// A sector whose centre direction has a cosine with `(ux, uy)` below this misses the
    /// circle for certain (−∞: no sector can be ruled out).
    cos_bound: f64,
}

impl Circle {
    fn new(dx: f64, dy: f64, radius: f64, half: f64) -> Self {
        let dist = dx.hypot(dy);
        let bearing = dy.atan2(dx);
        let (ux, uy) = if dist > 0.0 { (dx / dist, dy / dist) } else { (1.0, 0.0) };
        // A sector misses when its nearest edge is more than the circle's angular
        // half-width asin(r / d) off the centre direction (sector_range's `s >= radius`),
        // i.e. when the angle between the sector centre and the circle centre exceeds
        // half + asin(r/d). 1e-6 rad and 1e-12 of margin keep the bound conservative, so
        // the exact test below decides every case it could, bit for bit as before.
        let cos_bound = if dist > radius && dist.is_finite() {
            let theta = half + (radius / dist).asin() + 1e-6;
            if theta < std::f64::consts::PI { theta.cos() - 1e-12 } else { f64::NEG_INFINITY }
        } else {
            f64::NEG_INFINITY
        };
        Self { dist, bearing, radius, ux, uy, cos_bound }
    }

    #[inline]
    fn surely_misses(&self, cos_centre: f64, sin_centre: f64) -> bool {
        self.ux * cos_centre + self.uy * sin_centre < self.cos_bound
    }
}

/// Scans from `p` with heading `yaw_rad` (world, counter-clockwise from +x).
/// `rng` is drawn from only when noise or dropout is on.
///
/// # Panics
/// If `cfg` does not pass [`ScanConfig::validate`].
pub fn scan(
    world: &World,
    p: &Vec3,
    yaw_rad: f64,
    others: &[Vehicle2d],
    cfg: &ScanConfig,
    rng: &mut ComponentRng,
) -> Scan {
    if let Err(e) = cfg.validate() {
        panic!("{e}");
    }
    let floor = world.room.floor_m;
    let half = cfg.increment_deg.to_radians() * 0.5;
    // Every obstacle at this height: (distance to centre, centre bearing in world, radius)
    // for the exact range, and a cheap bound for skipping the sectors it surely misses.
    let mut circles: Vec<Circle> = Vec::with_capacity(world.cylinders.len() + others.len());
    // Without range noise, an obstacle whose nearest surface is surely beyond the maximum
    // range cannot change any sector: its ranges all encode as "nothing in range", and
    // noise is the one draw that depends on whether something is. Dropped before the
    // trigonometry (issue #16: the scan of a 15-cylinder world with a 2 m sensor computed
    // four libm calls for every cylinder).
    let cull = cfg.noise_std_m == 0.0;
    let beyond = |dx: f64, dy: f64, r: f64| cull && surely_beyond(dx, dy, cfg.max_distance_m + r);
    for c in &world.cylinders {
        let (dx, dy) = (c.x_m - p.x, c.y_m - p.y);
        if p.z >= floor && p.z <= floor + c.height_m && !beyond(dx, dy, c.radius_m) {
            circles.push(Circle::new(dx, dy, c.radius_m, half));
        }
    }
    for o in others {
        let (dx, dy) = (o.position_m.x - p.x, o.position_m.y - p.y);
        if !beyond(dx, dy, o.radius_m) {
            circles.push(Circle::new(dx, dy, o.radius_m, half));
        }
    }
    // Boxes and prisms at this height: their footprints, each with its bounding circle for
    // the same sector bound (issue #28).
    let polygons: Vec<(&[P2], Circle)> = world
        .shapes()
        .filter(|s| {
            let (lo, hi) = s.z_span(floor);
            p.z >= lo && p.z <= hi
        })
        .filter_map(|s| {
            let (c, r) = s.bounding_circle();
            let (dx, dy) = (c[0] - p.x, c[1] - p.y);
            (!beyond(dx, dy, r)).then(|| (s.footprint(), Circle::new(dx, dy, r, half)))
        })
        .collect();
    let (sh, ch) = half.sin_cos();
    let min_cm = (cfg.min_distance_m * 100.0 + 1e-6).floor() as u16;
    let max_cm = (cfg.max_distance_m * 100.0 + 1e-6).floor() as u16;
    let mut distances_cm = [OBSTACLE_DISTANCE_UNKNOWN; 72];
    // cos/sin of each sector's centre by angle addition from two sin_cos calls (error a few
    // 1e-16 per step, far inside the bound's 1e-12 margin).
    let a0 = yaw_rad - cfg.angle_offset_deg.to_radians();
    let (s0, c0) = a0.sin_cos();
    let (si, ci) = cfg.increment_deg.to_radians().sin_cos();
    let (mut cj, mut sj) = (1.0f64, 0.0f64); // cos/sin of j × increment
    for (j, slot) in distances_cm.iter_mut().enumerate().take(cfg.sectors) {
        // Clockwise from the heading in the sensor's convention = decreasing world angle.
        let centre = yaw_rad - (cfg.angle_offset_deg + j as f64 * cfg.increment_deg).to_radians();
        // centre = a0 − jθ: cos = c0 cj + s0 sj, sin = s0 cj − c0 sj.
        let (cc, sc) = (c0 * cj + s0 * sj, s0 * cj - c0 * sj);
        (cj, sj) = (cj * ci - sj * si, sj * ci + cj * si);
        let mut best = f64::INFINITY;
        for c in &circles {
            if c.surely_misses(cc, sc) {
                continue;
            }
            let delta = (wrap_pi(c.bearing - centre).abs() - half).max(0.0);
            if let Some(r) = sector_range(c.dist, c.radius, delta) {
                best = best.min(r);
            }
        }
        if !polygons.is_empty() {
            // The sector's edges: its centre turned by ∓ half.
            let lo = [cc * ch + sc * sh, sc * ch - cc * sh];
            let hi = [cc * ch - sc * sh, sc * ch + cc * sh];
            for (poly, bound) in &polygons {
                if bound.surely_misses(cc, sc) {
                    continue;
                }
                if let Some(r) = sector_min(poly, [p.x, p.y], lo, hi) {
                    best = best.min(r);
                }
            }
        }
        *slot = encode_sector(best, cfg, min_cm, max_cm, rng);
    }
    Scan {
        distances_cm,
        increment_deg: cfg.increment_deg,
        angle_offset_deg: cfg.angle_offset_deg,
        min_distance_cm: min_cm,
        max_distance_cm: max_cm,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::component_rng;
    use crate::world::Cylinder;

    fn one_cylinder(x: f64, y: f64, r: f64) -> World {
        World::new("t", vec![], vec![Cylinder { x_m: x, y_m: y, radius_m: r, height_m: 5.0 }])
    }

    #[test]
    fn obstacle_ahead_and_to_the_right_land_in_the_right_sectors() {
        let mut rng = component_rng(0, "scan");
        let cfg = ScanConfig::default();
        let p = Vec3::new(0.0, 0.0, 1.0);
        // Facing +x (yaw 0) with a cylinder 1.5 m ahead (surface at 1.0 m).
        let s = scan(&one_cylinder(1.5, 0.0, 0.5), &p, 0.0, &[], &cfg, &mut rng);
        assert_eq!(s.distances_cm[0], 100);
        assert_eq!(s.distances_cm[36], 201, "behind: nothing in range = max + 1");
        // Facing +y (yaw 90°): the same cylinder is to the right, 90° clockwise = element 18.
        let s = scan(&one_cylinder(1.5, 0.0, 0.5), &p, std::f64::consts::FRAC_PI_2, &[], &cfg, &mut rng);
        assert_eq!(s.distances_cm[18], 100);
        assert_eq!(s.distances_cm[0], 201);
        // It subtends asin(0.5/1.5) = 19.5°: elements 14..=22 see it, 13 and 23 do not.
        for j in 14..=22 {
            assert!(s.distances_cm[j] <= 200, "element {j}");
        }
        assert_eq!(s.distances_cm[12], 201);
        assert_eq!(s.distances_cm[24], 201);
        assert_eq!(s.range_m(18), Some(1.0));
        assert_eq!(s.range_m(0), None);
    }

    #[test]
    fn sector_minimum_matches_ray_geometry() {
        let mut rng = component_rng(0, "scan");
        // Cylinder centre at bearing 10° (between sectors 357.5°..2.5° and 2.5°..7.5° ...).
        let d: f64 = 1.2;
        let a = (-10f64).to_radians(); // 10° clockwise from +x
        let w = one_cylinder(d * a.cos(), d * a.sin(), 0.3);
        let s = scan(&w, &Vec3::new(0.0, 0.0, 1.0), 0.0, &[], &ScanConfig::default(), &mut rng);
        // Element 2 (7.5°..12.5°) contains the centre direction: closest point 0.9 m.
        assert_eq!(s.distances_cm[2], 90);
        // Element 1 (2.5°..7.5°): nearest edge 7.5°, 2.5° off the centre.
        let delta = 2.5f64.to_radians();
        let expect = d * delta.cos() - (0.09 - (d * delta.sin()).powi(2)).sqrt();
        assert_eq!(s.distances_cm[1], (expect * 100.0 + 1e-6).floor() as u16);
    }

    #[test]
    fn other_vehicles_are_seen_and_unused_slots_are_unknown() {
        let mut rng = component_rng(0, "scan");
        let cfg = ScanConfig { sectors: 36, increment_deg: 10.0, ..ScanConfig::default() };
        let others = [Vehicle2d { index: 1, position_m: Vec3::new(0.0, -1.0, 2.0), radius_m: 0.06 }];
        let s = scan(&World::new("t", vec![], vec![]), &Vec3::new(0.0, 0.0, 1.0), 0.0, &others, &cfg, &mut rng);
        assert_eq!(s.distances_cm[9], 94, "right of a +x heading is -y");
        assert!(s.distances_cm[36..].iter().all(|&d| d == OBSTACLE_DISTANCE_UNKNOWN));
    }

    #[test]
    fn noise_and_dropout_are_seeded() {
        let w = one_cylinder(1.5, 0.0, 0.5);
        let cfg = ScanConfig { noise_std_m: 0.02, dropout_probability: 0.3, ..ScanConfig::default() };
        let p = Vec3::new(0.0, 0.0, 1.0);
        let a = scan(&w, &p, 0.0, &[], &cfg, &mut component_rng(5, "scan"));
        let b = scan(&w, &p, 0.0, &[], &cfg, &mut component_rng(5, "scan"));
        let c = scan(&w, &p, 0.0, &[], &cfg, &mut component_rng(6, "scan"));
        assert_eq!(a, b);
        assert_ne!(a, c);
        let lost = a.distances_cm.iter().filter(|&&d| d == OBSTACLE_DISTANCE_UNKNOWN).count();
        assert!(lost > 5 && lost < 45, "{lost} of 72 lost at p = 0.3");
    }

    #[test]
    fn inside_an_obstacle_reads_min_distance() {
        let mut rng = component_rng(0, "scan");
        let cfg = ScanConfig { min_distance_m: 0.05, ..ScanConfig::default() };
        let s = scan(&one_cylinder(0.0, 0.0, 1.0), &Vec3::new(0.2, 0.0, 1.0), 0.0, &[], &cfg, &mut rng);
        assert!(s.distances_cm.iter().all(|&d| d == 5));
        assert!(cfg.validate().is_ok());
        assert!(ScanConfig { sectors: 73, ..ScanConfig::default() }.validate().is_err());
        assert!(ScanConfig { dropout_probability: f64::NAN, ..ScanConfig::default() }.validate().is_err());
    }

    /// The scan as it was before the sector bound and the range cull (issue #16): every
    /// sector against every circle with wrap_pi, sin and cos. The fast scan must give the
    /// same bytes and draw the same random numbers.
    fn scan_reference(
        world: &World,
        p: &Vec3,
        yaw: f64,
        others: &[Vehicle2d],
        cfg: &ScanConfig,
        rng: &mut ComponentRng,
    ) -> [u16; 72] {
        let floor = world.room.floor_m;
        let mut circles = Vec::new();
        for c in &world.cylinders {
            if p.z >= floor && p.z <= floor + c.height_m {
                let (dx, dy) = (c.x_m - p.x, c.y_m - p.y);
                circles.push((dx.hypot(dy), dy.atan2(dx), c.radius_m));
            }
        }
        for o in others {
            let (dx, dy) = (o.position_m.x - p.x, o.position_m.y - p.y);
            circles.push((dx.hypot(dy), dy.atan2(dx), o.radius_m));
        }
        let half = cfg.increment_deg.to_radians() * 0.5;
        let min_cm = (cfg.min_distance_m * 100.0 + 1e-6).floor() as u16;
        let max_cm = (cfg.max_distance_m * 100.0 + 1e-6).floor() as u16;
        let mut d = [OBSTACLE_DISTANCE_UNKNOWN; 72];
        for (j, slot) in d.iter_mut().enumerate().take(cfg.sectors) {
            let centre = yaw - (cfg.angle_offset_deg + j as f64 * cfg.increment_deg).to_radians();
            let mut best = f64::INFINITY;
            for &(dist, bearing, radius) in &circles {
                let delta = (wrap_pi(bearing - centre).abs() - half).max(0.0);
                if let Some(r) = sector_range(dist, radius, delta) {
                    best = best.min(r);
                }
            }
            // The encoding is shared: what is compared is the geometry.
            *slot = encode_sector(best, cfg, min_cm, max_cm, rng);
        }
        d
    }

    #[test]
    fn boxes_and_prisms_read_as_a_brute_force_ray_cast_does_sector_by_sector() {
        use crate::world::shape::{P2, ray_hit};
        use crate::world::{ObstacleBox, Prism};
        // GIVEN a room with two walls, a crate and an L-shaped building around the sensor
        let mut w = World::new("t", vec![], vec![Cylinder { x_m: -1.5, y_m: -1.2, radius_m: 0.3, height_m: 5.0 }]);
        w.boxes.push(ObstacleBox::wall([-3.0, 1.0], [3.0, 1.4], 0.2, 0.0, 5.0));
        w.boxes.push(ObstacleBox::new([1.2, -0.8, 0.5], [0.6, 0.4, 1.0], 35.0));
        w.boxes.push(ObstacleBox::new([1.2, -0.8, 4.0], [0.6, 0.4, 0.5], 0.0));
        w.prisms.push(Prism::new(
            vec![[-1.0, -2.5], [0.5, -2.5], [0.5, -2.0], [-0.5, -2.0], [-0.5, -1.6], [-1.0, -1.6]],
            3.0,
        ));
        let cfg = ScanConfig::default();
        let mut r = component_rng(9, "box-scan");
        for _ in 0..200 {
            let p = Vec3::new(crate::rng::uniform(&mut r, -2.0, 2.0), crate::rng::uniform(&mut r, -1.5, 0.8), 0.7);
            let yaw = crate::rng::uniform(&mut r, -4.0, 4.0);
            let inside = (p.x + 1.5).hypot(p.y + 1.2) <= 0.3 || w.shapes().any(|s| s.distance_3d(&p, 0.0) == 0.0);
            if inside {
                continue;
            }
            // WHEN it scans
            let s = scan(&w, &p, yaw, &[], &cfg, &mut component_rng(0, "n"));
            // THEN every sector holds the nearest first hit of the rays across it (the high crate
            // is above the sensor and not seen), truncated to cm: the same cm or one above
            let half = cfg.increment_deg.to_radians() / 2.0;
            for (j, &got) in s.distances_cm.iter().enumerate() {
                let c = yaw - (j as f64 * cfg.increment_deg).to_radians();
                let polys: Vec<Vec<P2>> = w.boxes[..2]
                    .iter()
                    .map(|b| b.corners().to_vec())
                    .chain([w.prisms[0].footprint().to_vec()])
                    .collect();
                let rays = (0..=400).map(|k| c - half + 2.0 * half * f64::from(k) / 400.0);
                let corners = polys.iter().flatten().map(|v| libm::atan2(v[1] - p.y, v[0] - p.x));
                let corners = corners.filter(|a| crate::math::wrap_pi(a - c).abs() <= half);
                let mut best = f64::INFINITY;
                for a in rays.chain(corners) {
                    let d = [a.cos(), a.sin()];
                    for poly in &polys {
                        if let Some(t) = ray_hit(poly, [p.x, p.y], d) {
                            best = best.min(t);
                        }
                    }
                    // The cylinder, by the quadratic.
                    let (ox, oy) = (p.x - -1.5, p.y - -1.2);
                    let b = ox * d[0] + oy * d[1];
                    let disc = b * b - (ox * ox + oy * oy - 0.09);
                    if disc >= 0.0 && -b - disc.sqrt() >= 0.0 {
                        best = best.min(-b - disc.sqrt());
                    }
                }
                let want = if best > 2.0 { 201 } else { (best * 100.0 + 1e-6).floor() as u16 };
                assert!(got <= want && want <= got + 1, "p {p:?} yaw {yaw} sector {j}: {got} cm vs rays {want}");
            }
        }
    }

    #[test]
    fn the_sector_bound_changes_no_reading_and_no_random_draw() {
        let mut r = component_rng(3, "scan-bound");
        let world =
            crate::world::scenario::crossing(&crate::world::scenario::CrossingParams::paper(0.7, 15), 4).unwrap();
        let configs = [
            ScanConfig::default(),
            ScanConfig { noise_std_m: 0.02, dropout_probability: 0.05, ..ScanConfig::default() },
            ScanConfig {
                sectors: 36,
                increment_deg: 10.0,
                angle_offset_deg: -3.0,
                max_distance_m: 6.0,
                ..ScanConfig::default()
            },
        ];
        let mut compared = 0;
        for k in 0..400 {
            let p = Vec3::new(crate::rng::uniform(&mut r, -8.0, 8.0), crate::rng::uniform(&mut r, -8.0, 8.0), 2.5);
            let yaw = crate::rng::uniform(&mut r, -10.0, 10.0);
            let others =
                [Vehicle2d { index: 1, position_m: p + Vec3::new(0.3, -0.1 * (k % 7) as f64, 0.0), radius_m: 0.06 }];
            let cfg = &configs[k as usize % configs.len()];
            let (mut ra, mut rb) = (component_rng(k, "n"), component_rng(k, "n"));
            let fast = scan(&world, &p, yaw, &others, cfg, &mut ra).distances_cm;
            let slow = scan_reference(&world, &p, yaw, &others, cfg, &mut rb);
            assert_eq!(fast, slow, "position {p:?}, yaw {yaw}");
            assert_eq!(rand_core::Rng::next_u64(&mut ra), rand_core::Rng::next_u64(&mut rb), "random streams diverged");
            compared += 1;
        }
        assert_eq!(compared, 400);
    }
}
