//! Micro-benchmarks of the flying core: `cargo bench --bench core`.
//!
//! Each case runs in batches; the median and the spread (min–max) of the per-call time
//! over the batches are printed, all cases side by side in one run (the machine is shared
//! and noisy: compare ratios within a run, not absolute numbers across runs).
#![allow(missing_docs, clippy::unwrap_used)]

use fieldpilot::control::{Controller, PositionTarget, Se3Controller};
use fieldpilot::math::Vec3;
use fieldpilot::nn::{Mlp, OutputActivation};
use fieldpilot::rng::component_rng;
use fieldpilot::sensors::{ScanConfig, ideal_proximity, scan};
use fieldpilot::sim::{SimConfig, TrialLimits, run_trial};
use fieldpilot::train::td3::{ReplayBuffer, Td3, Td3Config};
use fieldpilot::vehicle::{Quadrotor, RigidBodyState, VehicleParams};
use fieldpilot::world::scenario::{CrossingParams, crossing};
use std::hint::black_box;
use std::time::Instant;

fn bench(name: &str, batches: usize, per_batch: usize, mut f: impl FnMut()) {
    for _ in 0..per_batch.min(1000) {
        f();
    }
    let mut ns: Vec<f64> = (0..batches)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..per_batch {
                f();
            }
            t.elapsed().as_nanos() as f64 / per_batch as f64
        })
        .collect();
    ns.sort_by(f64::total_cmp);
    let fmt = |v: f64| {
        if v >= 1e6 {
            format!("{:.2} ms", v / 1e6)
        } else if v >= 1e3 {
            format!("{:.2} µs", v / 1e3)
        } else {
            format!("{v:.1} ns")
        }
    };
    println!(
        "{name:<48} median {:>10}   (min {}, max {}, {batches} batches × {per_batch})",
        fmt(ns[batches / 2]),
        fmt(ns[0]),
        fmt(ns[batches - 1])
    );
}

fn main() {
    let model = Quadrotor::new(VehicleParams::cf2x());
    let h = model.params().hover_rpm();
    let world = crossing(&CrossingParams::paper(0.7, 15), 1).unwrap();
    println!("fieldpilot core benchmarks ({} cylinders in the scan/proximity cases)", world.cylinders.len());

    let mut s = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 2.0), 0.0, h);
    s.body_rate_radps = Vec3::new(0.3, -0.2, 0.1);
    let rpm = [h * 1.01, h * 0.99, h * 1.0, h * 1.02];
    bench("RK4 physics step (Eq. 3-5)", 31, 20_000, || {
        black_box(model.step(black_box(&s), black_box(&rpm), 0.002));
    });

    let mut ctrl = Se3Controller::new(model.clone());
    let target = PositionTarget::hold(Vec3::new(5.0, -3.0, 2.5), 0.5);
    bench("SE(3) controller update + allocation", 31, 20_000, || {
        black_box(ctrl.update(black_box(&s), black_box(&target), 0.02));
    });

    let mut drl = fieldpilot::control::DrlCascade::shipped(model.clone());
    bench("DRL cascade update (shipped policies, 11 network evaluations)", 31, 20_000, || {
        black_box(drl.update(black_box(&s), black_box(&target), 0.02));
    });

    let mut out = Vec::new();
    let p = Vec3::new(1.0, 2.0, 2.5);
    bench("ideal proximity (all obstacles, d = 2 m)", 31, 20_000, || {
        ideal_proximity(black_box(&world), black_box(&p), &[], 2.0, &mut out);
        black_box(&out);
    });

    let cfg = ScanConfig::default();
    let mut rng = component_rng(0, "bench");
    bench("72-sector scan", 31, 2_000, || {
        black_box(scan(black_box(&world), black_box(&p), 0.3, &[], &cfg, &mut rng));
    });

    let actor = Mlp::new(&[6, 32, 32, 1], OutputActivation::Tanh, &mut component_rng(0, "bench-net"));
    let x = [0.3f32, -0.2, 0.1, 0.05, 0.02, -0.4];
    let mut y = [0f32];
    bench("MLP 6-32-32-1 inference (one evaluation)", 31, 100_000, || {
        actor.forward_one(black_box(&x), &mut y);
        black_box(&y);
    });

    let mut agent = Td3::new(6, 1, Td3Config::default(), 0, "bench");
    let mut buf = ReplayBuffer::new(6, 1, 10_000);
    let mut r = component_rng(1, "bench-buf");
    for _ in 0..10_000 {
        let s: Vec<f32> = (0..6).map(|_| fieldpilot::rng::uniform(&mut r, -1.0, 1.0) as f32).collect();
        let a = [fieldpilot::rng::uniform(&mut r, -1.0, 1.0) as f32];
        buf.push(&s, &a, 0.01, &s, false);
    }
    bench("TD3 update, batch 512, 6-dim state (2 critics, actor every 2nd)", 11, 50, || {
        black_box(agent.update(&buf));
    });

    let open = world.without_cylinders();
    bench("trial: 3 × SE(3) crossing, no cylinders", 11, 3, || {
        let mut c: Vec<Box<dyn Controller>> =
            (0..3).map(|_| Box::new(Se3Controller::new(model.clone())) as Box<dyn Controller>).collect();
        black_box(run_trial(&open, &model, &mut c, SimConfig::default(), TrialLimits::default()));
    });
}
