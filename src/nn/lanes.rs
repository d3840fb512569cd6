//! Inference of several inputs through one network at once, for the shape every shipped
//! policy has: `n → 32 → 32 → 1` (ReLU, ReLU, tanh or linear).
//!
//! One evaluation of such a net is latency-bound: each of the 32 accumulators of a
//! hidden layer, and the single one of the output layer, is a chain of dependent adds
//! (one per input), and the output layer's 32-long chain cannot be split without
//! reordering the sum. A control step evaluates the same net several times (the odd
//! actor at `s` and `−s`, the angular net for three axes, the horizontal net for two
//! directions), so here those evaluations are interleaved: their chains are independent
//! and the CPU overlaps them. Each evaluation still adds the same products in the same
//! order as [`super::Mlp::forward_one`] (bias first, then input 0, 1, …, no fused
//! multiply-add), so every result is bitwise the one the one-at-a-time path gives, on any
//! CPU and whether or not the AVX build below is taken (`nn::tests` check both).
//!
//! The hidden layers are computed two inputs at a time (64 accumulators: 8 AVX or 16 SSE
//! registers); the output layer for all of them together, one lane per input.

use super::{Layer, Mlp, OutputActivation};

/// The hidden width of the fast path.
pub(super) const H: usize = 32;
/// The most evaluations one call takes (the angular net's three axes at ±s is six).
pub const MAX_LANES: usize = 12;
/// [`MAX_LANES`] rounded up to whole AVX registers.
const LANES_PAD: usize = 16;
/// The widest input of the fast path.
pub const MAX_IN: usize = 16;

/// Whether `net` has the shape this module evaluates.
pub fn fits(net: &Mlp) -> bool {
    let l = &net.layers;
    l.len() == 3 && l[0].inputs <= MAX_IN && l[0].outputs == H && l[1].outputs == H && l[2].outputs == 1
}

/// One hidden layer for two inputs: `act = relu(b + Σ_i x_i W_i)`, summed in input order.
#[inline(always)]
fn hidden_pair(l: &Layer, x0: &[f32], x1: &[f32]) -> ([f32; H], [f32; H]) {
    let b: &[f32; H] = l.b[..H].try_into().expect("hidden width checked by fits()");
    let (mut a0, mut a1) = (*b, *b);
    for (i, row) in l.w.chunks_exact(H).enumerate().take(l.inputs) {
        let row: &[f32; H] = row.try_into().expect("chunks_exact(H)");
        let (v0, v1) = (x0[i], x1[i]);
        for o in 0..H {
            a0[o] += v0 * row[o];
            a1[o] += v1 * row[o];
        }
    }
    for o in 0..H {
        a0[o] = a0[o].max(0.0);
        a1[o] = a1[o].max(0.0);
    }
    (a0, a1)
}

/// The whole net for `xs.len()` inputs (each `inputs()` wide, at most [`MAX_LANES`]).
#[inline(always)]
fn forward_lanes_body(net: &Mlp, xs: &[[f32; MAX_IN]], ys: &mut [f32]) {
    let n = xs.len();
    let (l0, l1, l2) = (&net.layers[0], &net.layers[1], &net.layers[2]);
    // The second hidden layer's outputs unit-major (h2[i][lane]), so that the output layer
    // below runs across the lanes in registers.
    let mut h2 = [[0f32; LANES_PAD]; H];
    let mut k = 0;
    while k < n {
        // An odd count: the last input is paired with itself and the copy dropped.
        let j = if k + 1 < n { k + 1 } else { k };
        let (a, b) = hidden_pair(l0, &xs[k], &xs[j]);
        let (a, b) = hidden_pair(l1, &a, &b);
        for i in 0..H {
            h2[i][k] = a[i];
            h2[i][j] = b[i];
        }
        k += 2;
    }
    // Output layer: one 32-long chain per input, all of them side by side in the lanes of
    // `acc` (the padding lanes see zeros and are dropped). With the accumulators indexed
    // by the run-time count they lived in memory, and each add waited for the store of the
    // one before: 27 % of this kernel's perf samples sat on those stores (issue #16).
    let w: &[f32; H] = l2.w[..H].try_into().expect("output layer checked by fits()");
    let mut acc = [l2.b[0]; LANES_PAD];
    for (hi, wi) in h2.iter().zip(w) {
        for (a, h) in acc.iter_mut().zip(hi) {
            *a += h * wi;
        }
    }
    for (y, a) in ys.iter_mut().zip(&acc[..n]) {
        *y = match net.output {
            OutputActivation::Tanh => a.tanh(),
            OutputActivation::Linear => *a,
        };
    }
}

/// The same code compiled for AVX (8 lanes per register instead of 4). AVX, not AVX2 or
/// FMA: the body has no fused multiply-add to offer, and contracting would change bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn forward_lanes_avx(net: &Mlp, xs: &[[f32; MAX_IN]], ys: &mut [f32]) {
    forward_lanes_body(net, xs, ys);
}

/// Which build runs: the AVX one where the CPU has it (std caches the CPU check).
#[allow(unsafe_code)]
pub fn forward_lanes(net: &Mlp, xs: &[[f32; MAX_IN]], ys: &mut [f32]) {
    debug_assert!(fits(net) && xs.len() <= MAX_LANES && ys.len() >= xs.len());
    #[cfg(target_arch = "x86_64")]
    if avx_enabled() {
        // SAFETY: the CPU supports AVX (checked at run time just above); the function
        // is otherwise ordinary safe code.
        unsafe { forward_lanes_avx(net, xs, ys) };
        return;
    }
    forward_lanes_portable(net, xs, ys);
}

/// Whether the AVX build is used on this machine.
pub fn avx_enabled() -> bool {
    crate::cpu::has_avx()
}

/// The portable build (SSE2 on x86-64), whatever the CPU; also what tests and benchmarks
/// compare the AVX build with.
pub fn forward_lanes_portable(net: &Mlp, xs: &[[f32; MAX_IN]], ys: &mut [f32]) {
    forward_lanes_body(net, xs, ys);
}
