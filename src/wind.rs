//! Wind: a steady wind plus turbulence from the Dryden gust model of MIL-HDBK-1797 (issue #28),
//! seeded per vehicle. Pure: [`Gusts::step`] advances one period from the caller's clock.
//!
//! The Dryden model (MIL-HDBK-1797, low altitude, h < 1000 ft, h in ft) gives the
//! turbulence along the mean wind (u), across it (v) and vertical (w) as filtered white noise
//! with one-sided spectra, ω in rad/s and V the speed at which the frozen turbulence moves
//! past the vehicle:
//!
//! - Φ_u(ω) = σ_u² (2 L_u / π V) / (1 + (L_u ω / V)²)
//! - Φ_v(ω) = σ_v² (L_v / π V) (1 + 3 (L_v ω / V)²) / (1 + (L_v ω / V)²)², Φ_w likewise
//! - scale lengths L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2 (ft);
//!   intensities σ_u / σ_w = σ_v / σ_w = 1 / (0.177 + 0.000823 h)^0.4, σ_w = 0.1 W₂₀.
//!
//! u is a first-order Gauss–Markov process; v and w are the second-order shaping filter
//! (1 + √3 T s) / (1 + T s)² with T = L / V; both are discretised exactly (the state
//! transition and the covariance of the noise over one period in closed form), so the
//! variance is σ² at any step and the spectrum is Dryden's below the Nyquist rate
//! (`tests::the_gusts_have_drydens_spectrum`).
//!
//! Choices the handbook leaves to a hovering quadrotor, stated here: V is the mean wind speed,
//! at least 1 m/s (a hovering vehicle is passed by the air, not the other way round); W₂₀ is
//! taken as the mean wind speed, so `--wind 2` gusts with σ_u ≈ 0.39 m/s at 2.5 m (set
//! σ_u yourself with `--gusts`); each vehicle flies through its own realisation (vehicles
//! many scale lengths apart see independent gusts).
//!
//! Direction: as PX4 SIH's SIH_WIND_N / SIH_WIND_E (`src/modules/simulation/simulator_sih/sih.cpp`,
//! `_v_wind_N = (SIH_WIND_N, SIH_WIND_E, 0)`, apparent velocity `v + v_wind`) the wind is named
//! by where it comes from: `from_deg` 0 blows from the north towards the south.

use crate::error::ConfigError;
use crate::math::Vec3;
use crate::rng::{ComponentRng, standard_normal};

/// The wind of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindParams {
    /// Mean wind speed (m/s).
    pub speed_mps: f64,
    /// Direction it blows from, clockwise from north (deg): 90 = from the east.
    pub from_deg: f64,
    /// σ_u, the rms of the turbulence along the mean wind (m/s); σ_v = σ_u, σ_w from the
    /// handbook's ratio at `altitude_m`. `None` = the handbook's from W₂₀ = `speed_mps`.
    pub gust_mps: Option<f64>,
    /// Height above ground for the scale lengths and the intensity ratio (m; default 2.5, the
    /// paper's flight height).
    pub altitude_m: f64,
}

impl WindParams {
    /// `speed_mps` from `from_deg`, the handbook's gusts, at 2.5 m.
    pub fn new(speed_mps: f64, from_deg: f64) -> Self {
        Self { speed_mps, from_deg, gust_mps: None, altitude_m: 2.5 }
    }

    /// Checks every value.
    ///
    /// # Errors
    /// [`ConfigError`] naming the bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.speed_mps.is_finite() && (0.0..=30.0).contains(&self.speed_mps)) {
            return Err(ConfigError(format!("wind speed must be within 0..30 m/s (got {})", self.speed_mps)));
        }
        if !self.from_deg.is_finite() {
            return Err(ConfigError(format!("wind direction must be finite (got {})", self.from_deg)));
        }
        if let Some(g) = self.gust_mps
            && !(g.is_finite() && (0.0..=10.0).contains(&g))
        {
            return Err(ConfigError(format!("gusts must be within 0..10 m/s rms (got {g})")));
        }
        if !(self.altitude_m.is_finite() && (0.1..=300.0).contains(&self.altitude_m)) {
            return Err(ConfigError(format!("wind altitude must be within 0.1..300 m (got {})", self.altitude_m)));
        }
        Ok(())
    }

    /// The mean wind as a velocity of the air, world ENU (m/s): from `from_deg` (clockwise from
    /// north) it blows towards the opposite bearing.
    pub fn mean_world_mps(&self) -> Vec3 {
        let b = self.from_deg.to_radians();
        // The unit vector pointing to where it comes from, ENU: (sin b, cos b).
        Vec3::new(-self.speed_mps * b.sin(), -self.speed_mps * b.cos(), 0.0)
    }

    /// The handbook's low-altitude scale lengths (L_u = L_v, L_w) and intensities (σ_u = σ_v,
    /// σ_w), m and m/s.
    pub fn dryden(&self) -> ((f64, f64), (f64, f64)) {
        const FT: f64 = 0.3048;
        let h = self.altitude_m / FT;
        let k = 0.177 + 0.000823 * h;
        let (l_uv, l_w) = (h / k.powf(1.2) * FT, h * FT);
        let ratio = 1.0 / k.powf(0.4);
        let (s_uv, s_w) = match self.gust_mps {
            Some(g) => (g, g / ratio),
            None => {
                let s_w = 0.1 * self.speed_mps;
                (s_w * ratio, s_w)
            }
        };
        ((l_uv, l_w), (s_uv, s_w))
    }
}

/// A first-order lag of white noise, sampled exactly: the Dryden u component.
#[derive(Debug, Clone, Copy)]
struct Lag1 {
    x: f64,
    a: f64,
    b: f64,
}

impl Lag1 {
    fn new(sigma: f64, t: f64, dt: f64) -> Self {
        let a = (-dt / t).exp();
        Self { x: 0.0, a, b: sigma * (1.0 - a * a).sqrt() }
    }

    fn step(&mut self, rng: &mut ComponentRng) -> f64 {
        self.x = self.a * self.x + self.b * standard_normal(rng);
        self.x
    }
}

/// Dryden's lateral/vertical filter σ √T (1 + √3 T s) / (1 + T s)² driven by unit white
/// noise, as two cascaded lags y₁, y₂ (output √3 y₁ + (1 − √3) y₂), sampled exactly.
#[derive(Debug, Clone, Copy)]
struct Lag2 {
    y: [f64; 2],
    e: f64,
    edt: f64,
    /// Cholesky factor of the noise covariance over one period (lower triangle).
    l: [f64; 3],
}

impl Lag2 {
    fn new(sigma: f64, t: f64, dt: f64) -> Self {
        let e = (-dt / t).exp();
        // Q = (g/T)² ∫₀^dt e^{−2τ/T} [[1, τ/T], [τ/T, τ²/T²]] dτ, g = σ √T.
        let a = 2.0 / t;
        let ea = (-a * dt).exp();
        let i0 = (1.0 - ea) / a;
        let i1 = (1.0 - ea * (1.0 + a * dt)) / (a * a);
        let i2 = (2.0 - ea * (a * a * dt * dt + 2.0 * a * dt + 2.0)) / (a * a * a);
        let k = sigma * sigma / t;
        let (q11, q12, q22) = (k * i0, k * i1 / t, k * i2 / (t * t));
        let l11 = q11.sqrt();
        let l21 = if l11 > 0.0 { q12 / l11 } else { 0.0 };
        let l22 = (q22 - l21 * l21).max(0.0).sqrt();
        Self { y: [0.0, 0.0], e, edt: e * dt / t, l: [l11, l21, l22] }
    }

    fn step(&mut self, rng: &mut ComponentRng) -> f64 {
        let (n1, n2) = (standard_normal(rng), standard_normal(rng));
        // e^{A dt} = e^{−dt/T} [[1, 0], [dt/T, 1]].
        let y1 = self.e * self.y[0] + self.l[0] * n1;
        let y2 = self.edt * self.y[0] + self.e * self.y[1] + self.l[1] * n1 + self.l[2] * n2;
        self.y = [y1, y2];
        3f64.sqrt() * y1 + (1.0 - 3f64.sqrt()) * y2
    }
}

/// One vehicle's wind: the mean plus its own Dryden turbulence.
#[derive(Debug, Clone)]
pub struct Gusts {
    mean: Vec3,
    /// Unit vectors: along the mean wind, across it (horizontal, to its left), up.
    axes: [Vec3; 3],
    u: Lag1,
    v: Lag2,
    w: Lag2,
    calm: bool,
    rng: ComponentRng,
}

impl Gusts {
    /// The wind of `p` stepped every `dt_s` seconds, drawing from `rng`.
    pub fn new(p: &WindParams, dt_s: f64, rng: ComponentRng) -> Self {
        let ((l_uv, l_w), (s_uv, s_w)) = p.dryden();
        let v = p.speed_mps.max(1.0);
        let b = p.from_deg.to_radians();
        let along = Vec3::new(-b.sin(), -b.cos(), 0.0);
        let across = Vec3::new(-along.y, along.x, 0.0);
        Self {
            mean: p.mean_world_mps(),
            axes: [along, across, Vec3::z()],
            u: Lag1::new(s_uv, l_uv / v, dt_s),
            v: Lag2::new(s_uv, l_uv / v, dt_s),
            w: Lag2::new(s_w, l_w / v, dt_s),
            calm: s_uv == 0.0 && s_w == 0.0,
            rng,
        }
    }

    /// The velocity of the air over the next period, world ENU (m/s).
    pub fn step(&mut self) -> Vec3 {
        if self.calm {
            return self.mean;
        }
        let (u, v, w) = (self.u.step(&mut self.rng), self.v.step(&mut self.rng), self.w.step(&mut self.rng));
        self.mean + self.axes[0] * u + self.axes[1] * v + self.axes[2] * w
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::component_rng;

    /// The one-sided PSD of `x` (sampled every `dt`) averaged over segments of `n` samples with
    /// a Hann window, at the bins' angular frequencies.
    fn welch(x: &[f64], dt: f64, n: usize) -> Vec<(f64, f64)> {
        let win: Vec<f64> = (0..n).map(|k| 0.5 - 0.5 * (std::f64::consts::TAU * k as f64 / n as f64).cos()).collect();
        let norm: f64 = win.iter().map(|w| w * w).sum();
        let segments = x.len() / n;
        // Only the bins up to a quarter of the Nyquist rate are compared.
        let mut psd = vec![0.0; n / 8];
        for s in 0..segments {
            let seg = &x[s * n..(s + 1) * n];
            for (j, p) in psd.iter_mut().enumerate().skip(1) {
                let (mut re, mut im) = (0.0, 0.0);
                for (k, v) in seg.iter().enumerate() {
                    let a = std::f64::consts::TAU * (j * k) as f64 / n as f64;
                    re += win[k] * v * a.cos();
                    im -= win[k] * v * a.sin();
                }
                // One-sided, per rad/s: 2 |X|² dt / (norm · 2π).
                *p += 2.0 * (re * re + im * im) * dt / norm / std::f64::consts::TAU;
            }
        }
        psd.iter()
            .enumerate()
            .skip(1)
            .map(|(j, p)| (std::f64::consts::TAU * j as f64 / (n as f64 * dt), p / segments as f64))
            .collect()
    }

    #[test]
    fn the_gusts_have_drydens_spectrum() {
        // GIVEN 3 m/s from the west at 2.5 m, the handbook's gusts, sampled at 10 Hz for 4 h
        let p = WindParams::new(3.0, 270.0);
        let ((l_uv, l_w), (s_uv, s_w)) = p.dryden();
        let dt = 0.1;
        let mut g = Gusts::new(&p, dt, component_rng(1, "dryden"));
        let n = 144_000;
        let (mut u, mut v, mut w) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
        for _ in 0..n {
            let a = g.step() - p.mean_world_mps();
            // From the west: the mean blows towards +x; across = +y; up = z.
            u.push(a.x);
            v.push(a.y);
            w.push(a.z);
        }
        // THEN the variances are σ² and the averaged periodograms follow Φ_u, Φ_v, Φ_w within
        // the estimator's own scatter (about 2 % per band of many bins) and the window's bias
        let var = |x: &[f64]| x.iter().map(|a| a * a).sum::<f64>() / x.len() as f64;
        assert!((var(&u) / (s_uv * s_uv) - 1.0).abs() < 0.1, "var u {} vs {}", var(&u), s_uv * s_uv);
        assert!((var(&v) / (s_uv * s_uv) - 1.0).abs() < 0.1, "var v {}", var(&v));
        assert!((var(&w) / (s_w * s_w) - 1.0).abs() < 0.05, "var w {}", var(&w));
        let vv = 3.0;
        let phi_u = |om: f64| s_uv * s_uv * 2.0 * l_uv / (std::f64::consts::PI * vv) / (1.0 + (l_uv * om / vv).powi(2));
        let lat = |s: f64, l: f64, om: f64| {
            let x = (l * om / vv).powi(2);
            s * s * l / (std::f64::consts::PI * vv) * (1.0 + 3.0 * x) / ((1.0 + x) * (1.0 + x))
        };
        for (name, x, model) in [
            ("u", &u, &phi_u as &dyn Fn(f64) -> f64),
            ("v", &v, &|om| lat(s_uv, l_uv, om)),
            ("w", &w, &|om| lat(s_w, l_w, om)),
        ] {
            let psd = welch(x, dt, 1024);
            // Bands of 8 bins from 0.1 rad/s up to a fifth of the Nyquist rate.
            for band in psd.chunks_exact(8).filter(|b| b[0].0 >= 0.1 && b[7].0 <= 0.2 * std::f64::consts::PI / dt) {
                let est: f64 = band.iter().map(|b| b.1).sum();
                let want: f64 = band.iter().map(|b| model(b.0)).sum();
                assert!(
                    (est / want - 1.0).abs() < 0.15,
                    "{name} at {:.2} rad/s: {est:.3e} vs Dryden {want:.3e}",
                    band[0].0
                );
            }
        }
    }

    #[test]
    fn the_mean_blows_from_where_it_is_named_and_calm_is_exact() {
        let east = WindParams { gust_mps: Some(0.0), ..WindParams::new(2.0, 90.0) };
        let mut g = Gusts::new(&east, 0.02, component_rng(0, "w"));
        let a = g.step();
        assert!((a - Vec3::new(-2.0, 0.0, 0.0)).norm() < 1e-12, "from the east, towards the west: {a}");
        let north = WindParams::new(1.0, 0.0).mean_world_mps();
        assert!((north - Vec3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        // The handbook's σ_u ≈ 0.197 W₂₀ at 2.5 m.
        let (_, (s_uv, s_w)) = WindParams::new(2.0, 0.0).dryden();
        assert!((s_w - 0.2).abs() < 1e-12 && (s_uv - 0.394).abs() < 0.002, "{s_uv}");
        assert!(WindParams::new(-1.0, 0.0).validate().is_err());
        assert!(WindParams { gust_mps: Some(f64::NAN), ..WindParams::new(1.0, 0.0) }.validate().is_err());
        // Same seed, same gusts.
        let p = WindParams::new(2.0, 45.0);
        let (mut a, mut b) = (Gusts::new(&p, 0.02, component_rng(3, "w")), Gusts::new(&p, 0.02, component_rng(3, "w")));
        assert!((0..100).all(|_| a.step() == b.step()));
    }
}
