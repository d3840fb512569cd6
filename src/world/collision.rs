//! Collision of a vehicle's collision sphere with the floor, the ceiling, the cylinders
//! and the other vehicles.

use super::{Cylinder, World};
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
    /// Vehicle with this index in the world file.
    Vehicle(usize),
}

impl std::fmt::Display for Hit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Floor => write!(f, "floor"),
            Self::Ceiling => write!(f, "ceiling"),
            Self::Cylinder(i) => write!(f, "cylinder {i}"),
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

/// The first thing (in the order floor, ceiling, cylinders, vehicles) that the sphere of
/// radius `radius_m` at `p` touches or overlaps, or `None`. `others` are the positions of
/// the other vehicles with their indices and collision radii; a vehicle never hits itself.
pub fn collision_of(
    world: &World,
    p: &Vec3,
    radius_m: f64,
    others: impl IntoIterator<Item = (usize, Vec3, f64)>,
) -> Option<Hit> {
    if p.z - radius_m <= world.room.floor_m {
        return Some(Hit::Floor);
    }
    if p.z + radius_m >= world.room.ceiling_m {
        return Some(Hit::Ceiling);
    }
    for (i, c) in world.cylinders.iter().enumerate() {
        // Horizontally out of reach: no hit whatever the height (the distance is at least
        // the horizontal clearance).
        if surely_beyond(p.x - c.x_m, p.y - c.y_m, c.radius_m + radius_m) {
            continue;
        }
        if distance_to_cylinder(p, c, world.room.floor_m) <= radius_m {
            return Some(Hit::Cylinder(i));
        }
    }
    for (j, q, r) in others {
        if (p - q).norm() <= radius_m + r {
            return Some(Hit::Vehicle(j));
        }
    }
    None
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
}
