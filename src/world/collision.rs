//! Collision of a vehicle's collision sphere with the floor, the ceiling, the cylinders, the
//! boxes and prisms, and the other vehicles.

use super::{Cylinder, Shape, World};
use crate::math::{Vec3, surely_beyond};

/// What a vehicle hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hit {
    /// The floor.
    Floor,
    /// The ceiling.
    Ceiling,
    /// Cylinder with this index in the world file.
    Cylinder(usize),
    /// Box with this index in the world file.
    Box(usize),
    /// Prism with this index in the world file.
    Prism(usize),
    /// Vehicle with this index in the world file.
    Vehicle(usize),
}

impl std::fmt::Display for Hit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Floor => write!(f, "floor"),
            Self::Ceiling => write!(f, "ceiling"),
            Self::Cylinder(i) => write!(f, "cylinder {i}"),
            Self::Box(i) => write!(f, "box {i}"),
            Self::Prism(i) => write!(f, "prism {i}"),
            Self::Vehicle(i) => write!(f, "vehicle {i}"),
        }
    }
}

/// Horizontal distance from `p` to the surface of cylinder `c` (negative inside).
pub fn horizontal_clearance(p: &Vec3, c: &Cylinder) -> f64 {
    (p.x - c.x_m).hypot(p.y - c.y_m) - c.radius_m
}

/// Distance from a point to a finite vertical cylinder (0 inside).
fn distance_to_cylinder(p: &Vec3, c: &Cylinder, floor: f64) -> f64 {
    let radial = horizontal_clearance(p, c).max(0.0);
    let top = floor + c.height_m;
    let vertical = if p.z > top {
        p.z - top
    } else if p.z < floor {
        floor - p.z
    } else {
        0.0
    };
    radial.hypot(vertical)
}

/// Into `out`, the indices (ascending) of the cylinders that a sphere of radius `radius_m`
/// could touch while its centre stays within `margin_m` horizontally of `p` (with another
/// `margin_m` to spare): every other cylinder is farther than `radius + 2 margin` from `p`.
pub fn near_cylinders(world: &World, p: &Vec3, radius_m: f64, margin_m: f64, out: &mut Vec<usize>) {
    out.clear();
    out.extend(
        world
            .cylinders
            .iter()
            .enumerate()
            .filter(|(_, c)| !surely_beyond(p.x - c.x_m, p.y - c.y_m, c.radius_m + radius_m + 2.0 * margin_m))
            .map(|(i, _)| i),
    );
}

/// The first thing (in the order floor, ceiling, cylinders, vehicles) that the sphere of
/// radius `radius_m` at `p` touches or overlaps, or `None`. `others` are the positions of
/// the other vehicles with their indices and collision radii; a vehicle never hits itself.
pub fn collision_of(
    world: &World,
    p: &Vec3,
    radius_m: f64,
    others: impl IntoIterator<Item = (usize, Vec3, f64)>,
) -> Option<Hit> {
    collision_among(world, p, radius_m, 0..world.cylinders.len(), others)
}

/// [`collision_of`] checking only the cylinders `candidates` (indices, ascending): the same
/// answer whenever every other cylinder is out of reach, as the simulator's per-step lists
/// of nearby cylinders guarantee ([`near_cylinders`]).
pub fn collision_among(
    world: &World,
    p: &Vec3,
    radius_m: f64,
    candidates: impl IntoIterator<Item = usize>,
    others: impl IntoIterator<Item = (usize, Vec3, f64)>,
) -> Option<Hit> {
    if p.z - radius_m <= world.room.floor_m {
        return Some(Hit::Floor);
    }
    if p.z + radius_m >= world.room.ceiling_m {
        return Some(Hit::Ceiling);
    }
    for i in candidates {
        let Some(c) = world.cylinders.get(i) else { continue };
        // Horizontally out of reach: no hit whatever the height (the distance is at least
        // the horizontal clearance).
        if surely_beyond(p.x - c.x_m, p.y - c.y_m, c.radius_m + radius_m) {
            continue;
        }
        if distance_to_cylinder(p, c, world.room.floor_m) <= radius_m {
            return Some(Hit::Cylinder(i));
        }
    }
    if let Some(hit) = shape_hit(world, p, radius_m) {
        return Some(hit);
    }
    for (j, q, r) in others {
        if (p - q).norm() <= radius_m + r {
            return Some(Hit::Vehicle(j));
        }
    }
    None
}

/// The first box, then prism, that the sphere of radius `radius_m` at `p` touches.
fn shape_hit(world: &World, p: &Vec3, radius_m: f64) -> Option<Hit> {
    let floor = world.room.floor_m;
    let nb = world.boxes.len();
    world.shapes().enumerate().find_map(|(k, s)| {
        let (c, r) = s.bounding_circle();
        if surely_beyond(p.x - c[0], p.y - c[1], r + radius_m) || s.distance_3d(p, floor) > radius_m {
            return None;
        }
        Some(if k < nb { Hit::Box(k) } else { Hit::Prism(k - nb) })
    })
}

/// Gap from `p` to the surface of a box or prism (m): the signed horizontal distance
/// (negative inside) while `p` is within its height, the 3-D distance above or below it.
pub fn clearance_of_shape(p: &Vec3, s: &Shape<'_>, floor_m: f64) -> f64 {
    let (lo, hi) = s.z_span(floor_m);
    if p.z >= lo && p.z <= hi { s.nearest(p.x, p.y).signed_m } else { s.distance_3d(p, floor_m) }
}

/// `bound.min(g)` where g is the smallest [`clearance_of_shape`] of the world's boxes and
/// prisms less `radius_m`, skipping those whose bounding circle is surely farther.
pub fn shape_clearance_below(world: &World, p: &Vec3, radius_m: f64, bound: f64) -> f64 {
    let floor = world.room.floor_m;
    world.shapes().fold(bound, |m, s| {
        let (c, r) = s.bounding_circle();
        if surely_beyond(p.x - c[0], p.y - c[1], m + r + radius_m) {
            m
        } else {
            m.min(clearance_of_shape(p, &s, floor) - radius_m)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world() -> World {
        World::new(
            "t",
            vec![],
            vec![
                Cylinder { x_m: 0.0, y_m: 0.0, radius_m: 1.0, height_m: 5.0 },
                Cylinder { x_m: 5.0, y_m: 0.0, radius_m: 0.5, height_m: 2.0 },
            ],
        )
    }

    #[test]
    fn detects_each_kind_of_hit() {
        let w = world();
        let r = 0.06;
        let none = std::iter::empty();
        assert_eq!(collision_of(&w, &Vec3::new(3.0, 3.0, 0.05), r, none.clone()), Some(Hit::Floor));
        assert_eq!(collision_of(&w, &Vec3::new(3.0, 3.0, 4.95), r, none.clone()), Some(Hit::Ceiling));
        assert_eq!(collision_of(&w, &Vec3::new(1.05, 0.0, 2.0), r, none.clone()), Some(Hit::Cylinder(0)));
        assert_eq!(collision_of(&w, &Vec3::new(1.07, 0.0, 2.0), r, none.clone()), None);
        // Above the short cylinder: clear once the sphere is above its top.
        assert_eq!(collision_of(&w, &Vec3::new(5.0, 0.0, 2.05), r, none.clone()), Some(Hit::Cylinder(1)));
        assert_eq!(collision_of(&w, &Vec3::new(5.0, 0.0, 2.07), r, none.clone()), None);
        let others = [(2usize, Vec3::new(3.1, 3.0, 2.0), 0.06)];
        assert_eq!(collision_of(&w, &Vec3::new(3.0, 3.0, 2.0), r, others), Some(Hit::Vehicle(2)));
        assert_eq!(collision_of(&w, &Vec3::new(3.0, 3.0, 2.0), r, [(2usize, Vec3::new(3.2, 3.0, 2.0), 0.06)]), None);
    }

    proptest::proptest! {
        // Issue #16: checking only the cylinders near where the vehicle was gives the same
        // hit as checking all of them, for any displacement under the margin.
        #[test]
        fn the_nearby_cylinders_give_the_same_hit_as_all_of_them(
            cyl in proptest::collection::vec((-5.0..5.0f64, -5.0..5.0f64, 0.05..1.0f64, 0.5..4.0f64), 0..30),
            p in (-5.0..5.0f64, -5.0..5.0f64, 0.2..3.5f64),
            d in (-0.249..0.249f64, -0.249..0.249f64, -1.0..1.0f64),
        ) {
            let cylinders = cyl.iter().map(|&(x_m, y_m, radius_m, height_m)| Cylinder { x_m, y_m, radius_m, height_m }).collect();
            let w = World::new("t", vec![], cylinders);
            let (p0, r) = (Vec3::new(p.0, p.1, p.2), 0.06);
            let mut near = Vec::new();
            near_cylinders(&w, &p0, r, 0.25, &mut near);
            let q = p0 + Vec3::new(d.0 * std::f64::consts::FRAC_1_SQRT_2, d.1 * std::f64::consts::FRAC_1_SQRT_2, d.2);
            let none = std::iter::empty();
            proptest::prop_assert_eq!(collision_among(&w, &q, r, near.iter().copied(), none.clone()), collision_of(&w, &q, r, none));
        }
    }
}
