//! A state estimate that is not the truth (issue #28). The simulator integrates the true state
//! and judges collisions and arrival on it; every controller sees this module's estimate:
//! position fixes with white noise and a slow bias at a fix rate, fused with a noisy
//! accelerometer by a linear Kalman filter, an attitude with a slowly wandering error, body
//! rates with gyro noise, and all of it a delay late. Pure and seeded: the same stream gives
//! the same noise.
//!
//! The filter, per world axis (x, y, z), state [p, v]:
//! - predict with the accelerometer a (the true mean acceleration over the period plus white
//!   noise σ_a): p ← p + v dt + ½ a dt², v ← v + a dt, P ← F P Fᵀ + σ_a² G Gᵀ,
//!   F = [[1, dt], [0, 1]], G = [dt²/2, dt]ᵀ;
//! - fuse each fix z = p + b + n (n white σ_p, b a Gauss–Markov bias of steady σ_b and
//!   correlation time τ_b that the filter does not know of) with H = [1, 0], R = σ_p², and
//!   where the fixes carry velocity (GNSS), z_v = v + n_v with H = [0, 1], R = σ_v²;
//! - report x and the diagonal of P (ODOMETRY's covariance).
//!
//! Presets, named after what users fly; every number can be overridden (`uwb:noise_m=0.2`):
//!
//! | preset | fixes (h / v) | fix noise h / v | bias h / v, τ | velocity noise h / v | accel noise | attitude, rates | delay |
//! |---|---|---|---|---|---|---|---|
//! | `truth` | — | — | — | — | — | exact | 0 |
//! | `mocap` | 100 / 100 Hz | 1 / 1 mm | — | — | 0.05 m/s² | 0.1°, 0.005 rad/s | 20 ms |
//! | `uwb` | 50 / 50 Hz | 0.10 / 0.15 m | 0.05 / 0.05 m, 30 s | — | 0.2 m/s² | 0.3°, 0.01 rad/s | 40 ms |
//! | `px4-sih` | 8 / 20 Hz | 0.20 / 0.083 m | — | 0.07 / 0.158 m/s | 0.6 m/s² | 0.3°, 0.05 rad/s | 20 ms |
//!
//! `px4-sih` is what PX4's SIH simulation feeds EKF2 (PX4 `752ecd3d1b`): GNSS at 8 Hz with
//! 0.2 m of white noise on latitude and longitude, 0.5 m on altitude and (0.06, 0.077, 0.158)
//! m/s on velocity (`src/modules/simulation/sensor_gps_sim/SensorGpsSim.cpp`); the barometer
//! at 20 Hz with 1 Pa rms, 0.083 m of height at sea level, which EKF2 uses for height
//! (`sensor_baro_sim/SensorBaroSim.cpp`); accelerometer noise (0.5, 1.7, 1.4) m/s² and gyro
//! noise (0.14, 0.07, 0.03) rad/s per IMU sample (`simulator_sih/sih.cpp`), here per 20 ms
//! control period after averaging about four samples. The attitude error, the mocap and uwb
//! numbers and the delays are fieldpilot's choices (typical of a Vicon/OptiTrack stream, a
//! Loco-positioning-class UWB system and one ODOMETRY period of transport). Delays act in
//! whole control periods (20 ms at 50 Hz), rounded.

use crate::error::ConfigError;
use crate::math::Vec3;
use crate::rng::{ComponentRng, standard_normal};
use crate::vehicle::RigidBodyState;
use nalgebra::UnitQuaternion;
use std::collections::VecDeque;

/// The named presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EstimatePreset {
    /// The simulator's true state (the paper's tables).
    Truth,
    /// Motion capture: ~1 mm at 100 Hz.
    Mocap,
    /// Ultra-wideband ranging: ~0.1 m with a slow bias.
    Uwb,
    /// What PX4 SIH feeds its EKF2 (GNSS + barometer + IMU noise).
    Px4Sih,
}

impl EstimatePreset {
    /// Every preset, in the order of the tables.
    pub const ALL: [Self; 4] = [Self::Truth, Self::Mocap, Self::Uwb, Self::Px4Sih];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Truth => "truth",
            Self::Mocap => "mocap",
            Self::Uwb => "uwb",
            Self::Px4Sih => "px4-sih",
        }
    }

    /// The preset called `name`.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }
}

/// Everything that makes an estimate; see the module docs for the presets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimateParams {
    /// The preset these numbers started from (for reports).
    pub preset: EstimatePreset,
    /// Horizontal fix rate (Hz); 0 = no horizontal fixes.
    pub fix_hz: f64,
    /// Height fix rate (Hz); 0 = no height fixes.
    pub height_fix_hz: f64,
    /// White noise of a horizontal fix, per axis (m, 1σ).
    pub noise_m: f64,
    /// White noise of a height fix (m, 1σ).
    pub height_noise_m: f64,
    /// Steady-state 1σ of the horizontal fixes' slow bias, per axis (m).
    pub bias_m: f64,
    /// Steady-state 1σ of the height fixes' slow bias (m).
    pub height_bias_m: f64,
    /// Correlation time of the biases (s).
    pub bias_time_s: f64,
    /// White noise of a horizontal fix's velocity, per axis (m/s, 1σ); 0 = fixes carry none.
    pub velocity_noise_mps: f64,
    /// White noise of a height fix's vertical velocity (m/s, 1σ); 0 = none.
    pub height_velocity_noise_mps: f64,
    /// Accelerometer white noise per control period, per axis (m/s², 1σ).
    pub accel_noise_mps2: f64,
    /// Steady-state 1σ of the attitude error about each axis (rad), a Gauss–Markov process of
    /// 1 s correlation time.
    pub attitude_noise_rad: f64,
    /// Body-rate white noise, per axis (rad/s, 1σ).
    pub rate_noise_radps: f64,
    /// The controllers see the estimate this late (s), rounded to control periods.
    pub delay_s: f64,
}

impl EstimateParams {
    /// The simulator's true state.
    pub const TRUTH: Self = Self {
        preset: EstimatePreset::Truth,
        fix_hz: 0.0,
        height_fix_hz: 0.0,
        noise_m: 0.0,
        height_noise_m: 0.0,
        bias_m: 0.0,
        height_bias_m: 0.0,
        bias_time_s: 30.0,
        velocity_noise_mps: 0.0,
        height_velocity_noise_mps: 0.0,
        accel_noise_mps2: 0.0,
        attitude_noise_rad: 0.0,
        rate_noise_radps: 0.0,
        delay_s: 0.0,
    };

    /// The numbers of `preset`.
    pub fn preset(preset: EstimatePreset) -> Self {
        let zero = Self { preset, ..Self::TRUTH };
        match preset {
            EstimatePreset::Truth => zero,
            EstimatePreset::Mocap => Self {
                fix_hz: 100.0,
                height_fix_hz: 100.0,
                noise_m: 0.001,
                height_noise_m: 0.001,
                accel_noise_mps2: 0.05,
                attitude_noise_rad: 0.1f64.to_radians(),
                rate_noise_radps: 0.005,
                delay_s: 0.02,
                ..zero
            },
            EstimatePreset::Uwb => Self {
                fix_hz: 50.0,
                height_fix_hz: 50.0,
                noise_m: 0.1,
                height_noise_m: 0.15,
                bias_m: 0.05,
                height_bias_m: 0.05,
                bias_time_s: 30.0,
                accel_noise_mps2: 0.2,
                attitude_noise_rad: 0.3f64.to_radians(),
                rate_noise_radps: 0.01,
                delay_s: 0.04,
                ..zero
            },
            EstimatePreset::Px4Sih => Self {
                fix_hz: 8.0,
                height_fix_hz: 20.0,
                noise_m: 0.2,
                height_noise_m: 0.083,
                velocity_noise_mps: 0.07,
                height_velocity_noise_mps: 0.158,
                accel_noise_mps2: 0.6,
                attitude_noise_rad: 0.3f64.to_radians(),
                rate_noise_radps: 0.05,
                delay_s: 0.02,
                ..zero
            },
        }
    }

    /// True for the exact state (no estimator runs, nothing is drawn).
    pub fn is_truth(&self) -> bool {
        *self == Self::TRUTH
    }

    /// `NAME[:KEY=VALUE,...]`: a preset with overrides, keys named as the fields
    /// (`px4-sih:noise_m=0.1,delay_s=0`).
    ///
    /// # Errors
    /// [`ConfigError`] naming an unknown preset or key, a bad number, or a value out of range.
    pub fn parse(spec: &str) -> Result<Self, ConfigError> {
        let (name, rest) = spec.split_once(':').unwrap_or((spec, ""));
        let preset = EstimatePreset::parse(name.trim()).ok_or_else(|| {
            let names: Vec<&str> = EstimatePreset::ALL.iter().map(|p| p.name()).collect();
            ConfigError(format!("estimate {name:?}: expected one of {}", names.join(", ")))
        })?;
        let mut p = Self::preset(preset);
        for kv in rest.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (k, v) =
                kv.split_once('=').ok_or_else(|| ConfigError(format!("estimate {kv:?}: expected KEY=VALUE")))?;
            let x: f64 = v.trim().parse().map_err(|_| ConfigError(format!("estimate {k}: {v:?} is not a number")))?;
            let slot = match k.trim() {
                "fix_hz" => &mut p.fix_hz,
                "height_fix_hz" => &mut p.height_fix_hz,
                "noise_m" => &mut p.noise_m,
                "height_noise_m" => &mut p.height_noise_m,
                "bias_m" => &mut p.bias_m,
                "height_bias_m" => &mut p.height_bias_m,
                "bias_time_s" => &mut p.bias_time_s,
                "velocity_noise_mps" => &mut p.velocity_noise_mps,
                "height_velocity_noise_mps" => &mut p.height_velocity_noise_mps,
                "accel_noise_mps2" => &mut p.accel_noise_mps2,
                "attitude_noise_rad" => &mut p.attitude_noise_rad,
                "rate_noise_radps" => &mut p.rate_noise_radps,
                "delay_s" => &mut p.delay_s,
                other => return Err(ConfigError(format!("estimate: unknown key {other:?}"))),
            };
            *slot = x;
        }
        p.validate()?;
        Ok(p)
    }

    /// The spec that [`Self::parse`] reads back to these numbers: the preset's name, then
    /// every field that differs from it.
    pub fn spec(&self) -> String {
        let base = Self::preset(self.preset);
        let fields = [
            ("fix_hz", self.fix_hz, base.fix_hz),
            ("height_fix_hz", self.height_fix_hz, base.height_fix_hz),
            ("noise_m", self.noise_m, base.noise_m),
            ("height_noise_m", self.height_noise_m, base.height_noise_m),
            ("bias_m", self.bias_m, base.bias_m),
            ("height_bias_m", self.height_bias_m, base.height_bias_m),
            ("bias_time_s", self.bias_time_s, base.bias_time_s),
            ("velocity_noise_mps", self.velocity_noise_mps, base.velocity_noise_mps),
            ("height_velocity_noise_mps", self.height_velocity_noise_mps, base.height_velocity_noise_mps),
            ("accel_noise_mps2", self.accel_noise_mps2, base.accel_noise_mps2),
            ("attitude_noise_rad", self.attitude_noise_rad, base.attitude_noise_rad),
            ("rate_noise_radps", self.rate_noise_radps, base.rate_noise_radps),
            ("delay_s", self.delay_s, base.delay_s),
        ];
        let over: Vec<String> = fields.iter().filter(|f| f.1 != f.2).map(|f| format!("{}={}", f.0, f.1)).collect();
        if over.is_empty() {
            self.preset.name().to_string()
        } else {
            format!("{}:{}", self.preset.name(), over.join(","))
        }
    }

    /// Checks every value.
    ///
    /// # Errors
    /// [`ConfigError`] naming the bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (n, v, max) in [
            ("fix_hz", self.fix_hz, 1000.0),
            ("height_fix_hz", self.height_fix_hz, 1000.0),
            ("noise_m", self.noise_m, 10.0),
            ("height_noise_m", self.height_noise_m, 10.0),
            ("bias_m", self.bias_m, 10.0),
            ("height_bias_m", self.height_bias_m, 10.0),
            ("velocity_noise_mps", self.velocity_noise_mps, 10.0),
            ("height_velocity_noise_mps", self.height_velocity_noise_mps, 10.0),
            ("accel_noise_mps2", self.accel_noise_mps2, 50.0),
            ("attitude_noise_rad", self.attitude_noise_rad, 0.5),
            ("rate_noise_radps", self.rate_noise_radps, 5.0),
            ("delay_s", self.delay_s, 1.0),
        ] {
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                return Err(ConfigError(format!("estimate.{n} must be within 0..{max} (got {v})")));
            }
        }
        if !(self.bias_time_s.is_finite() && self.bias_time_s > 0.0) {
            return Err(ConfigError(format!("estimate.bias_time_s must be > 0 (got {})", self.bias_time_s)));
        }
        let no_horizontal_fixes =
            self.fix_hz == 0.0 && (self.noise_m > 0.0 || self.bias_m > 0.0 || self.height_fix_hz == 0.0);
        if !self.is_truth() && no_horizontal_fixes {
            return Err(ConfigError("estimate: without fixes (fix_hz = height_fix_hz = 0) the position drifts without bound; give a fix rate".into()));
        }
        Ok(())
    }
}

/// What a controller gets: the estimated state and the filter's own uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The estimated state (rotor speeds are the true ones: no controller reads them).
    pub state: RigidBodyState,
    /// Variance of the position estimate per world axis (m²), the filter's P; 0 for the truth.
    pub position_var_m2: Vec3,
    /// Variance of the velocity estimate per world axis ((m/s)²).
    pub velocity_var_m2ps2: Vec3,
    /// Variance of the attitude error about each axis (rad²).
    pub attitude_var_rad2: f64,
    /// Variance of the body rates about each axis ((rad/s)²).
    pub rate_var_radps2: f64,
    /// What made it.
    pub source: EstimatePreset,
}

impl Estimate {
    /// The exact state.
    pub fn truth(state: &RigidBodyState) -> Self {
        Self {
            state: *state,
            position_var_m2: Vec3::zeros(),
            velocity_var_m2ps2: Vec3::zeros(),
            attitude_var_rad2: 0.0,
            rate_var_radps2: 0.0,
            source: EstimatePreset::Truth,
        }
    }
}

/// One axis of the filter: [p, v] and the upper triangle of P.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Axis {
    p: f64,
    v: f64,
    pp: f64,
    pv: f64,
    vv: f64,
}

impl Axis {
    fn predict(&mut self, a: f64, dt: f64, q: f64) {
        self.p += self.v * dt + 0.5 * a * dt * dt;
        self.v += a * dt;
        let (dt2, dt3, dt4) = (dt * dt, dt * dt * dt, dt * dt * dt * dt);
        self.pp += 2.0 * dt * self.pv + dt2 * self.vv + q * dt4 / 4.0;
        self.pv += dt * self.vv + q * dt3 / 2.0;
        self.vv += q * dt2;
    }

    fn fuse_position(&mut self, z: f64, r: f64) {
        let s = self.pp + r;
        let (kp, kv) = (self.pp / s, self.pv / s);
        let e = z - self.p;
        self.p += kp * e;
        self.v += kv * e;
        let (pp, pv) = (self.pp, self.pv);
        self.pp -= kp * pp;
        self.pv -= kp * pv;
        self.vv -= kv * pv;
    }

    fn fuse_velocity(&mut self, z: f64, r: f64) {
        let s = self.vv + r;
        let (kp, kv) = (self.pv / s, self.vv / s);
        let e = z - self.v;
        self.p += kp * e;
        self.v += kv * e;
        let (pv, vv) = (self.pv, self.vv);
        self.pp -= kp * pv;
        self.pv -= kp * vv;
        self.vv -= kv * vv;
    }
}

/// Correlation time of the attitude error (s).
const ATTITUDE_TIME_S: f64 = 1.0;

/// One vehicle's estimator.
#[derive(Debug, Clone)]
pub struct Estimator {
    p: EstimateParams,
    rng: ComponentRng,
    axes: Option<[Axis; 3]>,
    bias: Vec3,
    attitude_error: Vec3,
    time_s: f64,
    next_fix_s: [f64; 2],
    last_velocity: Option<Vec3>,
    delayed: VecDeque<Estimate>,
}

impl Estimator {
    /// An estimator with `params`, drawing from `rng` (a vehicle's own stream).
    pub fn new(params: EstimateParams, rng: ComponentRng) -> Self {
        Self {
            p: params,
            rng,
            axes: None,
            bias: Vec3::zeros(),
            attitude_error: Vec3::zeros(),
            time_s: 0.0,
            next_fix_s: [0.0; 2],
            last_velocity: None,
            delayed: VecDeque::new(),
        }
    }

    /// Its numbers.
    pub fn params(&self) -> &EstimateParams {
        &self.p
    }

    fn normal(&mut self) -> f64 {
        standard_normal(&mut self.rng)
    }

    /// One control period of `dt_s` ended with the vehicle in `truth`: the estimate the
    /// controllers see now (the truth itself for the `truth` preset).
    pub fn step(&mut self, truth: &RigidBodyState, dt_s: f64) -> Estimate {
        if self.p.is_truth() {
            return Estimate::truth(truth);
        }
        self.time_s += dt_s;
        let p = self.p;
        // The accelerometer: the true mean acceleration of the period plus white noise.
        let accel = self.last_velocity.map_or(Vec3::zeros(), |v0| (truth.velocity_mps - v0) / dt_s);
        self.last_velocity = Some(truth.velocity_mps);
        let q = p.accel_noise_mps2 * p.accel_noise_mps2;
        let mut axes = match self.axes {
            Some(a) => {
                let mut a = a;
                for (k, ax) in a.iter_mut().enumerate() {
                    let noisy = accel[k] + p.accel_noise_mps2 * self.normal();
                    ax.predict(noisy, dt_s, q);
                }
                a
            }
            // Boot: at the true state, as uncertain as a fix; the filter runs from there.
            None => {
                let r = [p.noise_m, p.noise_m, p.height_noise_m];
                std::array::from_fn(|k| Axis {
                    p: truth.position_m[k],
                    v: truth.velocity_mps[k],
                    pp: r[k] * r[k],
                    pv: 0.0,
                    vv: (r[k] * r[k]).max(1e-6),
                })
            }
        };
        // The fixes' slow bias, Gauss–Markov.
        let a_b = (-dt_s / p.bias_time_s).exp();
        let k_b = (1.0 - a_b * a_b).sqrt();
        for k in 0..3 {
            let s = if k < 2 { p.bias_m } else { p.height_bias_m };
            if s > 0.0 {
                self.bias[k] = a_b * self.bias[k] + s * k_b * self.normal();
            }
        }
        for (which, hz) in [(0usize, p.fix_hz), (1, p.height_fix_hz)] {
            if hz <= 0.0 {
                continue;
            }
            while self.next_fix_s[which] <= self.time_s + 1e-9 {
                self.next_fix_s[which] += 1.0 / hz;
                let (noise, vnoise) = if which == 0 {
                    (p.noise_m, p.velocity_noise_mps)
                } else {
                    (p.height_noise_m, p.height_velocity_noise_mps)
                };
                let ks: &[usize] = if which == 0 { &[0, 1] } else { &[2] };
                for &k in ks {
                    let z = truth.position_m[k] + self.bias[k] + noise * self.normal();
                    axes[k].fuse_position(z, (noise * noise).max(1e-12));
                    if vnoise > 0.0 {
                        let zv = truth.velocity_mps[k] + vnoise * self.normal();
                        axes[k].fuse_velocity(zv, vnoise * vnoise);
                    }
                }
            }
        }
        self.axes = Some(axes);
        // Attitude error: Gauss–Markov about each body axis; rates: white gyro noise.
        let a_q = (-dt_s / ATTITUDE_TIME_S).exp();
        let k_q = (1.0 - a_q * a_q).sqrt();
        let mut rates = truth.body_rate_radps;
        if p.attitude_noise_rad > 0.0 {
            for k in 0..3 {
                self.attitude_error[k] = a_q * self.attitude_error[k] + p.attitude_noise_rad * k_q * self.normal();
            }
        }
        if p.rate_noise_radps > 0.0 {
            for k in 0..3 {
                rates[k] += p.rate_noise_radps * self.normal();
            }
        }
        let est = Estimate {
            state: RigidBodyState {
                position_m: Vec3::new(axes[0].p, axes[1].p, axes[2].p),
                velocity_mps: Vec3::new(axes[0].v, axes[1].v, axes[2].v),
                attitude: truth.attitude * UnitQuaternion::from_scaled_axis(self.attitude_error),
                body_rate_radps: rates,
                rotor_rpm: truth.rotor_rpm,
            },
            position_var_m2: Vec3::new(axes[0].pp, axes[1].pp, axes[2].pp),
            velocity_var_m2ps2: Vec3::new(axes[0].vv, axes[1].vv, axes[2].vv),
            attitude_var_rad2: p.attitude_noise_rad * p.attitude_noise_rad,
            rate_var_radps2: p.rate_noise_radps * p.rate_noise_radps,
            source: p.preset,
        };
        // The delay: the estimate of `delay` ago (the oldest one kept, right after boot).
        let lag = (p.delay_s / dt_s).round() as usize;
        self.delayed.push_back(est);
        while self.delayed.len() > lag + 1 {
            self.delayed.pop_front();
        }
        self.delayed.front().copied().unwrap_or(est)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::component_rng;

    fn hover_at(p: Vec3) -> RigidBodyState {
        RigidBodyState::at_rest(p, 0.3, 14_000.0)
    }

    /// Errors of `n` steps of a vehicle held still at (1, 2, 3) (after a settling second).
    fn errors(params: EstimateParams, seed: u64, n: usize) -> Vec<Vec3> {
        let truth = hover_at(Vec3::new(1.0, 2.0, 3.0));
        let mut e = Estimator::new(params, component_rng(seed, "estimate/vehicle/0"));
        (0..n + 50).map(|_| e.step(&truth, 0.02).state.position_m - truth.position_m).skip(50).collect()
    }

    fn rms(x: impl Iterator<Item = f64>) -> f64 {
        let v: Vec<f64> = x.collect();
        (v.iter().map(|a| a * a).sum::<f64>() / v.len() as f64).sqrt()
    }

    #[test]
    fn the_truth_is_exact_and_draws_nothing() {
        let s = hover_at(Vec3::new(1.0, 2.0, 3.0));
        let mut e = Estimator::new(EstimateParams::preset(EstimatePreset::Truth), component_rng(0, "t"));
        for _ in 0..10 {
            assert_eq!(e.step(&s, 0.02), Estimate::truth(&s));
        }
        assert_eq!(rand_core::Rng::next_u64(&mut e.rng), rand_core::Rng::next_u64(&mut component_rng(0, "t")));
    }

    #[test]
    fn each_presets_noise_is_what_it_says_and_the_filter_reports_it() {
        // GIVEN a vehicle holding still for 200 s, WHEN each preset estimates its position
        // THEN the horizontal error's rms lies between the filtered white noise and the fix
        // noise plus the bias, and the filter's own σ is within a factor of the truth's error
        for (preset, lo, hi) in [
            (EstimatePreset::Mocap, 0.0001, 0.0012),
            (EstimatePreset::Uwb, 0.03, 0.05 + 0.10),
            (EstimatePreset::Px4Sih, 0.03, 0.20),
        ] {
            let p = EstimateParams::preset(preset);
            let e = errors(p, 1, 10_000);
            let h = rms(e.iter().flat_map(|v| [v.x, v.y]));
            assert!(h > lo && h < hi, "{}: horizontal rms {h}", preset.name());
            let z = rms(e.iter().map(|v| v.z));
            println!("{}: hovering 200 s, estimate error rms horizontal {h:.4} m, vertical {z:.4} m", preset.name());
            assert!(z > 0.2 * lo && z < 2.0 * hi, "{}: vertical rms {z}", preset.name());
        }
        // The px4-sih filter's reported σ is about its real error without a bias (it models it).
        let p = EstimateParams::preset(EstimatePreset::Px4Sih);
        let truth = hover_at(Vec3::zeros());
        let mut est = Estimator::new(p, component_rng(1, "e"));
        let mut sq = 0.0;
        let mut var = 0.0;
        for k in 0..20_000 {
            let x = est.step(&truth, 0.02);
            if k >= 100 {
                sq += x.state.position_m.x.powi(2);
                var += x.position_var_m2.x;
            }
        }
        let ratio = (sq / var).sqrt();
        assert!((0.7..1.4).contains(&ratio), "rms error over reported σ: {ratio}");
    }

    #[test]
    fn a_fix_bias_wanders_slowly_and_the_same_seed_gives_the_same_noise() {
        // UWB's 5 cm bias with τ = 30 s: the error's mean over 2 s windows moves between
        // neighbouring windows by √(2 (1 − e^(−2/30))) ≈ 0.36 of its spread (white noise: √2),
        // and over minutes it spreads to about σ_b.
        let e = errors(EstimateParams { noise_m: 0.0, ..EstimateParams::preset(EstimatePreset::Uwb) }, 7, 30_000);
        let means: Vec<f64> = e.chunks(100).map(|c| c.iter().map(|v| v.x).sum::<f64>() / 100.0).collect();
        let step = rms(means.windows(2).map(|w| w[1] - w[0]));
        let spread = rms(means.iter().copied());
        assert!(step > 0.2 * spread && step < 0.55 * spread && spread > 0.025, "step {step}, spread {spread}");
        assert_eq!(
            errors(EstimateParams::preset(EstimatePreset::Uwb), 3, 500),
            errors(EstimateParams::preset(EstimatePreset::Uwb), 3, 500)
        );
        assert_ne!(
            errors(EstimateParams::preset(EstimatePreset::Uwb), 3, 500),
            errors(EstimateParams::preset(EstimatePreset::Uwb), 4, 500)
        );
    }

    #[test]
    fn the_delay_shows_an_old_state_and_tracking_follows_motion() {
        // A vehicle moving at 1 m/s along x: without a delay the estimate keeps up; with a
        // 0.1 s delay it trails by 0.1 m.
        for (delay, lag) in [(0.0, 0.0), (0.1, 0.1)] {
            let p = EstimateParams { delay_s: delay, ..EstimateParams::preset(EstimatePreset::Mocap) };
            let mut e = Estimator::new(p, component_rng(2, "e"));
            let mut s = hover_at(Vec3::zeros());
            s.velocity_mps = Vec3::new(1.0, 0.0, 0.0);
            let mut last = 0.0;
            for k in 0..200 {
                s.position_m.x = 0.02 * f64::from(k + 1);
                last = s.position_m.x - e.step(&s, 0.02).state.position_m.x;
            }
            assert!((last - lag).abs() < 0.01, "delay {delay}: trails by {last}");
        }
    }

    #[test]
    fn specs_parse_round_trip_and_bad_ones_are_named() {
        let p = EstimateParams::parse("px4-sih:noise_m=0.1, delay_s=0").unwrap();
        assert_eq!((p.noise_m, p.delay_s, p.fix_hz), (0.1, 0.0, 8.0));
        assert_eq!(EstimateParams::parse(&p.spec()).unwrap(), p);
        assert_eq!(EstimateParams::parse("uwb").unwrap().spec(), "uwb");
        assert!(EstimateParams::parse("gps").unwrap_err().0.contains("truth, mocap, uwb, px4-sih"));
        assert!(EstimateParams::parse("uwb:colour=3").unwrap_err().0.contains("colour"));
        assert!(EstimateParams::parse("uwb:noise_m=-1").unwrap_err().0.contains("noise_m"));
        assert!(EstimateParams::parse("uwb:fix_hz=0,height_fix_hz=0").is_err());
        assert!(EstimateParams::parse("truth").unwrap().is_truth());
    }
}
