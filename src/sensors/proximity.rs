//! Ideal proximity: the closest point of each obstacle within the sensing range d.

use crate::math::{Vec3, surely_beyond};
use crate::world::{Shape, World};

/// Which obstacle a reading is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObstacleId {
    /// Cylinder index in the world.
    Cylinder(usize),
    /// Box index in the world.
    Box(usize),
    /// Prism index in the world (its nearest point).
    Prism(usize),
    /// Another near face or corner of a prism with a reflex corner (its index, the part of
    /// [`Prism::local_nearest`](crate::world::Prism::local_nearest)): in the notch of an L
    /// both faces are seen, as a range sensor sees them.
    PrismPart(usize, usize),
    /// Vehicle index in the world.
    Vehicle(usize),
    /// The k-th obstacle clustered from a scan (not stable from one scan to the next).
    Sensed(usize),
}

/// Another vehicle as the sensors see it: a vertical circle in the horizontal plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vehicle2d {
    /// Vehicle index in the world.
    pub index: usize,
    /// Its position, world frame (m).
    pub position_m: Vec3,
    /// Its collision radius (m).
    pub radius_m: f64,
}

/// One obstacle within range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProximityReading {
    /// The obstacle.
    pub id: ObstacleId,
    /// o_i: its closest point, world frame, at the sensing vehicle's height (m).
    pub closest_point_m: Vec3,
    /// d_i: horizontal distance from the vehicle to o_i (m); 0 when inside.
    pub horizontal_distance_m: f64,
    /// Radius of curvature of the obstacle's surface at o_i (m): the cylinder's radius, the
    /// other vehicle's collision radius; `f64::INFINITY` for a flat or unknown surface.
    /// Only the analytic target velocity (the Hessian of Eq. 22) needs it.
    pub surface_radius_m: f64,
}

fn reading(id: ObstacleId, p: &Vec3, cx: f64, cy: f64, radius: f64) -> ProximityReading {
    let (dx, dy) = (p.x - cx, p.y - cy);
    let r = dx.hypot(dy);
    let (ux, uy) = if r > 0.0 { (dx / r, dy / r) } else { (1.0, 0.0) };
    let on_surface = Vec3::new(cx + radius * ux, cy + radius * uy, p.z);
    if r <= radius {
        // Inside: the vehicle is on (in) the obstacle; report it at distance 0.
        return ProximityReading {
            id,
            closest_point_m: Vec3::new(p.x, p.y, p.z),
            horizontal_distance_m: 0.0,
            surface_radius_m: radius,
        };
    }
    ProximityReading { id, closest_point_m: on_surface, horizontal_distance_m: r - radius, surface_radius_m: radius }
}

/// Reading `r`, taken by a vehicle at `from`, as a vehicle at `to` nearby would take it: an
/// obstacle of known surface radius (a cylinder, another vehicle) as the circle it is; one
/// of unknown shape (a closest point only) as the plane through its closest point facing
/// `from` — no farther than any convex obstacle with that closest point, so the distance is
/// never overstated. A reading taken from inside the obstacle (distance 0) has no direction
/// and is kept as it is. Used where the controller flies a model a little apart from the
/// vehicle (`fieldpilot bridge --output position`).
pub fn seen_from(r: &ProximityReading, from: &Vec3, to: &Vec3) -> ProximityReading {
    let (dx, dy) = (from.x - r.closest_point_m.x, from.y - r.closest_point_m.y);
    let d = dx.hypot(dy);
    if r.horizontal_distance_m <= 0.0 || d <= 0.0 {
        return *r;
    }
    let (ux, uy) = (dx / d, dy / d);
    if r.surface_radius_m.is_finite() {
        let (cx, cy) = (r.closest_point_m.x - ux * r.surface_radius_m, r.closest_point_m.y - uy * r.surface_radius_m);
        return reading(r.id, to, cx, cy, r.surface_radius_m);
    }
    let along = (to.x - r.closest_point_m.x) * ux + (to.y - r.closest_point_m.y) * uy;
    let dist = along.max(0.0);
    ProximityReading {
        id: r.id,
        closest_point_m: Vec3::new(to.x - ux * dist, to.y - uy * dist, to.z),
        horizontal_distance_m: dist,
        surface_radius_m: r.surface_radius_m,
    }
}

/// A reading `r` of an obstacle taken by a vehicle whose true state is `truth`, placed in the
/// world by a vehicle that believes it is at `est`: the sensor measures the obstacle relative
/// to its true pose (body frame), and the controller puts that measurement where its estimate
/// says it is — the relative vector is turned by the attitude error and moved with the
/// position error. The distance measured is the same.
pub fn seen_by_estimate(
    r: &ProximityReading,
    truth: &crate::vehicle::RigidBodyState,
    est: &crate::vehicle::RigidBodyState,
) -> ProximityReading {
    let rel = r.closest_point_m - truth.position_m;
    let turned = est.attitude * (truth.attitude.inverse() * rel);
    let mut o = est.position_m + turned;
    o.z = est.position_m.z;
    ProximityReading { closest_point_m: o, ..*r }
}

/// `r` (a reading taken at `at`) as if the obstacle were `by_m` nearer: its surface moved
/// towards `at` by `by_m` (a circle's radius grows by it). For a controller flying a model
/// that the vehicle follows within `by_m`: whatever clearance the model keeps, the vehicle
/// keeps less by at most that much. A reading already at distance 0 is kept as it is.
pub fn nearer_by(r: &ProximityReading, at: &Vec3, by_m: f64) -> ProximityReading {
    let d = r.horizontal_distance_m;
    if d <= 0.0 || by_m <= 0.0 {
        return *r;
    }
    let dist = (d - by_m).max(0.0);
    let k = dist / d;
    ProximityReading {
        id: r.id,
        closest_point_m: Vec3::new(
            at.x + (r.closest_point_m.x - at.x) * k,
            at.y + (r.closest_point_m.y - at.y) * k,
            r.closest_point_m.z,
        ),
        horizontal_distance_m: dist,
        surface_radius_m: r.surface_radius_m + (d - dist),
    }
}

/// Readings for the vehicle at `p`: every cylinder, box and prism (whose height span covers
/// `p.z`) and every other vehicle whose closest point is within `range_m` horizontally —
/// cylinders, boxes, prisms, then vehicles, each in world order. Clears `out` first, so a
/// caller can reuse the buffer on every control step. A box's or prism's reading is the
/// exact closest point of its footprint (`surface_radius_m` ∞ on a face, 0 at a corner).
pub fn ideal_proximity(world: &World, p: &Vec3, others: &[Vehicle2d], range_m: f64, out: &mut Vec<ProximityReading>) {
    out.clear();
    let floor = world.room.floor_m;
    for (i, c) in world.cylinders.iter().enumerate() {
        if p.z > floor + c.height_m || p.z < floor || surely_beyond(p.x - c.x_m, p.y - c.y_m, c.radius_m + range_m) {
            continue;
        }
        let r = reading(ObstacleId::Cylinder(i), p, c.x_m, c.y_m, c.radius_m);
        if r.horizontal_distance_m <= range_m {
            out.push(r);
        }
    }
    let nb = world.boxes.len();
    for (k, s) in world.shapes().enumerate() {
        let (lo, hi) = s.z_span(floor);
        let (c, reach) = s.bounding_circle();
        if p.z > hi || p.z < lo || surely_beyond(p.x - c[0], p.y - c[1], reach + range_m) {
            continue;
        }
        let id = if k < nb { ObstacleId::Box(k) } else { ObstacleId::Prism(k - nb) };
        let n = s.nearest(p.x, p.y);
        let r = if n.signed_m <= 0.0 {
            ProximityReading { id, closest_point_m: *p, horizontal_distance_m: 0.0, surface_radius_m: f64::INFINITY }
        } else {
            ProximityReading {
                id,
                closest_point_m: Vec3::new(n.point[0], n.point[1], p.z),
                horizontal_distance_m: n.signed_m,
                surface_radius_m: n.surface_radius_m,
            }
        };
        if r.horizontal_distance_m <= range_m {
            out.push(r);
        }
        if let Shape::Prism(pr) = s
            && n.signed_m > 0.0
            && !pr.is_convex()
        {
            pr.local_nearest(p.x, p.y, range_m, |part, m| {
                let same = (m.point[0] - n.point[0]).abs() < 1e-9 && (m.point[1] - n.point[1]).abs() < 1e-9;
                if !same {
                    out.push(ProximityReading {
                        id: ObstacleId::PrismPart(k - nb, part),
                        closest_point_m: Vec3::new(m.point[0], m.point[1], p.z),
                        horizontal_distance_m: m.signed_m,
                        surface_radius_m: m.surface_radius_m,
                    });
                }
            });
        }
    }
    for o in others {
        if surely_beyond(p.x - o.position_m.x, p.y - o.position_m.y, o.radius_m + range_m) {
            continue;
        }
        let r = reading(ObstacleId::Vehicle(o.index), p, o.position_m.x, o.position_m.y, o.radius_m);
        if r.horizontal_distance_m <= range_m {
            out.push(r);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::Cylinder;

    #[test]
    fn a_reading_seen_from_nearby_is_the_same_circle_or_a_plane_never_farther() {
        let w = World::new("t", vec![], vec![Cylinder { x_m: 0.0, y_m: 0.0, radius_m: 0.3, height_m: 5.0 }]);
        let from = Vec3::new(1.0, 0.2, 1.5);
        let mut here = Vec::new();
        ideal_proximity(&w, &from, &[], 3.0, &mut here);
        for to in [Vec3::new(1.2, -0.3, 1.6), Vec3::new(0.6, 0.5, 1.5), Vec3::new(-0.8, 0.6, 1.5)] {
            let mut there = Vec::new();
            ideal_proximity(&w, &to, &[], 3.0, &mut there);
            let circle = seen_from(&here[0], &from, &to);
            assert!((circle.horizontal_distance_m - there[0].horizontal_distance_m).abs() < 1e-12);
            assert!((circle.closest_point_m - there[0].closest_point_m).norm() < 1e-12);
            let unknown = ProximityReading { surface_radius_m: f64::INFINITY, ..here[0] };
            let plane = seen_from(&unknown, &from, &to);
            assert!(plane.horizontal_distance_m <= there[0].horizontal_distance_m + 1e-12);
            assert!(plane.horizontal_distance_m >= 0.0 && plane.closest_point_m.z == to.z);
        }
        // From where it was taken: unchanged.
        let same = seen_from(&here[0], &from, &from);
        assert!((same.horizontal_distance_m - here[0].horizontal_distance_m).abs() < 1e-12);
    }

    #[test]
    fn a_reading_made_nearer_is_the_inflated_circle() {
        let w = World::new("t", vec![], vec![Cylinder { x_m: 0.0, y_m: 0.0, radius_m: 0.3, height_m: 5.0 }]);
        let inflated = World::new("t", vec![], vec![Cylinder { x_m: 0.0, y_m: 0.0, radius_m: 0.5, height_m: 5.0 }]);
        let at = Vec3::new(1.0, 0.2, 1.5);
        let (mut r, mut big) = (Vec::new(), Vec::new());
        ideal_proximity(&w, &at, &[], 3.0, &mut r);
        ideal_proximity(&inflated, &at, &[], 3.0, &mut big);
        let n = nearer_by(&r[0], &at, 0.2);
        assert!((n.horizontal_distance_m - big[0].horizontal_distance_m).abs() < 1e-12);
        assert!((n.closest_point_m - big[0].closest_point_m).norm() < 1e-12);
        assert!((n.surface_radius_m - 0.5).abs() < 1e-12);
        // Never nearer than touching; nothing for nothing.
        assert_eq!(nearer_by(&r[0], &at, 5.0).horizontal_distance_m, 0.0);
        assert_eq!(nearer_by(&r[0], &at, 0.0), r[0]);
    }

    #[test]
    fn boxes_and_prisms_read_their_exact_closest_points_at_the_vehicles_height() {
        use crate::world::{ObstacleBox, Prism};
        let mut w = World::new("t", vec![], vec![Cylinder { x_m: 4.0, y_m: 0.0, radius_m: 0.5, height_m: 5.0 }]);
        // A wall 1 m to the north, a crate below the flight height, an L-building to the west.
        w.boxes.push(ObstacleBox::wall([-3.0, 1.0], [3.0, 1.0], 0.2, 0.0, 5.0));
        w.boxes.push(ObstacleBox::new([0.0, -0.5, 0.3], [0.4, 0.4, 0.6], 0.0));
        w.prisms.push(Prism::new(
            vec![[-2.0, -1.0], [-1.5, -1.0], [-1.5, 0.0], [-1.0, 0.0], [-1.0, 0.5], [-2.0, 0.5]],
            3.0,
        ));
        let p = Vec3::new(0.0, 0.0, 2.0);
        let mut out = Vec::new();
        ideal_proximity(&w, &p, &[], 2.0, &mut out);
        let ids: Vec<ObstacleId> = out.iter().map(|r| r.id).collect();
        assert_eq!(ids, [ObstacleId::Box(0), ObstacleId::Prism(0)], "the crate is below, the cylinder out of range");
        assert!((out[0].horizontal_distance_m - 0.9).abs() < 1e-12 && out[0].surface_radius_m.is_infinite());
        assert!((out[0].closest_point_m - Vec3::new(0.0, 0.9, 2.0)).norm() < 1e-12);
        // The building's nearest point is its inner corner edge x = -1 (a face).
        assert!((out[1].horizontal_distance_m - 1.0).abs() < 1e-12, "{:?}", out[1]);
        // In the building's notch (its reflex corner (-1.5, 0)), both faces are read: the
        // nearest as the prism, the other as its part, each at its foot.
        ideal_proximity(&w, &Vec3::new(-1.3, -0.3, 2.0), &[], 2.0, &mut out);
        let mut faces: Vec<(ObstacleId, f64)> = out
            .iter()
            .filter(|r| matches!(r.id, ObstacleId::Prism(0) | ObstacleId::PrismPart(0, _)))
            .map(|r| (r.id, r.horizontal_distance_m))
            .collect();
        faces.sort_by(|a, b| a.1.total_cmp(&b.1));
        assert_eq!(faces.len(), 2, "{out:?}");
        assert!(matches!(faces[0].0, ObstacleId::Prism(0)) && matches!(faces[1].0, ObstacleId::PrismPart(0, _)));
        assert!((faces[0].1 - 0.2).abs() < 1e-12 && (faces[1].1 - 0.3).abs() < 1e-12, "{faces:?}");
        // Low enough, the crate is seen: its east face, 0.3 m away.
        ideal_proximity(&w, &Vec3::new(0.5, -0.5, 0.4), &[], 2.0, &mut out);
        let crate_reading = out.iter().find(|r| r.id == ObstacleId::Box(1)).unwrap();
        assert!((crate_reading.horizontal_distance_m - 0.3).abs() < 1e-12);
        // Inside a shape: distance 0 at the vehicle.
        ideal_proximity(&w, &Vec3::new(0.0, 1.05, 2.0), &[], 2.0, &mut out);
        assert_eq!(out[0].horizontal_distance_m, 0.0);
        assert_eq!(
            crate::world::collision_of(&w, &Vec3::new(0.0, 0.85, 2.0), 0.06, std::iter::empty()),
            Some(crate::world::Hit::Box(0))
        );
        assert_eq!(crate::world::collision_of(&w, &Vec3::new(0.0, 0.83, 2.0), 0.06, std::iter::empty()), None);
        assert_eq!(
            crate::world::collision_of(&w, &Vec3::new(-1.04, 0.2, 2.9), 0.06, std::iter::empty()),
            Some(crate::world::Hit::Prism(0))
        );
        assert_eq!(
            crate::world::collision_of(&w, &Vec3::new(-1.5, 0.2, 3.07), 0.06, std::iter::empty()),
            None,
            "above it"
        );
    }

    #[test]
    fn closest_points_and_range() {
        let w = World::new(
            "t",
            vec![],
            vec![
                Cylinder { x_m: 2.0, y_m: 0.0, radius_m: 1.0, height_m: 5.0 },
                Cylinder { x_m: -4.0, y_m: 0.0, radius_m: 1.0, height_m: 5.0 },
            ],
        );
        let others = [Vehicle2d { index: 1, position_m: Vec3::new(0.0, 1.5, 3.0), radius_m: 0.06 }];
        let mut out = Vec::new();
        ideal_proximity(&w, &Vec3::new(0.0, 0.0, 2.0), &others, 2.0, &mut out);
        assert_eq!(out.len(), 2, "{out:?}");
        assert_eq!(out[0].id, ObstacleId::Cylinder(0));
        assert!((out[0].horizontal_distance_m - 1.0).abs() < 1e-12);
        assert!((out[0].closest_point_m - Vec3::new(1.0, 0.0, 2.0)).norm() < 1e-12);
        assert_eq!(out[1].id, ObstacleId::Vehicle(1));
        assert!((out[1].horizontal_distance_m - 1.44).abs() < 1e-12);
        // Cylinder 1 is 3 m away: out of the 2 m range.
        ideal_proximity(&w, &Vec3::new(0.0, 0.0, 2.0), &others, 3.0, &mut out);
        assert_eq!(out.len(), 3);
    }
}
