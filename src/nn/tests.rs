//! MLP tests: gradients against finite differences, batched vs single evaluation, Adam,
//! and the file round trip.

use super::*;
use crate::rng::component_rng;

fn net(out: OutputActivation) -> Mlp {
    Mlp::new(&[5, 32, 32, 3], out, &mut component_rng(1, "nn-test"))
}

fn batch_input(b: usize, n: usize) -> Vec<f32> {
    let mut r = component_rng(2, "nn-input");
    (0..b * n).map(|_| uniform(&mut r, -2.0, 2.0) as f32).collect()
}

/// Loss = Σ c_k y_k with fixed coefficients, evaluated in f64 from an f32 forward.
fn loss(m: &Mlp, x: &[f32], b: usize, c: &[f32]) -> f64 {
    let mut cache = Cache::default();
    m.forward(x, b, &mut cache);
    cache.output().iter().zip(c).map(|(y, c)| f64::from(*y) * f64::from(*c)).sum()
}

/// Central difference of `f` at 0 with step h, or `None` when the one-sided differences
/// disagree (a ReLU kink lies within the step, where the derivative does not exist).
fn central(f: impl Fn(f32) -> f64, h: f32) -> Option<f64> {
    let (fp, f0, fm) = (f(h), f(0.0), f(-h));
    let h = f64::from(h);
    let (fwd, bwd) = ((fp - f0) / h, (f0 - fm) / h);
    ((fwd - bwd).abs() <= 1e-3 + 1e-2 * fwd.abs().max(bwd.abs())).then_some((fp - fm) / (2.0 * h))
}

#[test]
fn gradients_match_central_finite_differences() {
    for out in [OutputActivation::Tanh, OutputActivation::Linear] {
        let m = net(out);
        let b = 4;
        let x = batch_input(b, 5);
        let c: Vec<f32> = (0..b * 3).map(|k| (k as f32 * 0.37).sin()).collect();
        let mut cache = Cache::default();
        m.forward(&x, b, &mut cache);
        let mut g = m.zero_grads();
        m.backward(&c, &mut cache, Some(&mut g));
        let input_grad = cache.input_grad().to_vec();
        let h = 2e-3f32;
        let mut checked = 0;
        for layer in 0..m.layers().len() {
            for idx in (0..m.layers()[layer].w.len()).step_by(7) {
                let Some(fd) = central(
                    |d| {
                        let mut p = m.clone();
                        p.layers[layer].w[idx] += d;
                        p.sync();
                        loss(&p, &x, b, &c)
                    },
                    h,
                ) else {
                    continue;
                };
                let an = f64::from(g.layers[layer].0[idx]);
                assert!((fd - an).abs() <= 2e-3 + 2e-2 * an.abs(), "{out:?} layer {layer} w[{idx}]: fd {fd} vs {an}");
                checked += 1;
            }
            for idx in 0..m.layers()[layer].b.len() {
                let Some(fd) = central(
                    |d| {
                        let mut p = m.clone();
                        p.layers[layer].b[idx] += d;
                        loss(&p, &x, b, &c)
                    },
                    h,
                ) else {
                    continue;
                };
                let an = f64::from(g.layers[layer].1[idx]);
                assert!((fd - an).abs() <= 2e-3 + 2e-2 * an.abs(), "{out:?} layer {layer} b[{idx}]: fd {fd} vs {an}");
                checked += 1;
            }
        }
        for idx in 0..x.len() {
            let Some(fd) = central(
                |d| {
                    let mut xp = x.clone();
                    xp[idx] += d;
                    loss(&m, &xp, b, &c)
                },
                h,
            ) else {
                continue;
            };
            let an = f64::from(input_grad[idx]);
            assert!((fd - an).abs() <= 2e-3 + 2e-2 * an.abs(), "{out:?} input[{idx}]: fd {fd} vs {an}");
        }
        assert!(checked > 200);
    }
}

#[test]
fn single_and_batched_evaluation_agree_bitwise() {
    let m = net(OutputActivation::Tanh);
    let x = batch_input(8, 5);
    let mut cache = Cache::default();
    m.forward(&x, 8, &mut cache);
    for s in 0..8 {
        let mut y = [0f32; 3];
        m.forward_one(&x[s * 5..(s + 1) * 5], &mut y);
        for (k, yk) in y.iter().enumerate() {
            assert_eq!(yk.to_bits(), cache.output()[s * 3 + k].to_bits());
            assert!(yk.abs() < 1.0);
        }
    }
}

#[test]
fn adam_fits_a_linear_map() {
    // Regress y = 0.5 x0 − x1 on random inputs; the loss must fall by 100×.
    let mut m = Mlp::new(&[2, 32, 32, 1], OutputActivation::Linear, &mut component_rng(3, "adam"));
    let mut opt = Adam::new(&m, 1e-3);
    let mut r = component_rng(4, "adam-data");
    let b = 64;
    let mut cache = Cache::default();
    let mut g = m.zero_grads();
    let mut first = None;
    let mut last = 0.0;
    for _ in 0..2000 {
        let x: Vec<f32> = (0..2 * b).map(|_| uniform(&mut r, -1.0, 1.0) as f32).collect();
        m.forward(&x, b, &mut cache);
        let dy: Vec<f32> =
            (0..b).map(|s| 2.0 * (cache.output()[s] - (0.5 * x[2 * s] - x[2 * s + 1])) / b as f32).collect();
        last = dy.iter().map(|d| f64::from(d * b as f32 / 2.0).powi(2)).sum::<f64>() / b as f64;
        first.get_or_insert(last);
        g.clear();
        m.backward(&dy, &mut cache, Some(&mut g));
        opt.step(&mut m, &g);
    }
    assert!(last < first.unwrap() / 100.0, "loss {} -> {last}", first.unwrap());
}

#[test]
fn soft_update_interpolates() {
    let a = net(OutputActivation::Tanh);
    let mut t = Mlp::new(&[5, 32, 32, 3], OutputActivation::Tanh, &mut component_rng(9, "other"));
    let before = t.layers()[0].w[0];
    t.soft_update(&a, 0.1);
    assert!((t.layers()[0].w[0] - (0.1 * a.layers()[0].w[0] + 0.9 * before)).abs() < 1e-7);
    t.soft_update(&a, 1.0);
    assert_eq!(t, a);
}

#[test]
fn saved_and_loaded_weights_give_bit_identical_outputs() {
    let m = net(OutputActivation::Tanh);
    let rec = TrainingRecord {
        command: "test".into(),
        seed: 1,
        episodes: 0,
        episode_steps: 0,
        vehicle: "cf2x".into(),
        control_dt_s: 0.02,
        physics_substeps: 10,
        replay_size: 0,
        batch_size: 0,
        gamma: 0.99,
        tau: 0.1,
        learning_rate: 1e-3,
        policy_noise: 0.2,
        noise_clip: 0.5,
        policy_delay: 2,
        exploration_noise: 0.1,
        random_steps: 0,
        final_return: 0.0,
        fieldpilot_version: "x".into(),
        kernel: "fused".into(),
    };
    let names = (0..5).map(|i| format!("x{i}")).collect();
    let pol = Policy { net: m.clone(), odd: true };
    let text = PolicyFile::new("test", names, &pol, rec).to_toml_string();
    let file = PolicyFile::from_toml_str(&text, "t").unwrap();
    assert_eq!(file.policy().unwrap(), pol);
    let back = file.network().unwrap();
    assert_eq!(back, m);
    let x = batch_input(1, 5);
    let (mut y1, mut y2) = ([0f32; 3], [0f32; 3]);
    m.forward_one(&x, &mut y1);
    back.forward_one(&x, &mut y2);
    assert_eq!(y1.map(f32::to_bits), y2.map(f32::to_bits));
    // Corrupt files are refused with a reason.
    assert!(PolicyFile::from_toml_str(&text.replace("inputs = 5", "inputs = 4"), "t").is_err());
    assert!(PolicyFile::from_toml_str(&text.replace("fieldpilot-policy", "x"), "t").is_err());
    assert!(PolicyFile::from_toml_str("", "t").is_err());
}

#[test]
fn odd_policies_are_odd_and_zero_at_zero() {
    let m = Mlp::new(&[3, 32, 32, 1], OutputActivation::Tanh, &mut component_rng(5, "odd"));
    let p = Policy { net: m, odd: true };
    assert_eq!(p.eval1(&[0.0, 0.0, 0.0]), 0.0);
    let x = [0.3f32, -1.2, 0.7];
    let nx = [-0.3f32, 1.2, -0.7];
    assert_eq!(p.eval1(&x), -p.eval1(&nx));
    assert!(p.eval1(&x).abs() < 1.0);
}

/// The interleaved inference path (`lanes`) against the one-at-a-time reference,
/// bitwise: every lane count, odd and plain policies, tanh and linear outputs, the shipped
/// input widths and the widest, inputs across the ReLU kinks, with the AVX build and the
/// portable one.
#[test]
fn interleaved_inference_is_bitwise_the_one_at_a_time_path() {
    let mut r = component_rng(7, "lanes-test");
    for (n_in, out, odd) in [
        (2, OutputActivation::Tanh, true),
        (6, OutputActivation::Tanh, true),
        (2, OutputActivation::Tanh, false),
        (16, OutputActivation::Linear, false),
        (7, OutputActivation::Linear, true),
    ] {
        let net = Mlp::new(&[n_in, 32, 32, 1], out, &mut r);
        assert!(lanes::fits(&net));
        let p = Policy { net, odd };
        for trial in 0..40 {
            let scale = [1e-3, 0.3, 3.0, 30.0][trial % 4];
            let xs: Vec<Vec<f32>> =
                (0..6).map(|_| (0..n_in).map(|_| (uniform(&mut r, -1.0, 1.0) * scale) as f32).collect()).collect();
            let want: Vec<u32> = xs.iter().map(|x| eval_single(&p.net, p.odd, x).to_bits()).collect();
            let got1 = p.eval_n([&xs[0]]).map(f32::to_bits);
            let got3 = p.eval_n([&xs[0], &xs[1], &xs[2]]).map(f32::to_bits);
            let got6 = p.eval_n([&xs[0], &xs[1], &xs[2], &xs[3], &xs[4], &xs[5]]).map(f32::to_bits);
            assert_eq!(got1[..], want[..1]);
            assert_eq!(got3[..], want[..3]);
            assert_eq!(got6[..], want[..6]);
            // The portable build gives the same bits as whatever build the CPU runs.
            let five: Vec<&[f32]> = xs[..5].iter().map(Vec::as_slice).collect();
            let (mut a, mut b) = ([0f32; 5], [0f32; 5]);
            lanes::forward_lanes(&p.net, &five, false, &mut a);
            lanes::forward_lanes_portable(&p.net, &five, false, &mut b);
            assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits));
            // Mirrored: net(x) and net(−x) side by side, in both builds.
            let (mut m, mut mp) = ([0f32; 6], [0f32; 6]);
            lanes::forward_lanes(&p.net, &five[..3], true, &mut m);
            lanes::forward_lanes_portable(&p.net, &five[..3], true, &mut mp);
            assert_eq!(m.map(f32::to_bits), mp.map(f32::to_bits));
            for k in 0..3 {
                let neg: Vec<f32> = xs[k].iter().map(|v| -v).collect();
                let (mut y, mut yn) = ([0f32], [0f32]);
                p.net.forward_one(&xs[k], &mut y);
                p.net.forward_one(&neg, &mut yn);
                assert_eq!((m[2 * k].to_bits(), m[2 * k + 1].to_bits()), (y[0].to_bits(), yn[0].to_bits()));
            }
            let mut one = [0f32];
            p.net.forward_one(&xs[4], &mut one);
            assert_eq!(a[4].to_bits(), one[0].to_bits());
        }
    }
    // Shapes the fast path does not take fall back to the reference.
    let wide = Policy { net: Mlp::new(&[3, 64, 1], OutputActivation::Tanh, &mut r), odd: true };
    assert!(!lanes::fits(&wide.net));
    let x = [0.1f32, -0.2, 0.3];
    assert_eq!(wide.eval_n([&x, &x])[1].to_bits(), eval_single(&wide.net, true, &x).to_bits());
}

/// The fused training kernel computes the reference's quantities (to rounding: its own
/// summation order and fused multiply-adds), the same bits in its AVX2+FMA and portable
/// builds, odd batch sizes included, and leaves the input gradient out unless asked.
#[test]
fn fused_kernel_matches_the_reference_and_is_the_same_in_every_build() {
    let mut r = component_rng(11, "fused-test");
    for (n_in, out, batch) in
        [(7, OutputActivation::Linear, 37), (6, OutputActivation::Tanh, 64), (2, OutputActivation::Tanh, 1)]
    {
        let net = Mlp::new(&[n_in, 32, 32, 1], out, &mut r);
        assert!(fused::supports(&net));
        let x: Vec<f32> = (0..batch * n_in).map(|_| uniform(&mut r, -2.0, 2.0) as f32).collect();
        let dy: Vec<f32> = (0..batch).map(|_| uniform(&mut r, -1.0, 1.0) as f32).collect();
        let (mut cr, mut cf, mut cp) = (Cache::default(), Cache::default(), Cache::default());
        net.forward(&x, batch, &mut cr);
        fused::forward(&net, &x, batch, &mut cf, false);
        fused::forward(&net, &x, batch, &mut cp, true);
        let close = |a: f32, b: f32, what: &str| {
            assert!((a - b).abs() <= 1e-4 * (1.0 + a.abs().max(b.abs())), "{what}: {a} vs {b}");
        };
        for (a, b) in cr.output().iter().zip(cf.output()) {
            close(*a, *b, "output");
        }
        assert_eq!(
            cf.output().iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            cp.output().iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        let (mut gr, mut gf, mut gp) = (net.zero_grads(), net.zero_grads(), net.zero_grads());
        net.backward(&dy, &mut cr, Some(&mut gr));
        fused::backward(&net, &dy, &mut cf, Some(&mut gf), true, false);
        fused::backward(&net, &dy, &mut cp, Some(&mut gp), true, true);
        for ((lr, lf), lp) in gr.layers.iter().zip(&gf.layers).zip(&gp.layers) {
            for (a, b) in lr.0.iter().zip(&lf.0).chain(lr.1.iter().zip(&lf.1)) {
                close(*a, *b, "parameter gradient");
            }
            assert_eq!(lf, lp, "AVX2+FMA and portable builds differ");
        }
        for (a, b) in cr.input_grad().iter().zip(cf.input_grad()) {
            close(*a, *b, "input gradient");
        }
        assert_eq!(cf.input_grad().len(), batch * n_in);
        assert_eq!(cf.input_grad(), cp.input_grad());
        fused::backward(&net, &dy, &mut cf, None, false, false);
        assert!(cf.input_grad().is_empty());
    }
}
