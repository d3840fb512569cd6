//! The paper's global-planning baseline (§5.3.4, Table 6): A* over 0.2 m voxels of a map
//! known in advance, flown by the SE(3) controller.
//!
//! Choices the paper leaves open, stated here and beside Table 6: voxels are blocked when
//! their centre is within the vehicle's collision radius plus `inflation_m` of a cylinder
//! (horizontally), of a box or prism (in 3-D) or of the floor/ceiling; moves go to the 26 neighbours with Euclidean
//! cost and an admissible octile heuristic; the SE(3) reference runs along the voxel-centre
//! path at a constant `speed_mps` with velocity feed-forward (no smoothing, so the path is
//! the staircase of voxel centres the paper describes).

use crate::control::{Controller, PositionTarget, Se3Controller};
use crate::math::Vec3;
use crate::vehicle::{MotorCommand, RigidBodyState};
use crate::world::World;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// A voxel map of a world.
#[derive(Debug, Clone)]
pub struct VoxelGrid {
    origin_m: Vec3,
    voxel_m: f64,
    dims: [usize; 3],
    blocked: Vec<bool>,
}

/// Planner settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerParams {
    /// Voxel edge (m). Paper: 0.2.
    pub voxel_m: f64,
    /// Clearance kept beyond the vehicle's collision radius (m). Default 0.15 m (the path
    /// passes no closer than 0.21 m to a cylinder surface with the CF2X radius of 0.06 m).
    pub inflation_m: f64,
    /// Reference speed along the path (m/s). Default 0.5 m/s (the paper gives none).
    pub speed_mps: f64,
    /// Free space kept around the world's cylinders, starts and targets (m). Default 1.5.
    pub margin_m: f64,
}

impl Default for PlannerParams {
    fn default() -> Self {
        Self { voxel_m: 0.2, inflation_m: 0.15, speed_mps: 0.5, margin_m: 1.5 }
    }
}

impl VoxelGrid {
    /// Voxelises `world` around its cylinders, starts and targets; `radius_m` is the
    /// vehicle's collision radius.
    pub fn from_world(world: &World, radius_m: f64, p: &PlannerParams) -> Self {
        let (mut lo, mut hi) = (Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY));
        for c in &world.cylinders {
            lo = lo.inf(&Vec3::new(c.x_m - c.radius_m, c.y_m - c.radius_m, 0.0));
            hi = hi.sup(&Vec3::new(c.x_m + c.radius_m, c.y_m + c.radius_m, 0.0));
        }
        for sh in world.shapes() {
            for c in sh.footprint() {
                lo = lo.inf(&Vec3::new(c[0], c[1], 0.0));
                hi = hi.sup(&Vec3::new(c[0], c[1], 0.0));
            }
        }
        for v in &world.vehicles {
            for q in [v.start_m, v.target_m] {
                lo = lo.inf(&Vec3::new(q[0], q[1], 0.0));
                hi = hi.sup(&Vec3::new(q[0], q[1], 0.0));
            }
        }
        let floor = world.room.floor_m;
        // Open sky: the grid ends a margin above the highest start, target or cylinder.
        let ceiling = if world.room.has_ceiling() {
            world.room.ceiling_m
        } else {
            let top = world.vehicles.iter().flat_map(|v| [v.start_m[2], v.target_m[2]]);
            let top = top.chain(world.cylinders.iter().map(|c| floor + c.height_m));
            let top = top.chain(world.shapes().map(|s| s.z_span(floor).1)).fold(floor, f64::max);
            top + p.margin_m + radius_m + p.inflation_m
        };
        let origin_m = Vec3::new(lo.x - p.margin_m, lo.y - p.margin_m, floor);
        let extent = Vec3::new(hi.x - lo.x + 2.0 * p.margin_m, hi.y - lo.y + 2.0 * p.margin_m, ceiling - floor);
        let n = |e: f64| ((e / p.voxel_m).ceil() as usize).max(1);
        let dims = [n(extent.x), n(extent.y), n(extent.z)];
        let keep = radius_m + p.inflation_m;
        let mut g = Self { origin_m, voxel_m: p.voxel_m, dims, blocked: vec![false; dims[0] * dims[1] * dims[2]] };
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    let c = g.centre([i, j, k]);
                    let out_of_room = c.z < floor + keep || c.z > ceiling - keep;
                    let in_cylinder = world.cylinders.iter().any(|cy| {
                        c.z <= floor + cy.height_m + keep && (c.x - cy.x_m).hypot(c.y - cy.y_m) < cy.radius_m + keep
                    });
                    let in_shape = || world.shapes().any(|s| s.distance_3d(&c, floor) < keep);
                    let idx = g.index([i, j, k]);
                    g.blocked[idx] = out_of_room || in_cylinder || in_shape();
                }
            }
        }
        g
    }

    fn index(&self, v: [usize; 3]) -> usize {
        (v[2] * self.dims[1] + v[1]) * self.dims[0] + v[0]
    }

    fn coords(&self, idx: usize) -> [usize; 3] {
        let i = idx % self.dims[0];
        let j = (idx / self.dims[0]) % self.dims[1];
        [i, j, idx / (self.dims[0] * self.dims[1])]
    }

    /// Centre of voxel `v` (m).
    pub fn centre(&self, v: [usize; 3]) -> Vec3 {
        self.origin_m + Vec3::new(v[0] as f64 + 0.5, v[1] as f64 + 0.5, v[2] as f64 + 0.5) * self.voxel_m
    }

    /// The voxel containing `p`, if inside the grid.
    pub fn voxel_of(&self, p: &Vec3) -> Option<[usize; 3]> {
        let q = (p - self.origin_m) / self.voxel_m;
        let ok = |x: f64, n: usize| x >= 0.0 && (x as usize) < n;
        (ok(q.x, self.dims[0]) && ok(q.y, self.dims[1]) && ok(q.z, self.dims[2]))
            .then(|| [q.x as usize, q.y as usize, q.z as usize])
    }

    /// True when voxel `v` is blocked.
    pub fn is_blocked(&self, v: [usize; 3]) -> bool {
        self.blocked[self.index(v)]
    }

    /// Grid size in voxels.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }
}

/// Cost units: 1000 per voxel edge, so costs are exact integers and ties break the same way
/// on every machine.
fn step_cost(d: [i64; 3]) -> u64 {
    match d.iter().filter(|x| **x != 0).count() {
        1 => 1000,
        2 => 1414,
        _ => 1732,
    }
}

fn octile(a: [usize; 3], b: [usize; 3]) -> u64 {
    let mut d = [0u64; 3];
    for k in 0..3 {
        d[k] = a[k].abs_diff(b[k]) as u64;
    }
    d.sort_unstable();
    // d0 ≤ d1 ≤ d2: d0 diagonal-3 moves, (d1 − d0) diagonal-2, (d2 − d1) straight.
    1732 * d[0] + 1414 * (d[1] - d[0]) + 1000 * (d[2] - d[1])
}

/// A* from `start` to `goal` over the free voxels; returns `[start, voxel centres…, goal]`,
/// or `None` when either end is outside the grid or blocked, or no path exists.
pub fn astar(grid: &VoxelGrid, start: &Vec3, goal: &Vec3) -> Option<Vec<Vec3>> {
    let s = grid.voxel_of(start)?;
    let g = grid.voxel_of(goal)?;
    if grid.is_blocked(s) || grid.is_blocked(g) {
        return None;
    }
    let n = grid.blocked.len();
    let mut cost = vec![u64::MAX; n];
    let mut parent = vec![usize::MAX; n];
    let mut open = BinaryHeap::new();
    let (si, gi) = (grid.index(s), grid.index(g));
    cost[si] = 0;
    open.push(Reverse((octile(s, g), si)));
    while let Some(Reverse((f, u))) = open.pop() {
        if u == gi {
            break;
        }
        let cu = grid.coords(u);
        if f > cost[u] + octile(cu, g) {
            continue; // stale entry
        }
        for dz in -1i64..=1 {
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    if dx == 0 && dy == 0 && dz == 0 {
                        continue;
                    }
                    let v = [cu[0] as i64 + dx, cu[1] as i64 + dy, cu[2] as i64 + dz];
                    if v.iter().zip(grid.dims).any(|(x, d)| *x < 0 || *x >= d as i64) {
                        continue;
                    }
                    let v = [v[0] as usize, v[1] as usize, v[2] as usize];
                    let vi = grid.index(v);
                    if grid.blocked[vi] {
                        continue;
                    }
                    let c = cost[u] + step_cost([dx, dy, dz]);
                    if c < cost[vi] {
                        cost[vi] = c;
                        parent[vi] = u;
                        open.push(Reverse((c + octile(v, g), vi)));
                    }
                }
            }
        }
    }
    if cost[gi] == u64::MAX {
        return None;
    }
    let mut cells = vec![gi];
    while let Some(&last) = cells.last() {
        if last == si {
            break;
        }
        cells.push(parent[last]);
    }
    cells.reverse();
    let mut path = vec![*start];
    // The first and last voxels' centres are replaced by the exact start and goal.
    path.extend(cells.iter().skip(1).take(cells.len().saturating_sub(2)).map(|&c| grid.centre(grid.coords(c))));
    path.push(*goal);
    Some(path)
}

/// SE(3) tracking of a planned path at constant speed.
#[derive(Debug, Clone)]
pub struct PathFollower {
    se3: Se3Controller,
    path: Vec<Vec3>,
    arc: Vec<f64>,
    speed_mps: f64,
    time_s: f64,
}

impl PathFollower {
    /// Follows `path` (at least one point) at `speed_mps`.
    pub fn new(se3: Se3Controller, path: Vec<Vec3>, speed_mps: f64) -> Self {
        let mut arc = vec![0.0];
        for w in path.windows(2) {
            let last = arc.last().copied().unwrap_or(0.0);
            arc.push(last + (w[1] - w[0]).norm());
        }
        Self { se3, path, arc, speed_mps, time_s: 0.0 }
    }

    /// Reference position and velocity at arc length `s`.
    fn reference(&self, s: f64) -> (Vec3, Vec3) {
        let total = self.arc.last().copied().unwrap_or(0.0);
        if s >= total || self.path.len() < 2 {
            return (self.path.last().copied().unwrap_or_else(Vec3::zeros), Vec3::zeros());
        }
        let k = self.arc.partition_point(|a| *a <= s).clamp(1, self.path.len() - 1);
        let (a, b) = (self.path[k - 1], self.path[k]);
        let len = self.arc[k] - self.arc[k - 1];
        let u = if len > 0.0 { (s - self.arc[k - 1]) / len } else { 1.0 };
        let dir = if len > 0.0 { (b - a) / len } else { Vec3::zeros() };
        (a + (b - a) * u, dir * self.speed_mps)
    }

    /// Path length (m).
    pub fn length_m(&self) -> f64 {
        self.arc.last().copied().unwrap_or(0.0)
    }
}

impl Controller for PathFollower {
    fn update(&mut self, s: &RigidBodyState, target: &PositionTarget, dt: f64) -> MotorCommand {
        let (position_m, velocity_mps) = self.reference(self.speed_mps * self.time_s);
        self.time_s += dt;
        self.se3.update(s, &PositionTarget { position_m, velocity_mps, yaw_rad: target.yaw_rad }, dt)
    }

    fn reset(&mut self) {
        self.time_s = 0.0;
        self.se3.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{Cylinder, VehicleSpec};

    fn world(cylinders: Vec<Cylinder>) -> World {
        let v = VehicleSpec {
            name: "a".into(),
            start_m: [0.0, 3.0, 2.5],
            start_yaw_rad: 0.0,
            target_m: [0.0, -3.0, 2.5],
            target_yaw_rad: 0.0,
        };
        World::new("t", vec![v], cylinders)
    }

    #[test]
    fn straight_line_in_free_space_and_a_detour_round_a_cylinder() {
        let p = PlannerParams::default();
        let (a, b) = (Vec3::new(0.0, 3.0, 2.5), Vec3::new(0.0, -3.0, 2.5));
        let free = VoxelGrid::from_world(&world(vec![]), 0.06, &p);
        let path = astar(&free, &a, &b).unwrap();
        let len: f64 = path.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        assert!(len < 6.0 + 2.0 * 0.2, "nearly straight: {len}");
        let c = Cylinder { x_m: 0.0, y_m: 0.0, radius_m: 1.0, height_m: 5.0 };
        let g = VoxelGrid::from_world(&world(vec![c]), 0.06, &p);
        let path = astar(&g, &a, &b).unwrap();
        for q in &path {
            assert!(q.xy().norm() >= 1.0 + 0.06 + 0.15 - 1e-9 || (q - a).norm() < 1e-9 || (q - b).norm() < 1e-9);
        }
        let len: f64 = path.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        // The shortest detour round a 1.21 m keep-out circle: 2·√(3² − 1.21²) + 1.21·(π − 2 acos(1.21/3)).
        let r: f64 = 1.21;
        let best = 2.0 * (9.0 - r * r).sqrt() + r * (std::f64::consts::PI - 2.0 * (r / 3.0).acos());
        // 26-neighbour moves are at most 8 % longer than straight ones, plus the voxel steps.
        assert!(len >= best - 1e-6 && len < best * 1.15, "{len} vs {best}");
        // Blocked ends: no path.
        assert!(astar(&g, &Vec3::zeros(), &b).is_none());
    }

    #[test]
    fn a_wall_with_a_door_is_passed_through_the_door() {
        // GIVEN a wall across the way (y = 0, x from -6 to 6) with a 1.2 m door at x = 1.5..2.7
        let mut w = world(vec![]);
        w.boxes.push(crate::world::ObstacleBox::wall([-6.0, 0.0], [1.5, 0.0], 0.2, 0.0, 5.0));
        w.boxes.push(crate::world::ObstacleBox::wall([2.7, 0.0], [6.0, 0.0], 0.2, 0.0, 5.0));
        let p = PlannerParams::default();
        let g = VoxelGrid::from_world(&w, 0.06, &p);
        // WHEN A* plans from one side to the other
        let path = astar(&g, &Vec3::new(0.0, 3.0, 2.5), &Vec3::new(0.0, -3.0, 2.5)).unwrap();
        // THEN it crosses the wall's line inside the door, clear of both posts
        let crossing = path.windows(2).find(|q| q[0].y >= 0.0 && q[1].y < 0.0).unwrap()[0];
        assert!(crossing.x > 1.5 + 0.2 && crossing.x < 2.7 - 0.2, "through the door: {crossing:?}");
        for q in &path {
            let d = w.shapes().map(|s| s.distance_3d(q, 0.0)).fold(f64::INFINITY, f64::min);
            assert!(d >= 0.06 + 0.15 - 1e-9, "{q:?} is {d} m from the wall");
        }
    }

    #[test]
    fn the_follower_runs_the_reference_at_constant_speed() {
        let se3 = Se3Controller::new(crate::vehicle::Quadrotor::new(crate::vehicle::VehicleParams::cf2x()));
        let f = PathFollower::new(se3, vec![Vec3::zeros(), Vec3::new(1.0, 0.0, 0.0), Vec3::new(1.0, 1.0, 0.0)], 0.5);
        assert!((f.length_m() - 2.0).abs() < 1e-12);
        let (p, v) = f.reference(1.5);
        assert!((p - Vec3::new(1.0, 0.5, 0.0)).norm() < 1e-12 && (v - Vec3::new(0.0, 0.5, 0.0)).norm() < 1e-12);
        assert_eq!(f.reference(5.0), (Vec3::new(1.0, 1.0, 0.0), Vec3::zeros()));
    }
}
