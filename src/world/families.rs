//! Seeded families of the real world's shapes (issue #28), beside the paper's scenarios: what a
//! user testing an avoidance method flies to find where it breaks — a wall across the way
//! with doors, a pocket open towards the vehicle, box and L-shaped buildings, a corridor with a
//! bend, forests of mixed radii denser than the paper's densest, many crossing vehicles.
//!
//! Every family lives in the paper's room (floor 0 m, ceiling 5 m), flies at 2.5 m, and is
//! drawn from the stream `(seed, "world/<family>")` with the portable `libm`, so a seed gives
//! the same world on every machine. The walls, pockets and corridors are turned by a random
//! heading about the origin, so no method meets them only along the axes. The families are
//! made to be failed by someone's method — none was tuned to fieldpilot's — and the ranges
//! are written beside each generator.

use super::scenario::{ForestParams, GenerationError, forest, ring_vehicles};
use super::shape::{P2, footprint_gap};
use super::{ObstacleBox, Prism, Provenance, Shape, VehicleSpec, World};
use crate::rng::{ComponentRng, component_rng, uniform};
use std::f64::consts::{FRAC_PI_2, TAU};

/// Flight height of every family's starts and targets (m), the paper's crossing height.
const FLIGHT_Z_M: f64 = 2.5;
/// Walls are as tall as the room.
const WALL_H_M: f64 = 5.0;
/// Wall thickness (m): an interior partition.
const WALL_T_M: f64 = 0.2;

/// How a pocket is shaped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PocketShape {
    /// Back wall and two side walls: open only towards the vehicle.
    U,
    /// Back wall and one side wall (either side): open towards the vehicle and one side.
    L,
}

/// One family of worlds with its settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Family {
    /// One vehicle flies 12 m through a 16 m wall across its way (0.2 m thick, at a distance
    /// U(−1.5, 1.5) m from the midpoint) with `doors` doors, each U(0.9, 1.5) m wide, centred
    /// U(−3, 3) m from the straight line, at least 0.6 m of wall between two.
    Wall {
        /// Number of doors (≥ 1).
        doors: usize,
    },
    /// One vehicle flies 12 m at a pocket whose mouth faces it: back wall U(2.5, 4) m wide
    /// U(−2, 0) m past the midpoint, side walls U(1.5, 3) m deep, the pocket's axis U(−0.8,
    /// 0.8) m off the straight line, which runs into it.
    Pocket {
        /// U or L.
        shape: PocketShape,
    },
    /// Three vehicles cross (as in the paper's §5.2) a town of `n` buildings — boxes of
    /// U(1, 3) × U(1, 3) m, or one in three an L-shaped block of U(2, 3.5) m — turned at
    /// random, U(3.5, 5) m tall, centred within 6 m of the origin with footprints at least
    /// `d_min_m` apart and 1 m clear of every start and target.
    Buildings {
        /// Number of buildings.
        n: usize,
        /// Smallest gap between two footprints (m).
        d_min_m: f64,
    },
    /// One vehicle follows an L-shaped corridor U(1, 1.8) m wide round its bend, legs U(4, 6)
    /// m long, from 0.5 m inside one end to 0.5 m inside the other; the straight line between
    /// them runs through the inner walls.
    Corridor,
    /// Three vehicles cross a forest of `n` cylinders of radii U(0.15, 1) m, axes within 6 m
    /// of the origin, surface gaps ≥ `d_min_m` (the paper's densest: 15 of U(0.9, 1.1) m at
    /// 0.7 m).
    Mixed {
        /// Number of cylinders.
        n: usize,
        /// Smallest surface gap (m).
        d_min_m: f64,
    },
    /// `agents` vehicles start on a circle of 8 m and cross to the opposite points through
    /// the paper's (0.9, 9) forest.
    Swarm {
        /// Number of vehicles.
        agents: usize,
    },
}

impl Family {
    /// The family's name (`fieldpilot world --scenario NAME`), also the tag of its seeds.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Wall { .. } => "wall",
            Self::Pocket { .. } => "pocket",
            Self::Buildings { .. } => "buildings",
            Self::Corridor => "corridor",
            Self::Mixed { .. } => "mixed",
            Self::Swarm { .. } => "swarm",
        }
    }

    /// A short label with its settings, for tables.
    pub fn label(&self) -> String {
        match self {
            Self::Wall { doors } => format!("wall, {doors} door{}", if *doors == 1 { "" } else { "s" }),
            Self::Pocket { shape } => format!("{:?} pocket", shape),
            Self::Buildings { n, d_min_m } => format!("buildings ({d_min_m}, {n})"),
            Self::Corridor => "corridor".into(),
            Self::Mixed { n, d_min_m } => format!("mixed forest ({d_min_m}, {n})"),
            Self::Swarm { agents } => format!("swarm of {agents}"),
        }
    }

    /// Every family at the settings of the baseline table (`fieldpilot eval --table world`).
    pub fn defaults() -> [Self; 7] {
        [
            Self::Wall { doors: 1 },
            Self::Wall { doors: 2 },
            Self::Pocket { shape: PocketShape::U },
            Self::Pocket { shape: PocketShape::L },
            Self::Buildings { n: 8, d_min_m: 0.7 },
            Self::Corridor,
            Self::Mixed { n: 24, d_min_m: 0.5 },
        ]
    }

    /// The command line that makes the world of `seed`.
    fn command(&self, seed: u64) -> String {
        let extra = match self {
            Self::Wall { doors } => format!(" --doors {doors}"),
            Self::Pocket { shape } => format!(" --pocket {}", if *shape == PocketShape::U { "u" } else { "l" }),
            Self::Buildings { n, d_min_m } | Self::Mixed { n, d_min_m } => format!(" --n {n} --dmin {d_min_m}"),
            Self::Corridor => String::new(),
            Self::Swarm { agents } => format!(" --agents {agents}"),
        };
        format!("fieldpilot world --scenario {}{extra} --seed {seed}", self.name())
    }

    /// The world of `seed`.
    ///
    /// # Errors
    /// [`GenerationError`] when the settings are out of range or nothing fits.
    pub fn world(&self, seed: u64) -> Result<World, GenerationError> {
        let mut rng = component_rng(seed, &format!("world/{}", self.name()));
        let mut w = match *self {
            Self::Wall { doors } => wall(doors, &mut rng)?,
            Self::Pocket { shape } => pocket(shape, &mut rng),
            Self::Buildings { n, d_min_m } => buildings(n, d_min_m, &mut rng)?,
            Self::Corridor => corridor(&mut rng),
            Self::Mixed { n, d_min_m } => {
                let p = ForestParams {
                    count: n,
                    axis_distance_m: (0.0, 6.0),
                    radius_m: (0.15, 1.0),
                    d_min_m,
                    height_m: 5.0,
                };
                World::new("", ring_vehicles(3, 8.0, 8.0, FLIGHT_Z_M), forest(&p, seed, "world/mixed")?)
            }
            Self::Swarm { agents } => {
                if !(2..=64).contains(&agents) {
                    return Err(err("vehicles", agents, 0.0, "a swarm has 2 to 64 vehicles"));
                }
                let p = super::scenario::CrossingParams::paper(0.9, 9).forest;
                World::new("", ring_vehicles(agents, 8.0, 8.0, FLIGHT_Z_M), forest(&p, seed, "world/swarm")?)
            }
        };
        w.name = format!("{}_seed{seed}", self.label().replace([' ', ','], "_").replace("__", "_"));
        w.generated_by = Some(Provenance { scenario: self.name().into(), seed, command: self.command(seed) });
        Ok(w)
    }
}

fn err(what: &'static str, count: usize, d_min_m: f64, reason: &str) -> GenerationError {
    GenerationError { what, count, d_min_m, reason: reason.into() }
}

/// The vehicle flying from (0, 6) to (0, −6) at the flight height, turned by `turn` about the
/// origin, facing its target.
fn straight_vehicle(turn: f64) -> VehicleSpec {
    let (s, t) = (rotate([0.0, 6.0], turn), rotate([0.0, -6.0], turn));
    let yaw = wrap(-FRAC_PI_2 + turn);
    VehicleSpec {
        name: "uav0".into(),
        start_m: [s[0] + 0.0, s[1] + 0.0, FLIGHT_Z_M],
        start_yaw_rad: yaw,
        target_m: [t[0] + 0.0, t[1] + 0.0, FLIGHT_Z_M],
        target_yaw_rad: yaw,
    }
}

fn wrap(a: f64) -> f64 {
    crate::math::wrap_pi(a)
}

fn rotate(p: P2, a: f64) -> P2 {
    let (s, c) = (libm::sin(a), libm::cos(a));
    [c * p[0] - s * p[1], s * p[0] + c * p[1]]
}

/// A full-height wall from `a` to `b`, both turned by `turn` about the origin.
fn wall_between(a: P2, b: P2, turn: f64) -> ObstacleBox {
    ObstacleBox::wall(rotate(a, turn), rotate(b, turn), WALL_T_M, 0.0, WALL_H_M)
}

fn wall(doors: usize, rng: &mut ComponentRng) -> Result<World, GenerationError> {
    if !(1..=4).contains(&doors) {
        return Err(err("doors", doors, 0.0, "a wall has 1 to 4 doors"));
    }
    let turn = uniform(rng, 0.0, TAU);
    let y = uniform(rng, -1.5, 1.5);
    // Doors as (left edge, right edge) along x, drawn until they keep 0.6 m of wall apart.
    // (Started afresh when a door finds no room in 200 draws.)
    let mut gaps: Vec<(f64, f64)> = Vec::new();
    for _ in 0..200 {
        gaps.clear();
        let mut tries = 0;
        while gaps.len() < doors && tries < 200 {
            tries += 1;
            let (c, width) = (uniform(rng, -3.0, 3.0), uniform(rng, 0.9, 1.5));
            let d = (c - 0.5 * width, c + 0.5 * width);
            if gaps.iter().all(|g| d.1 + 0.6 <= g.0 || d.0 >= g.1 + 0.6) {
                gaps.push(d);
                tries = 0;
            }
        }
        if gaps.len() == doors {
            break;
        }
    }
    if gaps.len() < doors {
        return Err(err("doors", doors, 0.6, "they do not fit in the wall"));
    }
    gaps.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut boxes = Vec::new();
    let mut from = -8.0;
    for (l, r) in gaps.iter().copied().chain([(8.0, 8.0)]) {
        boxes.push(wall_between([from, y], [l, y], turn));
        from = r;
    }
    let mut w = World::new("", vec![straight_vehicle(turn)], Vec::new());
    w.boxes = boxes;
    Ok(w)
}

fn pocket(shape: PocketShape, rng: &mut ComponentRng) -> World {
    let turn = uniform(rng, 0.0, TAU);
    let width = uniform(rng, 2.5, 4.0);
    let depth = uniform(rng, 1.5, 3.0);
    let back = uniform(rng, -2.0, 0.0);
    let axis = uniform(rng, -0.8, 0.8);
    let (l, r) = (axis - 0.5 * width, axis + 0.5 * width);
    let mut boxes = vec![wall_between([l, back], [r, back], turn)];
    let sides = match shape {
        PocketShape::U => vec![l, r],
        PocketShape::L => vec![if uniform(rng, 0.0, 1.0) < 0.5 { l } else { r }],
    };
    for x in sides {
        boxes.push(wall_between([x, back], [x, back + depth], turn));
    }
    let mut w = World::new("", vec![straight_vehicle(turn)], Vec::new());
    w.boxes = boxes;
    w
}

fn corridor(rng: &mut ComponentRng) -> World {
    let width = uniform(rng, 1.0, 1.8);
    let (a, b) = (uniform(rng, 4.0, 6.0), uniform(rng, 4.0, 6.0));
    let turn = uniform(rng, 0.0, TAU);
    // The bend to the right (+x) or, mirrored, to the left.
    let m = if uniform(rng, 0.0, 1.0) < 0.5 { 1.0 } else { -1.0 };
    let h = 0.5 * width;
    // Centre the corridor's bounding box on the origin.
    let (ox, oy) = (0.5 * (b - h) * m, 0.5 * (a - h));
    let at = |x: f64, y: f64| [m * x - ox, y - oy];
    let walls = [(at(-h, -h), at(-h, a)), (at(-h, -h), at(b, -h)), (at(h, h), at(h, a)), (at(h, h), at(b, h))];
    let (s, t) = (rotate(at(0.0, a - 0.5), turn), rotate(at(b - 0.5, 0.0), turn));
    let (ys, yt) = (wrap(-FRAC_PI_2 + turn), wrap(if m > 0.0 { 0.0 } else { std::f64::consts::PI } + turn));
    let v = VehicleSpec {
        name: "uav0".into(),
        start_m: [s[0], s[1], FLIGHT_Z_M],
        start_yaw_rad: ys,
        target_m: [t[0], t[1], FLIGHT_Z_M],
        target_yaw_rad: yt,
    };
    let mut w = World::new("", vec![v], Vec::new());
    w.boxes = walls.iter().map(|&(p, q)| wall_between(p, q, turn)).collect();
    w
}

fn buildings(n: usize, d_min_m: f64, rng: &mut ComponentRng) -> Result<World, GenerationError> {
    if !((1..=40).contains(&n) && d_min_m.is_finite() && (0.0..=3.0).contains(&d_min_m)) {
        return Err(err("buildings", n, d_min_m, "1 to 40 buildings, d_min within 0..3 m"));
    }
    let vehicles = ring_vehicles(3, 8.0, 8.0, FLIGHT_Z_M);
    let ends: Vec<P2> =
        vehicles.iter().flat_map(|v| [[v.start_m[0], v.start_m[1]], [v.target_m[0], v.target_m[1]]]).collect();
    'restart: for _ in 0..200 {
        let mut boxes: Vec<ObstacleBox> = Vec::new();
        let mut prisms: Vec<Prism> = Vec::new();
        let mut footprints: Vec<Vec<P2>> = Vec::new();
        while footprints.len() < n {
            let mut placed = false;
            for _ in 0..5_000 {
                let (dist, angle) = (uniform(rng, 0.0, 6.0), uniform(rng, 0.0, TAU));
                let c = [dist * libm::cos(angle), dist * libm::sin(angle)];
                let yaw = uniform(rng, 0.0, 180.0);
                let height = uniform(rng, 3.5, 5.0);
                let l_shaped = uniform(rng, 0.0, 1.0) < 1.0 / 3.0;
                let (shape_box, shape_prism) = if l_shaped {
                    let (sx, sy) = (uniform(rng, 2.0, 3.5), uniform(rng, 2.0, 3.5));
                    let (nx, ny) = (uniform(rng, 0.4, 0.6) * sx, uniform(rng, 0.4, 0.6) * sy);
                    let local = [[0.0, 0.0], [sx, 0.0], [sx, sy - ny], [sx - nx, sy - ny], [sx - nx, sy], [0.0, sy]];
                    let r = yaw.to_radians();
                    let v = local
                        .iter()
                        .map(|p| rotate([p[0] - 0.5 * sx, p[1] - 0.5 * sy], r))
                        .map(|p| [p[0] + c[0], p[1] + c[1]]);
                    (None, Some(Prism::new(v.collect(), height)))
                } else {
                    let (sx, sy) = (uniform(rng, 1.0, 3.0), uniform(rng, 1.0, 3.0));
                    (Some(ObstacleBox::new([c[0], c[1], 0.5 * height], [sx, sy, height], yaw)), None)
                };
                let fp: Vec<P2> = match (&shape_box, &shape_prism) {
                    (Some(b), _) => b.corners().to_vec(),
                    (_, Some(p)) => p.footprint().to_vec(),
                    _ => continue,
                };
                let shape =
                    shape_box.as_ref().map_or_else(|| shape_prism.as_ref().map(Shape::Prism), |b| Some(Shape::Box(b)));
                let clear_of_ends = shape.is_some_and(|s| ends.iter().all(|e| s.nearest(e[0], e[1]).signed_m >= 1.0));
                if clear_of_ends && footprints.iter().all(|o| footprint_gap(o, &fp) >= d_min_m) {
                    footprints.push(fp);
                    boxes.extend(shape_box);
                    prisms.extend(shape_prism);
                    placed = true;
                    break;
                }
            }
            if !placed {
                continue 'restart;
            }
        }
        let mut w = World::new("", vehicles, Vec::new());
        w.boxes = boxes;
        w.prisms = prisms;
        return Ok(w);
    }
    Err(err("buildings", n, d_min_m, "rejection sampling gave up; lower n or d_min"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec3;

    fn clear_at(w: &World, p: [f64; 3]) -> f64 {
        let p = Vec3::from(p);
        let cyl = w.cylinders.iter().map(|c| super::super::horizontal_clearance(&p, c));
        cyl.chain(w.shapes().map(|s| s.nearest(p.x, p.y).signed_m)).fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn every_family_makes_valid_worlds_whose_ends_are_free_and_seeds_repeat() {
        let all = Family::defaults().into_iter().chain([Family::Swarm { agents: 8 }, Family::Wall { doors: 3 }]);
        for f in all {
            for seed in 0..40 {
                let w = f.world(seed).unwrap_or_else(|e| panic!("{f:?} seed {seed}: {e}"));
                w.validate().unwrap_or_else(|e| panic!("{f:?} seed {seed}: {e}"));
                assert_eq!(World::from_toml_str(&w.to_toml_string(), "t").unwrap(), w, "round trip");
                for v in &w.vehicles {
                    assert!(clear_at(&w, v.start_m) > 0.3 && clear_at(&w, v.target_m) > 0.3, "{f:?} seed {seed}");
                }
                assert_eq!(f.world(seed).unwrap(), w);
            }
            assert_ne!(f.world(1).unwrap(), f.world(2).unwrap(), "{f:?}");
        }
    }

    #[test]
    fn a_wall_blocks_the_straight_line_except_at_its_doors() {
        for seed in 0..50 {
            let w = Family::Wall { doors: 2 }.world(seed).unwrap();
            assert_eq!(w.boxes.len(), 3, "three stretches of wall between two doors");
            let doors: f64 = 16.0 - w.boxes.iter().map(|b| b.spec().size_m[0]).sum::<f64>();
            assert!((1.8..=3.0).contains(&doors), "two doors of 0.9-1.5 m: {doors}");
        }
        let blocked = (0..50)
            .filter(|&seed| {
                let w = Family::Wall { doors: 1 }.world(seed).unwrap();
                let (a, b) = (Vec3::from(w.vehicles[0].start_m), Vec3::from(w.vehicles[0].target_m));
                (0..=1200).any(|k| {
                    let p = a + (b - a) * (f64::from(k) / 1200.0);
                    w.shapes().any(|s| s.nearest(p.x, p.y).signed_m <= 0.06)
                })
            })
            .count();
        assert!(blocked >= 30, "the straight line is blocked in most one-door worlds: {blocked} of 50");
    }

    #[test]
    fn a_pocket_swallows_the_straight_line_and_a_corridor_cuts_its_corner() {
        for (f, walls) in [(Family::Pocket { shape: PocketShape::U }, 3), (Family::Pocket { shape: PocketShape::L }, 2)]
        {
            for seed in 0..30 {
                let w = f.world(seed).unwrap();
                assert_eq!(w.boxes.len(), walls);
                // The back wall crosses the straight line.
                let (a, b) = (Vec3::from(w.vehicles[0].start_m), Vec3::from(w.vehicles[0].target_m));
                let hits = (0..=1200).any(|k| {
                    let p = a + (b - a) * (f64::from(k) / 1200.0);
                    w.boxes[0].nearest(p.x, p.y).signed_m <= 0.0
                });
                assert!(hits, "{f:?} seed {seed}");
            }
        }
        for seed in 0..30 {
            let w = Family::Corridor.world(seed).unwrap();
            let (a, b) = (Vec3::from(w.vehicles[0].start_m), Vec3::from(w.vehicles[0].target_m));
            let hits = (0..=1200).any(|k| {
                let p = a + (b - a) * (f64::from(k) / 1200.0);
                w.shapes().any(|s| s.nearest(p.x, p.y).signed_m <= 0.0)
            });
            assert!(hits, "the corridor's straight line runs through its inner walls, seed {seed}");
        }
    }

    #[test]
    fn buildings_keep_their_gaps_and_settings_out_of_range_are_refused() {
        for seed in 0..20 {
            let w = Family::Buildings { n: 8, d_min_m: 0.7 }.world(seed).unwrap();
            let fps: Vec<Vec<P2>> = w.shapes().map(|s| s.footprint().to_vec()).collect();
            assert_eq!(fps.len(), 8);
            for i in 0..fps.len() {
                for j in 0..i {
                    assert!(footprint_gap(&fps[i], &fps[j]) >= 0.7, "seed {seed}: {i} {j}");
                }
            }
        }
        assert!((0..20).any(|s| !Family::Buildings { n: 8, d_min_m: 0.7 }.world(s).unwrap().prisms.is_empty()));
        assert!(Family::Wall { doors: 0 }.world(0).is_err());
        assert!(Family::Swarm { agents: 1 }.world(0).is_err());
        assert!(Family::Buildings { n: 0, d_min_m: 0.7 }.world(0).is_err());
    }
}
