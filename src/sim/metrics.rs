//! Path metrics of the paper's §5.2: curvature of the horizontal path (Eq. 26) and sharp
//! turns (|κ| > 1000).

use crate::math::Vec3;

/// The paper's sharp-turn threshold on |κ| (1/m).
pub const SHARP_TURN_CURVATURE: f64 = 1000.0;

/// Eq. (26): `κ = (ẋÿ − ẍẏ) / (ẋ² + ẏ²)^{3/2}` at every point of a path sampled every
/// `dt` seconds, with backward differences between consecutive steps, as the paper does
/// ("approximated by the differences between two time steps"). Point k needs samples
/// k−2..k, so the result has `len − 2` entries (none for shorter paths). Points where the
/// horizontal speed is exactly zero have no curvature and are left out.
pub fn curvatures(path: &[Vec3], dt: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(path.len().saturating_sub(2));
    for w in path.windows(3) {
        let (vx1, vy1) = ((w[1].x - w[0].x) / dt, (w[1].y - w[0].y) / dt);
        let (vx2, vy2) = ((w[2].x - w[1].x) / dt, (w[2].y - w[1].y) / dt);
        let (ax, ay) = ((vx2 - vx1) / dt, (vy2 - vy1) / dt);
        let speed2 = vx2 * vx2 + vy2 * vy2;
        if speed2 > 0.0 {
            out.push((vx2 * ay - ax * vy2) / speed2.powf(1.5));
        }
    }
    out
}

/// Number of points with |κ| above `threshold`.
pub fn sharp_turns(kappa: &[f64], threshold: f64) -> usize {
    kappa.iter().filter(|k| k.abs() > threshold).count()
}

/// Mean |κ| (0 for an empty slice).
pub fn mean_abs(kappa: &[f64]) -> f64 {
    if kappa.is_empty() { 0.0 } else { kappa.iter().map(|k| k.abs()).sum::<f64>() / kappa.len() as f64 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq26_circle_has_curvature_one_over_radius_with_sign() {
        // A circle of radius 2 m flown counter-clockwise at 1 m/s: κ → +0.5 as dt → 0.
        let (r, dt) = (2.0, 0.02);
        let path: Vec<Vec3> = (0..200)
            .map(|k| {
                let a = f64::from(k) * dt / r;
                Vec3::new(r * a.cos(), r * a.sin(), 1.0)
            })
            .collect();
        let k = curvatures(&path, dt);
        assert_eq!(k.len(), 198);
        assert!(k.iter().all(|v| (v - 0.5).abs() < 1e-2), "{:?}", &k[..3]);
        let cw: Vec<Vec3> = path.iter().map(|p| Vec3::new(p.x, -p.y, p.z)).collect();
        assert!(curvatures(&cw, dt).iter().all(|v| (v + 0.5).abs() < 1e-2));
    }

    #[test]
    fn straight_line_has_no_sharp_turn_and_a_zigzag_has_many() {
        let dt = 0.02;
        let line: Vec<Vec3> = (0..50).map(|k| Vec3::new(f64::from(k) * 0.02, 0.0, 1.0)).collect();
        let k = curvatures(&line, dt);
        assert_eq!(sharp_turns(&k, SHARP_TURN_CURVATURE), 0);
        assert_eq!(mean_abs(&k), 0.0);
        let zig: Vec<Vec3> =
            (0..50).map(|k| Vec3::new(f64::from(k) * 1e-4, if k % 2 == 0 { 0.0 } else { 1e-4 }, 1.0)).collect();
        assert!(sharp_turns(&curvatures(&zig, dt), SHARP_TURN_CURVATURE) > 40);
        // Hovering exactly still: no defined curvature.
        assert!(curvatures(&[Vec3::zeros(); 10], dt).is_empty());
    }
}
