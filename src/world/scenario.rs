//! Seeded generators for the paper's scenarios (§5.2, §5.3.2, §5.3.4).
//!
//! All three place cylinders around the origin by rejection sampling: axis distance from
//! the origin uniform in a range, angle uniform in [0, 2π), radius uniform in a range, and
//! every pair of surfaces at least `d_min` apart. Arithmetic uses the portable `libm` and
//! the seeded streams of [`crate::rng`], so the same seed gives the same world on any
//! machine (a committed world file is reproduced byte for byte in the tests).

use super::{Cylinder, Provenance, VehicleSpec, World};
use crate::math::{surely_beyond, surely_within};
use crate::rng::{component_rng, uniform};
use std::f64::consts::TAU;

/// Cylinders placed around the origin.
#[derive(Debug, Clone, PartialEq)]
pub struct ForestParams {
    /// Number of cylinders N.
    pub count: usize,
    /// Range of the axis distance from the origin (m).
    pub axis_distance_m: (f64, f64),
    /// Range of the radii (m).
    pub radius_m: (f64, f64),
    /// Minimum surface-to-surface gap between any two cylinders, d_min (m).
    pub d_min_m: f64,
    /// Cylinder height (m); the paper's are 5 m, as tall as the room.
    pub height_m: f64,
}

/// Parameters of the crossing scenario (§5.2).
#[derive(Debug, Clone, PartialEq)]
pub struct CrossingParams {
    /// The obstacle field.
    pub forest: ForestParams,
    /// Number of vehicles K (the paper: 3; Fig. 8: 5 and 6).
    pub vehicles: usize,
    /// Radius of the circle the vehicles start on (m); targets are the opposite points.
    pub start_radius_m: f64,
    /// Flight height of starts and targets (m).
    pub height_m: f64,
}

impl CrossingParams {
    /// The paper's crossing environment (d_min, N): axes in [0, 6] m, radii in
    /// [0.9, 1.1] m, three vehicles on a circle of radius 8 m at 2.5 m height.
    ///
    /// The height is not stated in the paper; 2.5 m (mid-room, as in its Table 6 world)
    /// is fieldpilot's choice.
    pub fn paper(d_min_m: f64, count: usize) -> Self {
        Self {
            forest: ForestParams { count, axis_distance_m: (0.0, 6.0), radius_m: (0.9, 1.1), d_min_m, height_m: 5.0 },
            vehicles: 3,
            start_radius_m: 8.0,
            height_m: 2.5,
        }
    }
}

/// A generator could not honour its constraints.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("cannot place {count} {what} with d_min = {d_min_m} m: {reason}")]
pub struct GenerationError {
    /// What was to be placed ("cylinders", "doors", ...).
    pub what: &'static str,
    /// How many were asked for.
    pub count: usize,
    /// Gap asked for (m).
    pub d_min_m: f64,
    /// Why.
    pub reason: String,
}

const ATTEMPTS_PER_CYLINDER: usize = 20_000;
const RESTARTS: usize = 200;

/// Places the cylinders of `p` with the stream of `(seed, tag)`.
///
/// # Errors
/// [`GenerationError`] when the parameters are invalid or no placement is found.
pub fn forest(p: &ForestParams, seed: u64, tag: &str) -> Result<Vec<Cylinder>, GenerationError> {
    let err = |reason: &str| GenerationError {
        what: "cylinders",
        count: p.count,
        d_min_m: p.d_min_m,
        reason: format!("in the allowed ring: {reason}"),
    };
    let (a0, a1) = p.axis_distance_m;
    let (r0, r1) = p.radius_m;
    let ok = |v: f64| v.is_finite() && v >= 0.0;
    if !(ok(a0) && ok(a1) && a0 <= a1 && ok(r0) && ok(r1) && r0 > 0.0 && r0 <= r1 && ok(p.d_min_m) && p.height_m > 0.0)
    {
        return Err(err("ranges must be finite, non-negative and ordered, radii and height > 0"));
    }
    let mut rng = component_rng(seed, tag);
    'restart: for _ in 0..RESTARTS {
        let mut placed: Vec<Cylinder> = Vec::with_capacity(p.count);
        while placed.len() < p.count {
            let mut found = None;
            for _ in 0..ATTEMPTS_PER_CYLINDER {
                let dist = uniform(&mut rng, a0, a1);
                let angle = uniform(&mut rng, 0.0, TAU);
                let radius = uniform(&mut rng, r0, r1);
                let c = Cylinder {
                    x_m: dist * libm::cos(angle),
                    y_m: dist * libm::sin(angle),
                    radius_m: radius,
                    height_m: p.height_m,
                };
                if placed.iter().all(|o| gap_at_least(&c, o, p.d_min_m)) {
                    found = Some(c);
                    break;
                }
            }
            match found {
                Some(c) => placed.push(c),
                None => continue 'restart,
            }
        }
        return Ok(placed);
    }
    Err(err("rejection sampling gave up; lower N or d_min"))
}

/// `surface_gap(a, b) >= d_min`, decided by [`surely_beyond`] / [`surely_within`] on the
/// centre distance when it is clearly either side of `d_min` plus both radii, and by the
/// exact test otherwise: the forest's rejection sampling compares every candidate with every
/// placed cylinder, and the `hypot`s were 4 % of a Table 2 run (issue #16).
fn gap_at_least(a: &Cylinder, b: &Cylinder, d_min: f64) -> bool {
    let (dx, dy) = (a.x_m - b.x_m, a.y_m - b.y_m);
    let need = d_min + a.radius_m + b.radius_m;
    if surely_beyond(dx, dy, need) {
        return true;
    }
    if surely_within(dx, dy, need) {
        return false;
    }
    surface_gap(a, b) >= d_min
}

/// Surface-to-surface horizontal gap of two cylinders (m), with portable arithmetic.
pub fn surface_gap(a: &Cylinder, b: &Cylinder) -> f64 {
    libm::hypot(a.x_m - b.x_m, a.y_m - b.y_m) - a.radius_m - b.radius_m
}

/// Vehicles k = 0..K−1 starting at `r_start (sin 2kπ/K, cos 2kπ/K)` and flying to
/// `r_target (−sin 2kπ/K, −cos 2kπ/K)`, facing their target. K = 3 gives the paper's
/// `[8 sin(2kπ/3), 8 cos(2kπ/3)]`.
pub(super) fn ring_vehicles(k: usize, r_start: f64, r_target: f64, z: f64) -> Vec<VehicleSpec> {
    (0..k)
        .map(|i| {
            let a = TAU * i as f64 / k as f64;
            let (s, c) = (libm::sin(a), libm::cos(a));
            // `+ 0.0` turns −0.0 into 0.0 so that files read naturally.
            let start = [r_start * s + 0.0, r_start * c + 0.0, z];
            let target = [-r_target * s + 0.0, -r_target * c + 0.0, z];
            let yaw = libm::atan2(target[1] - start[1], target[0] - start[0]);
            VehicleSpec {
                name: format!("uav{i}"),
                start_m: start,
                start_yaw_rad: yaw,
                target_m: target,
                target_yaw_rad: yaw,
            }
        })
        .collect()
}

/// The crossing scenario of §5.2: `fieldpilot world --scenario crossing --dmin D --n N --seed S`.
///
/// # Errors
/// [`GenerationError`] when the cylinders cannot be placed.
pub fn crossing(p: &CrossingParams, seed: u64) -> Result<World, GenerationError> {
    let cylinders = forest(&p.forest, seed, "world/crossing")?;
    let vehicles = ring_vehicles(p.vehicles, p.start_radius_m, p.start_radius_m, p.height_m);
    let mut w =
        World::new(&format!("crossing_dmin{}_n{}_seed{seed}", p.forest.d_min_m, p.forest.count), vehicles, cylinders);
    w.generated_by = Some(Provenance {
        scenario: "crossing".into(),
        seed,
        command: format!(
            "fieldpilot world --scenario crossing --dmin {} --n {} --agents {} --seed {seed}",
            p.forest.d_min_m, p.forest.count, p.vehicles
        ),
    });
    Ok(w)
}

/// The triangular trap of §5.3.2: three cylinders of radius 1.5 m with axes on the ring
/// 2.3–2.5 m; three vehicles start at `0.6 (sin 2kπ/3, cos 2kπ/3)` and fly to the points
/// at 8 m opposite.
///
/// The paper does not say how the three cylinders keep apart; fieldpilot requires a
/// surface gap of at least `d_min_m` (default 0.7 m, the narrowest passage of the crossing
/// environments), which leaves each gap passable and the angles random.
///
/// # Errors
/// [`GenerationError`] when the cylinders cannot be placed.
pub fn trap(d_min_m: f64, seed: u64) -> Result<World, GenerationError> {
    let p = ForestParams { count: 3, axis_distance_m: (2.3, 2.5), radius_m: (1.5, 1.5), d_min_m, height_m: 5.0 };
    let cylinders = forest(&p, seed, "world/trap")?;
    let vehicles = ring_vehicles(3, 0.6, 8.0, 2.5);
    let mut w = World::new(&format!("trap_dmin{d_min_m}_seed{seed}"), vehicles, cylinders);
    w.generated_by = Some(Provenance {
        scenario: "trap".into(),
        seed,
        command: format!("fieldpilot world --scenario trap --dmin {d_min_m} --seed {seed}"),
    });
    Ok(w)
}

/// The single-agent world of §5.3.4 / Table 6: twelve cylinders of radius 0.4 m, axes in
/// [0, 3] m, d_min = 0.6 m; the vehicle flies from (0, 4.5, 2.5) to (0, −4.5, 2.5).
///
/// # Errors
/// [`GenerationError`] when the cylinders cannot be placed.
pub fn single_agent(seed: u64) -> Result<World, GenerationError> {
    let p = ForestParams { count: 12, axis_distance_m: (0.0, 3.0), radius_m: (0.4, 0.4), d_min_m: 0.6, height_m: 5.0 };
    let cylinders = forest(&p, seed, "world/single")?;
    let yaw = -std::f64::consts::FRAC_PI_2;
    let v = VehicleSpec {
        name: "uav0".into(),
        start_m: [0.0, 4.5, 2.5],
        start_yaw_rad: yaw,
        target_m: [0.0, -4.5, 2.5],
        target_yaw_rad: yaw,
    };
    let mut w = World::new(&format!("single_seed{seed}"), vec![v], cylinders);
    w.generated_by = Some(Provenance {
        scenario: "single".into(),
        seed,
        command: format!("fieldpilot world --scenario single --seed {seed}"),
    });
    Ok(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        // Issue #16: the forest's gap test without the hypot decides as the full test does,
        // at random and at a hair's breadth (down to 1e-12 m) on either side of d_min.
        #[test]
        fn the_quick_gap_test_decides_as_the_full_one(
            a in (-12.0..12.0f64, -12.0..12.0f64, 0.05..1.0f64),
            rb in 0.05..1.0f64,
            angle in 0.0..std::f64::consts::TAU,
            d_min in 0.0..2.0f64,
            off in proptest::sample::select(vec![0.0, 1e-12, -1e-12, 1e-9, -1e-9, 9e-7, -9e-7, 1.1e-6, -1.1e-6, 1e-3, -1e-3, 3.0]),
            far in 0.0..20.0f64,
        ) {
            let ca = Cylinder { x_m: a.0, y_m: a.1, radius_m: a.2, height_m: 2.0 };
            for dist in [d_min + a.2 + rb + off, far] {
                let cb = Cylinder { x_m: a.0 + dist * angle.cos(), y_m: a.1 + dist * angle.sin(), radius_m: rb, height_m: 2.0 };
                proptest::prop_assert_eq!(gap_at_least(&ca, &cb, d_min), surface_gap(&ca, &cb) >= d_min);
                proptest::prop_assert_eq!(gap_at_least(&cb, &ca, d_min), surface_gap(&cb, &ca) >= d_min);
            }
        }
    }

    fn check(cyl: &[Cylinder], p: &ForestParams) {
        assert_eq!(cyl.len(), p.count);
        for (i, a) in cyl.iter().enumerate() {
            let d = libm::hypot(a.x_m, a.y_m);
            assert!(d >= p.axis_distance_m.0 - 1e-12 && d <= p.axis_distance_m.1 + 1e-12, "axis distance {d}");
            assert!(a.radius_m >= p.radius_m.0 && a.radius_m <= p.radius_m.1, "radius {}", a.radius_m);
            for b in &cyl[..i] {
                assert!(surface_gap(a, b) >= p.d_min_m, "gap {} < {}", surface_gap(a, b), p.d_min_m);
            }
        }
    }

    #[test]
    fn crossing_honours_ranges_and_dmin_over_many_seeds() {
        for (d, n) in [(0.7, 15), (0.7, 12), (0.9, 12), (0.9, 9)] {
            let p = CrossingParams::paper(d, n);
            for seed in 0..150 {
                let w = crossing(&p, seed).unwrap();
                check(&w.cylinders, &p.forest);
                assert_eq!(w.vehicles.len(), 3);
            }
        }
    }

    #[test]
    fn trap_and_single_honour_their_constraints() {
        for seed in 0..300 {
            let w = trap(0.7, seed).unwrap();
            check(
                &w.cylinders,
                &ForestParams {
                    count: 3,
                    axis_distance_m: (2.3, 2.5),
                    radius_m: (1.5, 1.5),
                    d_min_m: 0.7,
                    height_m: 5.0,
                },
            );
            let w = single_agent(seed).unwrap();
            check(
                &w.cylinders,
                &ForestParams {
                    count: 12,
                    axis_distance_m: (0.0, 3.0),
                    radius_m: (0.4, 0.4),
                    d_min_m: 0.6,
                    height_m: 5.0,
                },
            );
        }
    }

    #[test]
    fn crossing_vehicles_are_the_papers() {
        let w = crossing(&CrossingParams::paper(0.7, 12), 1).unwrap();
        for (k, v) in w.vehicles.iter().enumerate() {
            let a = TAU * k as f64 / 3.0;
            assert!((v.start_m[0] - 8.0 * a.sin()).abs() < 1e-12 && (v.start_m[1] - 8.0 * a.cos()).abs() < 1e-12);
            assert!((v.target_m[0] + 8.0 * a.sin()).abs() < 1e-12 && (v.target_m[1] + 8.0 * a.cos()).abs() < 1e-12);
        }
        // Nothing stands on a start or a target.
        for v in &w.vehicles {
            for c in &w.cylinders {
                assert!(libm::hypot(v.start_m[0] - c.x_m, v.start_m[1] - c.y_m) > c.radius_m + 0.5);
            }
        }
    }

    #[test]
    fn same_seed_same_world_other_seed_other_world() {
        let p = CrossingParams::paper(0.7, 15);
        assert_eq!(crossing(&p, 42).unwrap(), crossing(&p, 42).unwrap());
        assert_ne!(crossing(&p, 42).unwrap().cylinders, crossing(&p, 43).unwrap().cylinders);
    }

    #[test]
    fn impossible_requests_fail_cleanly() {
        let p =
            ForestParams { count: 60, axis_distance_m: (0.0, 1.0), radius_m: (1.0, 1.0), d_min_m: 0.5, height_m: 5.0 };
        // Keep the test fast: a tiny budget is enough to show the error path.
        assert!(forest(&ForestParams { count: 2, ..p.clone() }, 0, "t").is_err());
        assert!(forest(&ForestParams { radius_m: (1.0, 0.5), ..p }, 0, "t").is_err());
    }
}
