//! From a scan to obstacles: adjacent sectors with continuous ranges are one obstacle, and
//! each obstacle is reported by its closest return — the reading the APF layer takes from
//! the ideal model, so the same controller runs on OBSTACLE_DISTANCE data (§4.3 uses the
//! closest point o_i of each obstacle).
//!
//! A sector's return is placed at the sector's centre direction (the true direction is
//! within ± increment/2 of it). The surface radius of a sensed obstacle is unknown
//! (`f64::INFINITY`), so the analytic target velocity keeps only its radial term.

use super::proximity::{ObstacleId, ProximityReading};
use super::scan::Scan;
use crate::math::Vec3;

/// Clustering settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClusterParams {
    /// Adjacent returns whose ranges differ by more than this are different obstacles (m).
    /// Default 0.3 m: at 2 m a 5° sector spans 0.17 m, so one convex obstacle never jumps
    /// that much between neighbours, while a vehicle in front of a cylinder usually does.
    pub max_jump_m: f64,
}

impl Default for ClusterParams {
    fn default() -> Self {
        Self { max_jump_m: 0.3 }
    }
}

/// Number of sectors that close a full circle, if the scan is a full ring.
fn ring_len(scan: &Scan) -> Option<usize> {
    let n = 360.0 / scan.increment_deg;
    let k = n.round();
    ((n - k).abs() < 1e-6 && k >= 2.0 && k <= scan.distances_cm.len() as f64).then_some(k as usize)
}

/// Clusters `scan`, taken at `p` with heading `yaw_rad` (world, counter-clockwise from +x),
/// into one reading per obstacle, closest return first in each; readings farther than
/// `range_m` are left out. `out` is cleared first. Obstacle ids are `Sensed(k)` in scan
/// order (they are not stable across scans).
pub fn scan_obstacles(
    scan: &Scan,
    p: &Vec3,
    yaw_rad: f64,
    params: &ClusterParams,
    range_m: f64,
    out: &mut Vec<ProximityReading>,
) {
    out.clear();
    let ring = ring_len(scan);
    let n = ring.unwrap_or(scan.distances_cm.len());
    let r: Vec<Option<f64>> = (0..n).map(|j| scan.range_m(j)).collect();
    // Start the walk just after a gap (or a jump) so a cluster never straddles the start.
    let joined = |a: usize, b: usize| match (r[a], r[b]) {
        (Some(x), Some(y)) => (x - y).abs() <= params.max_jump_m,
        _ => false,
    };
    let start = match ring {
        Some(_) => match (0..n).find(|&j| !joined((j + n - 1) % n, j)) {
            Some(j) => j,
            None if r[0].is_some() => {
                // One closed ring of returns: the vehicle is surrounded by one surface.
                let j = (0..n).min_by(|&a, &b| r[a].partial_cmp(&r[b]).unwrap_or(std::cmp::Ordering::Equal));
                push(scan, p, yaw_rad, j.unwrap_or(0) as f64, r[j.unwrap_or(0)].unwrap_or(0.0), range_m, out);
                return;
            }
            None => return,
        },
        None => 0,
    };
    // (walk position of the first closest return, of the last one tied with it, range):
    // returns are truncated to cm, so neighbours often tie; the middle of the tied run
    // is the best estimate of the closest direction.
    let mut best: Option<(usize, usize, f64)> = None;
    let at = |k: f64| start as f64 + k;
    for k in 0..n {
        let j = (start + k) % n;
        let prev = (j + n - 1) % n;
        let continues = k > 0 && (ring.is_some() || j > 0) && joined(prev, j);
        if !continues && let Some((a, b, br)) = best.take() {
            push(scan, p, yaw_rad, at(0.5 * (a + b) as f64), br, range_m, out);
        }
        if let Some(x) = r[j] {
            best = match best {
                Some((a, b, br)) if x == br && b + 1 == k => Some((a, k, br)),
                Some((a, b, br)) if x >= br => Some((a, b, br)),
                _ => Some((k, k, x)),
            };
        }
    }
    if let Some((a, b, br)) = best {
        push(scan, p, yaw_rad, at(0.5 * (a + b) as f64), br, range_m, out);
    }
}

/// Adds the reading at (possibly fractional) element index `j`.
fn push(scan: &Scan, p: &Vec3, yaw_rad: f64, j: f64, range: f64, range_m: f64, out: &mut Vec<ProximityReading>) {
    if range > range_m {
        return;
    }
    // Element j's centre: clockwise from the heading, so decreasing world angle.
    let theta = yaw_rad - (scan.angle_offset_deg + j * scan.increment_deg).to_radians();
    out.push(ProximityReading {
        id: ObstacleId::Sensed(out.len()),
        closest_point_m: Vec3::new(p.x + range * theta.cos(), p.y + range * theta.sin(), p.z),
        horizontal_distance_m: range,
        surface_radius_m: f64::INFINITY,
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::component_rng;
    use crate::sensors::{ScanConfig, Vehicle2d, ideal_proximity, scan};
    use crate::world::{Cylinder, World};

    fn cyl(x: f64, y: f64, r: f64) -> Cylinder {
        Cylinder { x_m: x, y_m: y, radius_m: r, height_m: 5.0 }
    }

    fn clusters(w: &World, p: &Vec3, yaw: f64, others: &[Vehicle2d]) -> Vec<ProximityReading> {
        let s = scan(w, p, yaw, others, &ScanConfig::default(), &mut component_rng(0, "t"));
        let mut out = Vec::new();
        scan_obstacles(&s, p, yaw, &ClusterParams::default(), 2.0, &mut out);
        out
    }

    #[test]
    fn one_reading_per_obstacle_near_the_ideal_closest_point() {
        // GIVEN two cylinders and another vehicle around the sensor, at several headings
        let w = World::new("t", vec![], vec![cyl(1.8, 0.0, 1.0), cyl(-1.2, 1.5, 0.9)]);
        let others = [Vehicle2d { index: 1, position_m: Vec3::new(0.2, -1.2, 2.5), radius_m: 0.06 }];
        let p = Vec3::new(0.0, 0.0, 2.5);
        let mut ideal = Vec::new();
        ideal_proximity(&w, &p, &others, 2.0, &mut ideal);
        for yaw in [0.0, 0.7, -2.0, 3.1] {
            // WHEN the scan is clustered
            let got = clusters(&w, &p, yaw, &others);
            // THEN there are three obstacles, each within a sector's error of the truth
            assert_eq!(got.len(), 3, "yaw {yaw}: {got:?}");
            for t in &ideal {
                let best =
                    got.iter().map(|g| (g.closest_point_m - t.closest_point_m).norm()).fold(f64::INFINITY, f64::min);
                // ±2.5° at ≤ 2 m is ≤ 0.09 m, plus the cm truncation.
                assert!(best < 0.1, "yaw {yaw}: {t:?} missed by {best}");
                let g = got.iter().find(|g| (g.closest_point_m - t.closest_point_m).norm() == best).unwrap();
                assert!(g.horizontal_distance_m <= t.horizontal_distance_m + 1e-9, "never farther than the truth");
            }
        }
    }

    #[test]
    fn an_obstacle_across_element_zero_is_one_cluster_and_an_empty_scan_none() {
        let w = World::new("t", vec![], vec![cyl(1.5, 0.0, 0.8)]);
        let p = Vec3::new(0.0, 0.0, 2.5);
        let got = clusters(&w, &p, 0.0, &[]);
        assert_eq!(got.len(), 1, "{got:?}");
        assert!((got[0].horizontal_distance_m - 0.7).abs() < 0.011);
        assert!((got[0].closest_point_m - Vec3::new(0.7, 0.0, 2.5)).norm() < 0.02);
        assert!(clusters(&World::new("t", vec![], vec![]), &p, 0.0, &[]).is_empty());
        // Surrounded by one ring of returns (inside a cylinder): one reading at the closest.
        let inside = World::new("t", vec![], vec![cyl(0.3, 0.0, 1.0)]);
        assert_eq!(clusters(&inside, &p, 0.0, &[]).len(), 1);
    }

    #[test]
    fn a_vehicle_in_front_of_a_cylinder_is_split_off_by_the_range_jump() {
        // The vehicle hides the middle of the cylinder: the scan sees the vehicle and the
        // cylinder's two visible flanks, three obstacles, the vehicle closest.
        let w = World::new("t", vec![], vec![cyl(2.5, 0.0, 1.0)]);
        let others = [Vehicle2d { index: 1, position_m: Vec3::new(0.6, 0.0, 2.5), radius_m: 0.06 }];
        let got = clusters(&w, &Vec3::new(0.0, 0.0, 2.5), 0.0, &others);
        assert_eq!(got.len(), 3, "{got:?}");
        let mut d: Vec<f64> = got.iter().map(|g| g.horizontal_distance_m).collect();
        d.sort_by(f64::total_cmp);
        assert!((d[0] - 0.54).abs() < 0.011 && d[1] > 1.5 && d[2] < 1.6, "{d:?}");
    }

    #[test]
    fn partial_scans_do_not_wrap() {
        // 36 sectors of 5° cover the front half only (−135° … +40° from the heading), the
        // rest are UNKNOWN: obstacles at both ends of the scan stay two obstacles.
        let w = World::new("t", vec![], vec![cyl(0.0, 1.6, 1.0), cyl(1.2, -1.2, 0.5)]);
        let cfg = ScanConfig { sectors: 36, angle_offset_deg: -135.0, ..ScanConfig::default() };
        let p = Vec3::new(0.0, 0.0, 2.5);
        let s = scan(&w, &p, 0.0, &[], &cfg, &mut component_rng(0, "t"));
        let mut out = Vec::new();
        scan_obstacles(&s, &p, 0.0, &ClusterParams::default(), 2.0, &mut out);
        assert_eq!(out.len(), 2, "{out:?}");
        assert!((out[0].closest_point_m - Vec3::new(0.0, 0.6, 2.5)).norm() < 0.03, "{out:?}");
    }
}
