//! Seeded randomness. One master seed per run; every stochastic component derives its own
//! ChaCha8 stream from `(master_seed, tag)`, so adding a component never shifts another's
//! numbers. No global or thread RNG is used anywhere in fieldpilot.
//!
//! The helpers here build floats from raw 64-bit outputs with fixed arithmetic, so a seed
//! gives the same numbers on every machine and with every version of `rand`.

use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};

/// A seeded stream for one component.
pub type ComponentRng = ChaCha8Rng;

/// SplitMix64 finaliser: a bijective mix of 64 bits.
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Seed of the component `tag` under `master_seed` (FNV-1a of the tag, mixed with the seed).
pub fn derive_seed(master_seed: u64, tag: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in tag.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    mix64(master_seed ^ mix64(h))
}

/// The RNG of component `tag` under `master_seed`.
pub fn component_rng(master_seed: u64, tag: &str) -> ComponentRng {
    ChaCha8Rng::seed_from_u64(derive_seed(master_seed, tag))
}

/// Uniform in [0, 1) with 53 random bits.
pub fn unit_f64(rng: &mut impl Rng) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Uniform in [lo, hi] (`lo + (hi − lo)·u`, u in [0, 1); equals `lo` when lo == hi).
pub fn uniform(rng: &mut impl Rng, lo: f64, hi: f64) -> f64 {
    let x = lo + (hi - lo) * unit_f64(rng);
    x.min(hi)
}

/// Standard normal sample (Box–Muller with the portable `libm`).
pub fn standard_normal(rng: &mut impl Rng) -> f64 {
    // u1 in (0, 1] so that ln is finite.
    let u1 = 1.0 - unit_f64(rng);
    let u2 = unit_f64(rng);
    libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(std::f64::consts::TAU * u2)
}

/// True with probability `p` (clamped to [0, 1]).
pub fn bernoulli(rng: &mut impl Rng, p: f64) -> bool {
    unit_f64(rng) < p.clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_independent() {
        let a: Vec<u64> = (0..4).map(|_| component_rng(7, "world").next_u64()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        assert_ne!(component_rng(7, "world").next_u64(), component_rng(7, "scan").next_u64());
        assert_ne!(component_rng(7, "world").next_u64(), component_rng(8, "world").next_u64());
    }

    #[test]
    fn golden_first_values_pin_the_stream() {
        // If this changes, every seeded world changes: the committed worlds under
        // missions/worlds/ stop matching (see tests/world_cli.rs) and must be re-minted.
        let mut r = component_rng(3, "world/crossing");
        let got: Vec<u64> = (0..3).map(|_| r.next_u64()).collect();
        assert_eq!(got, [16_630_275_673_672_274_617, 2_522_266_791_890_458_385, 3_938_173_599_832_016_951]);
    }

    #[test]
    fn uniform_stays_in_range_and_normal_has_unit_variance() {
        let mut r = component_rng(1, "t");
        let n = 20_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let x = uniform(&mut r, 0.9, 1.1);
            assert!((0.9..=1.1).contains(&x));
            let z = standard_normal(&mut r);
            s += z;
            s2 += z * z;
        }
        let mean = s / f64::from(n);
        let var = s2 / f64::from(n) - mean * mean;
        assert!(mean.abs() < 0.03 && (var - 1.0).abs() < 0.05, "mean {mean} var {var}");
    }
}
