//! The training kernel (issue #16): batched forward and backward passes for the paper's
//! `n → 32 → 32 → 1` networks with fused multiply-adds, register-blocked.
//!
//! [`Kernel::Reference`](super::Kernel) is the original one-sample-at-a-time code
//! ([`Mlp::forward`], [`Mlp::backward`]), kept so that the shipped policies can be
//! retrained bit for bit and the benchmark can compare the two side by side.
//! [`Kernel::Fused`](super::Kernel) computes the same quantities in a fixed order of its
//! own, each product-and-add as one `f32::mul_add` (a single rounding):
//!
//! - forward: `a = b`, then `a = fma(x_i, W_i, a)` for inputs `i = 0, 1, …`; the
//!   output layer's dot product in eight interleaved partial sums (`dot32`);
//! - weight gradient: for each block of 64 samples, `Σ_s fma` over its samples in order
//!   from zero, added to the caller's accumulator block after block; bias gradient: plain
//!   sums in the same blocks;
//! - input gradient: `Σ_o fma` over outputs `o = 0, 1, …` from zero.
//!
//! The order does not depend on the CPU: the AVX2+FMA build below (taken after a run-time
//! check) and the portable one give the same bits. On an x86-64 CPU without FMA the
//! portable build computes each `mul_add` in software, exactly but slowly; there
//! `fieldpilot train --kernel reference` is the faster choice.

use super::lanes::{H, MAX_IN, fits};
use super::{Cache, Grads, Mlp, OutputActivation};

#[inline(always)]
fn fma(a: f32, b: f32, c: f32) -> f32 {
    a.mul_add(b, c)
}

/// A 32-wide layer for two samples: `a = b; a = fma(x_i, W_i, a)` over the inputs.
#[inline(always)]
fn layer_pair(w: &[f32], b: &[f32], n_in: usize, x0: &[f32], x1: &[f32]) -> ([f32; H], [f32; H]) {
    let b: &[f32; H] = b[..H].try_into().expect("hidden width checked by fits()");
    let (mut a0, mut a1) = (*b, *b);
    for (i, row) in w.chunks_exact(H).enumerate().take(n_in) {
        let row: &[f32; H] = row.try_into().expect("chunks_exact(H)");
        let (v0, v1) = (x0[i], x1[i]);
        for o in 0..H {
            a0[o] = fma(v0, row[o], a0[o]);
            a1[o] = fma(v1, row[o], a1[o]);
        }
    }
    for o in 0..H {
        a0[o] = a0[o].max(0.0);
        a1[o] = a1[o].max(0.0);
    }
    (a0, a1)
}

#[inline(always)]
fn forward_body(net: &Mlp, n: usize, acts: &mut [Vec<f32>]) {
    let (l0, l1, l2) = (&net.layers[0], &net.layers[1], &net.layers[2]);
    let n_in = l0.inputs;
    let (x, rest) = acts.split_at_mut(1);
    let (a1, rest) = rest.split_at_mut(1);
    let (a2, a3) = rest.split_at_mut(1);
    let (x, a1, a2, a3) = (&x[0], &mut a1[0], &mut a2[0], &mut a3[0]);
    let w2: &[f32; H] = l2.w[..H].try_into().expect("output layer checked by fits()");
    let tanh = net.output == OutputActivation::Tanh;
    let bias = l2.b[0];
    let mut s = 0;
    while s < n {
        let t = if s + 1 < n { s + 1 } else { s };
        let (h0, h1) = layer_pair(&l0.w, &l0.b, n_in, &x[s * n_in..(s + 1) * n_in], &x[t * n_in..(t + 1) * n_in]);
        let (g0, g1) = layer_pair(&l1.w, &l1.b, H, &h0, &h1);
        a1[s * H..(s + 1) * H].copy_from_slice(&h0);
        a2[s * H..(s + 1) * H].copy_from_slice(&g0);
        a3[s] = output(&g0, w2, bias, tanh);
        if t != s {
            a1[t * H..(t + 1) * H].copy_from_slice(&h1);
            a2[t * H..(t + 1) * H].copy_from_slice(&g1);
            a3[t] = output(&g1, w2, bias, tanh);
        }
        s += 2;
    }
}

/// The output unit (a function, not a closure: closures do not inherit the caller's
/// target features, and `mul_add` outside them is a software call).
#[inline(always)]
fn output(h: &[f32; H], w: &[f32; H], bias: f32, tanh: bool) -> f32 {
    let y = dot32(h, w) + bias;
    if tanh { y.tanh() } else { y }
}

/// `Σ_i h_i w_i` in a fixed order that one AVX register computes without shuffling
/// inside the loop: eight partial sums `p_j = Σ_b h_{8b+j} w_{8b+j}` (fused, b = 0…3),
/// then `((p0 + p4) + (p2 + p6)) + ((p1 + p5) + (p3 + p7))`.
#[inline(always)]
fn dot32(h: &[f32; H], w: &[f32; H]) -> f32 {
    let mut p = [0f32; 8];
    for b in 0..H / 8 {
        for j in 0..8 {
            p[j] = fma(h[8 * b + j], w[8 * b + j], p[j]);
        }
    }
    ((p[0] + p[4]) + (p[2] + p[6])) + ((p[1] + p[5]) + (p[3] + p[7]))
}

/// `dW += Xᵀ G` for an `n_in`-input, 32-output layer (X: n × n_in, G: n × 32), two
/// rows of dW in registers at a time; `db += Σ_s G_s`.
#[inline(always)]
fn weight_grad(x: &[f32], g: &[f32], n: usize, n_in: usize, dw: &mut [f32], db: &mut [f32]) {
    let mut i = 0;
    while i < n_in {
        let j = if i + 1 < n_in { i + 1 } else { i };
        let (mut r0, mut r1) = ([0f32; H], [0f32; H]);
        for s in 0..n {
            let gs: &[f32; H] = g[s * H..(s + 1) * H].try_into().expect("H-wide rows");
            let (v0, v1) = (x[s * n_in + i], x[s * n_in + j]);
            for o in 0..H {
                r0[o] = fma(v0, gs[o], r0[o]);
                r1[o] = fma(v1, gs[o], r1[o]);
            }
        }
        for (d, v) in dw[i * H..(i + 1) * H].iter_mut().zip(&r0) {
            *d += v;
        }
        if j != i {
            for (d, v) in dw[j * H..(j + 1) * H].iter_mut().zip(&r1) {
                *d += v;
            }
        }
        i += 2;
    }
    let mut sum = [0f32; H];
    for gs in g[..n * H].chunks_exact(H) {
        for (a, v) in sum.iter_mut().zip(gs) {
            *a += v;
        }
    }
    for (d, v) in db.iter_mut().zip(&sum) {
        *d += v;
    }
}

/// `GI_s = Σ_o G_so Wᵀ_o` for a 32-output layer with 32 inputs or at most `MAX_IN` (wt:
/// output-major 32 × n_in), two samples at a time, then zeroed where the layer's input `x ≤ 0` (the
/// ReLU before it) when `relu`.
#[inline(always)]
fn input_grad(g: &[f32], wt: &[f32], x: &[f32], n: usize, n_in: usize, relu: bool, gi: &mut [f32]) {
    if n_in == H {
        input_grad_rows::<H>(g, wt, x, n, H, relu, gi);
        return;
    }
    // The input layer (`fits` bounds it by MAX_IN): weights copied into rows padded with
    // zeros to a fixed width; the padding lanes' sums are dropped.
    debug_assert!(n_in <= MAX_IN);
    let mut w = [0f32; H * MAX_IN];
    for o in 0..H {
        w[o * MAX_IN..o * MAX_IN + n_in].copy_from_slice(&wt[o * n_in..(o + 1) * n_in]);
    }
    input_grad_rows::<MAX_IN>(g, &w, x, n, n_in, relu, gi);
}

/// [`input_grad`] over weight rows `W` wide (output-major, `W ≥ n_in`): `Σ_o` from zero
/// over o = 0, 1, …, with accumulators of a fixed length so that they stay in registers
/// (with the layer's run-time width each fused multiply-add loaded and stored its
/// accumulator, issue #16). Only the first `n_in` sums are kept.
#[inline(always)]
fn input_grad_rows<const W: usize>(
    g: &[f32],
    wt: &[f32],
    x: &[f32],
    n: usize,
    n_in: usize,
    relu: bool,
    gi: &mut [f32],
) {
    let mut s = 0;
    while s < n {
        let t = if s + 1 < n { s + 1 } else { s };
        let (mut a0, mut a1) = ([0f32; W], [0f32; W]);
        let (g0, g1): (&[f32; H], &[f32; H]) = (
            g[s * H..(s + 1) * H].try_into().expect("H-wide rows"),
            g[t * H..(t + 1) * H].try_into().expect("H-wide rows"),
        );
        for o in 0..H {
            let col: &[f32; W] = wt[o * W..(o + 1) * W].try_into().expect("W-wide rows");
            let (v0, v1) = (g0[o], g1[o]);
            for k in 0..W {
                a0[k] = fma(v0, col[k], a0[k]);
                a1[k] = fma(v1, col[k], a1[k]);
            }
        }
        store_grad(&a0[..n_in], &x[s * n_in..(s + 1) * n_in], relu, &mut gi[s * n_in..(s + 1) * n_in]);
        if t != s {
            store_grad(&a1[..n_in], &x[t * n_in..(t + 1) * n_in], relu, &mut gi[t * n_in..(t + 1) * n_in]);
        }
        s += 2;
    }
}

/// `out = a`, zero where the layer's input `x ≤ 0` when `relu` (the ReLU before it).
#[inline(always)]
fn store_grad(a: &[f32], x: &[f32], relu: bool, out: &mut [f32]) {
    for ((d, v), xv) in out.iter_mut().zip(a).zip(x) {
        *d = if relu && *xv <= 0.0 { 0.0 } else { *v };
    }
}

#[inline(always)]
fn backward_body(net: &Mlp, dy: &[f32], cache: &mut Cache, grads: Option<&mut Grads>, want_input_grad: bool) {
    let n = cache.batch;
    let (l0, l1, l2) = (&net.layers[0], &net.layers[1], &net.layers[2]);
    let n_in = l0.inputs;
    cache.grads.resize(4, Vec::new());
    let (g0, rest) = cache.grads.split_at_mut(1);
    let (g1, rest) = rest.split_at_mut(1);
    let (g2, g3) = rest.split_at_mut(1);
    let (g0, g1, g2, g3) = (&mut g0[0], &mut g1[0], &mut g2[0], &mut g3[0]);
    let acts = &cache.acts;
    // Through the output activation.
    g3.clear();
    g3.extend_from_slice(&dy[..n]);
    if net.output == OutputActivation::Tanh {
        for (gv, y) in g3.iter_mut().zip(&acts[3]) {
            *gv *= 1.0 - y * y;
        }
    }
    g0.clear();
    if want_input_grad {
        g0.resize(n * n_in, 0.0);
    }
    g2.resize(BLOCK * H, 0.0);
    g1.resize(BLOCK * H, 0.0);
    let w2: &[f32; H] = l2.w[..H].try_into().expect("output layer checked by fits()");
    let mut grads = grads;
    // Block by block, so that a block's activations and gradients stay in L1 through all
    // three layers.
    let mut b0 = 0;
    while b0 < n {
        let m = BLOCK.min(n - b0);
        let x0 = &acts[0][b0 * n_in..(b0 + m) * n_in];
        let x1 = &acts[1][b0 * H..(b0 + m) * H];
        let x2 = &acts[2][b0 * H..(b0 + m) * H];
        let gb3 = &g3[b0..b0 + m];
        // Output layer (32 → 1).
        if let Some(gr) = grads.as_deref_mut() {
            let (dw, db) = &mut gr.layers[2];
            let mut acc = [0f32; H];
            let mut sb = 0f32;
            for (row, &gv) in x2.chunks_exact(H).zip(gb3) {
                for (a, xv) in acc.iter_mut().zip(row) {
                    *a = fma(*xv, gv, *a);
                }
                sb += gv;
            }
            for (d, v) in dw.iter_mut().zip(&acc) {
                *d += v;
            }
            db[0] += sb;
        }
        // dL/d(pre-activation of layer 1) = g3 · w2, through layer 1's ReLU.
        // The product is taken in every lane and then selected (the same values as taking it
        // only where the unit is active): written as a branch per element, the compiler kept
        // the branches, scalar and mispredicted on the ReLU's random pattern: half of this
        // function's perf samples (issue #16).
        let gb2 = &mut g2[..m * H];
        for ((out, &gv), xrow) in gb2.chunks_exact_mut(H).zip(gb3).zip(x2.chunks_exact(H)) {
            let out: &mut [f32; H] = out.try_into().expect("chunks_exact(H)");
            let xrow: &[f32; H] = xrow.try_into().expect("chunks_exact(H)");
            for o in 0..H {
                let p = gv * w2[o];
                out[o] = if xrow[o] <= 0.0 { 0.0 } else { p };
            }
        }
        // Layer 1 (32 → 32).
        if let Some(gr) = grads.as_deref_mut() {
            let (dw, db) = &mut gr.layers[1];
            weight_grad(x1, gb2, m, H, dw, db);
        }
        let gb1 = &mut g1[..m * H];
        input_grad(gb2, &l1.wt, x1, m, H, true, gb1);
        // Layer 0 (n_in → 32).
        if let Some(gr) = grads.as_deref_mut() {
            let (dw, db) = &mut gr.layers[0];
            weight_grad(x0, gb1, m, n_in, dw, db);
        }
        if want_input_grad {
            input_grad(gb1, &l0.wt, x0, m, n_in, false, &mut g0[b0 * n_in..(b0 + m) * n_in]);
        }
        b0 += m;
    }
}

/// Samples per block of the backward pass (64 × 32 floats = 8 KiB per array).
const BLOCK: usize = 64;

fn forward_portable(net: &Mlp, n: usize, acts: &mut [Vec<f32>]) {
    forward_body(net, n, acts);
}

fn backward_portable(net: &Mlp, dy: &[f32], cache: &mut Cache, grads: Option<&mut Grads>, want: bool) {
    backward_body(net, dy, cache, grads, want);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn forward_fma(net: &Mlp, n: usize, acts: &mut [Vec<f32>]) {
    forward_body(net, n, acts);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn backward_fma(net: &Mlp, dy: &[f32], cache: &mut Cache, grads: Option<&mut Grads>, want: bool) {
    backward_body(net, dy, cache, grads, want);
}

/// Whether the AVX2+FMA build is used on this machine (std caches the CPU check).
pub fn fma_enabled() -> bool {
    crate::cpu::has_avx2_fma()
}

/// Whether [`forward`] and [`backward`] take `net` (else the caller uses the reference).
pub fn supports(net: &Mlp) -> bool {
    fits(net)
}

/// The fused forward pass over `batch` inputs, leaving what [`backward`] needs in `cache`
/// (the same layout as [`Mlp::forward`]).
#[allow(unsafe_code)]
pub fn forward(net: &Mlp, x: &[f32], batch: usize, cache: &mut Cache, portable: bool) {
    debug_assert!(supports(net) && x.len() == batch * net.inputs());
    cache.batch = batch;
    cache.acts.resize(4, Vec::new());
    cache.acts[0].clear();
    cache.acts[0].extend_from_slice(x);
    cache.acts[1].resize(batch * H, 0.0);
    cache.acts[2].resize(batch * H, 0.0);
    cache.acts[3].resize(batch, 0.0);
    #[cfg(target_arch = "x86_64")]
    if !portable && fma_enabled() {
        // SAFETY: AVX2 and FMA were detected at run time; the body is safe code.
        unsafe { forward_fma(net, batch, &mut cache.acts) };
        return;
    }
    let _ = portable;
    forward_portable(net, batch, &mut cache.acts);
}

/// The fused backward pass for the last [`forward`] in `cache`: adds parameter gradients
/// into `grads` when given; computes dL/d(input) into `cache.input_grad()` only when
/// `want_input_grad` (TD3 needs it only for the critic in the actor's update).
#[allow(unsafe_code)]
pub fn backward(
    net: &Mlp,
    dy: &[f32],
    cache: &mut Cache,
    grads: Option<&mut Grads>,
    want_input_grad: bool,
    portable: bool,
) {
    #[cfg(target_arch = "x86_64")]
    if !portable && fma_enabled() {
        // SAFETY: AVX2 and FMA were detected at run time; the body is safe code.
        unsafe { backward_fma(net, dy, cache, grads, want_input_grad) };
        return;
    }
    let _ = portable;
    backward_portable(net, dy, cache, grads, want_input_grad);
}
