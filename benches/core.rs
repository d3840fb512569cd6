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
use fieldpilot::sensors::{ClusterParams, ScanConfig, ideal_proximity, scan, scan_obstacles};
use fieldpilot::sim::{SimConfig, TrialLimits, run_trial};
use fieldpilot::train::td3::{ReplayBuffer, Td3, Td3Config};
use fieldpilot::vehicle::{Quadrotor, RigidBodyState, VehicleParams};
use fieldpilot::world::scenario::{CrossingParams, crossing};
use std::hint::black_box;
use std::time::Instant;

/// `cargo bench --bench core -- PATTERN` runs only the cases whose name contains PATTERN.
fn selected(name: &str) -> bool {
    std::env::args().skip(1).find(|a| !a.starts_with('-')).is_none_or(|p| name.contains(&p))
}

/// Runs a case and returns its median per call (ns), `None` when the name filter skipped it.
fn bench(name: &str, batches: usize, per_batch: usize, mut f: impl FnMut()) -> Option<f64> {
    if !selected(name) {
        return None;
    }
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
    Some(ns[batches / 2])
}

/// Prints issue #16's target for the case just run beside its median: `per` calls of the
/// case per unit of the target (4 for a four-vehicle call), `at_most` the bound in ns per
/// unit (`false`: a rate bound, units per second at least).
fn report_target(median_ns: Option<f64>, per: f64, bound: f64, at_most: bool, what: &str) {
    let Some(m) = median_ns else { return };
    let (value, met) = if at_most { (m / per, m / per <= bound) } else { (1e9 * per / m, 1e9 * per / m >= bound) };
    let unit = if at_most { "ns" } else { "/s" };
    println!("  target {what}: {bound} {unit}; this run {value:.1} {unit}: {}", if met { "met" } else { "not met" });
}

fn main() {
    let model = Quadrotor::new(VehicleParams::cf2x());
    let h = model.params().hover_rpm();
    let world = crossing(&CrossingParams::paper(0.7, 15), 1).unwrap();
    println!("fieldpilot core benchmarks ({} cylinders in the scan/proximity cases)", world.cylinders.len());

    let mut s = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 2.0), 0.0, h);
    s.body_rate_radps = Vec3::new(0.3, -0.2, 0.1);
    let rpm = [h * 1.01, h * 0.99, h * 1.0, h * 1.02];
    let m = bench("RK4 physics step (Eq. 3-5)", 31, 20_000, || {
        black_box(model.step(black_box(&s), black_box(&rpm), 0.002));
    });
    report_target(m, 1.0, 80.0, true, "RK4 step per vehicle ≤");

    // Issue #16: four vehicles per call, one per AVX lane, bitwise the step above; the
    // time per call (divide by 4 for the time per vehicle) and the one-at-a-time path.
    let lm = fieldpilot::vehicle::lanes::LaneModel::new(&model);
    let mut s4 = [s; fieldpilot::vehicle::lanes::LANES];
    for (l, st) in s4.iter_mut().enumerate() {
        st.position_m.x += l as f64;
    }
    let rpm4 = [rpm; fieldpilot::vehicle::lanes::LANES];
    for (label, portable) in [("AVX lanes", false), ("one at a time", true)] {
        let m = bench(&format!("RK4 physics step × 4 vehicles, {label}"), 31, 5_000, || {
            black_box(fieldpilot::vehicle::lanes::step_lanes(
                &lm,
                black_box(&s4).each_ref(),
                black_box(&rpm4).each_ref(),
                0.002,
                portable,
            ));
        });
        report_target(m, 4.0, 80.0, true, "RK4 step per vehicle ≤");
    }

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

    // Issue #28: the exact box distance (≤ 30 ns), a scan among walls and shelves.
    let wall = fieldpilot::world::ObstacleBox::new([1.0, 2.0, 2.5], [6.0, 0.2, 5.0], 30.0);
    let m = bench("box: closest point and signed distance", 31, 200_000, || {
        black_box(wall.nearest(black_box(0.3), black_box(-0.7)));
    });
    report_target(m, 1.0, 30.0, true, "box distance ≤");
    planner_benches();
    env_benches(&model);
    let warehouse =
        fieldpilot::world::World::from_toml_str(include_str!("../missions/worlds/warehouse.toml"), "warehouse.toml")
            .unwrap();
    let in_aisle = Vec3::new(9.0, 1.75, 2.5);
    bench("72-sector scan, warehouse aisle (14 boxes)", 31, 2_000, || {
        black_box(scan(black_box(&warehouse), black_box(&in_aisle), 0.3, &[], &cfg, &mut rng));
    });
    bench("ideal proximity, warehouse aisle", 31, 20_000, || {
        ideal_proximity(black_box(&warehouse), black_box(&in_aisle), &[], 2.0, &mut out);
        black_box(&out);
    });

    let actor = Mlp::new(&[6, 32, 32, 1], OutputActivation::Tanh, &mut component_rng(0, "bench-net"));
    let x = [0.3f32, -0.2, 0.1, 0.05, 0.02, -0.4];
    let mut y = [0f32];
    bench("MLP 6-32-32-1 inference (one evaluation)", 31, 100_000, || {
        actor.forward_one(black_box(&x), &mut y);
        black_box(&y);
    });
    // Issue #16: the interleaved kernel beside the one-at-a-time reference above, per
    // call of an odd actor for two states (four evaluations), AVX build and portable one.
    let odd = fieldpilot::nn::Policy { net: actor.clone(), odd: true };
    let x2 = [-0.1f32, 0.4, 0.2, -0.05, 0.01, 0.3];
    bench("odd actor, 2 states one at a time (4 evaluations)", 31, 50_000, || {
        black_box((odd.eval1(black_box(&x)), odd.eval1(black_box(&x2))));
    });
    bench("odd actor, 2 states interleaved (4 evaluations)", 31, 50_000, || {
        black_box(odd.eval_n([black_box(&x[..]), black_box(&x2[..])]));
    });
    let mut ys = [0f32; 4];
    bench("the same 4 interleaved, portable build", 31, 50_000, || {
        fieldpilot::nn::lanes::forward_lanes_portable(
            black_box(&actor),
            &[black_box(&x), black_box(&x2)],
            true,
            &mut ys,
        );
        black_box(&ys);
    });
    println!("  (AVX build in use: {})", fieldpilot::nn::lanes::avx_enabled());

    // The training kernel's two passes alone, for a critic (7 → 32 → 32 → 1) over a batch
    // of 512: what the TD3 update is made of (issue #16).
    let critic = Mlp::new(&[7, 32, 32, 1], OutputActivation::Linear, &mut component_rng(0, "bench-critic"));
    let mut kr = component_rng(2, "bench-kernel");
    let xb: Vec<f32> = (0..512 * 7).map(|_| fieldpilot::rng::uniform(&mut kr, -1.0, 1.0) as f32).collect();
    let dy: Vec<f32> = (0..512).map(|_| fieldpilot::rng::uniform(&mut kr, -1.0, 1.0) as f32).collect();
    let mut cache = fieldpilot::nn::Cache::default();
    let mut grads = critic.zero_grads();
    let fused = fieldpilot::nn::Kernel::Fused;
    bench("fused forward, critic 7-32-32-1, batch 512", 31, 200, || {
        critic.forward_with(fused, black_box(&xb), 512, &mut cache);
        black_box(cache.output());
    });
    bench("fused backward (weights + input), same critic", 31, 200, || {
        critic.backward_with(fused, black_box(&dy), &mut cache, Some(&mut grads), true);
        black_box(&grads);
    });
    bench("fused backward (weights only), same critic", 31, 200, || {
        critic.backward_with(fused, black_box(&dy), &mut cache, Some(&mut grads), false);
        black_box(&grads);
    });
    bench("fused backward (input only), same critic", 31, 200, || {
        critic.backward_with(fused, black_box(&dy), &mut cache, None, true);
        black_box(&cache);
    });

    let mut agent = Td3::new(6, 1, Td3Config::default(), 0, "bench");
    let mut buf = ReplayBuffer::new(6, 1, 10_000);
    let mut r = component_rng(1, "bench-buf");
    for _ in 0..10_000 {
        let s: Vec<f32> = (0..6).map(|_| fieldpilot::rng::uniform(&mut r, -1.0, 1.0) as f32).collect();
        let a = [fieldpilot::rng::uniform(&mut r, -1.0, 1.0) as f32];
        buf.push(&s, &a, 0.01, &s, false);
    }
    let m = bench("TD3 update, batch 512, 6-dim state (2 critics, actor every 2nd)", 11, 50, || {
        black_box(agent.update(&buf));
    });
    report_target(m, 1.0, 3600.0, false, "TD3 updates per second ≥");
    // Two cores: the hand-off to `fieldpilot train`'s helper thread, and an update with the
    // second critic and half the target actor's batch on it (the same result bit for bit).
    {
        let h = fieldpilot::train::helper::Helper::start("bench").unwrap();
        let mut v = Some(Box::new(0u64));
        bench("helper thread: one small job there and back", 31, 2000, || {
            let mut b = v.take().unwrap();
            let t = h.submit(move || {
                *b += 1;
                b
            });
            v = Some(h.wait(t));
        });
    }
    let helper = fieldpilot::train::td3::Td3Helper::start().unwrap();
    let mut agent = Td3::new(6, 1, Td3Config::default(), 0, "bench");
    bench("TD3 update, batch 512, with the helper thread (2 cores)", 11, 50, || {
        black_box(agent.update_with(&buf, Some(&helper)));
    });
    let odd = Td3Config { odd_actor: true, ..Td3Config::default() };
    let mut agent = Td3::new(6, 1, odd, 0, "bench");
    bench("TD3 update, odd actor, fused, with the helper", 11, 50, || {
        black_box(agent.update_with(&buf, Some(&helper)));
    });
    drop(helper);
    // Issue #16: the reference kernel (above: the default is now the fused one) beside the
    // fused one, two rounds alternating; the odd actor doubles its batch (the horizontal net).
    for round in 1..=2 {
        for kernel in [fieldpilot::nn::Kernel::Reference, fieldpilot::nn::Kernel::Fused] {
            let cfg = Td3Config { kernel, odd_actor: true, ..Td3Config::default() };
            let mut agent = Td3::new(6, 1, cfg, 0, "bench");
            bench(&format!("TD3 update, odd actor, {} kernel, round {round}", kernel.name()), 11, 50, || {
                black_box(agent.update(&buf));
            });
        }
    }

    let open = world.without_obstacles();
    bench("trial: 3 × SE(3) crossing, no cylinders", 11, 3, || {
        let mut c: Vec<Box<dyn Controller>> =
            (0..3).map(|_| Box::new(Se3Controller::new(model.clone())) as Box<dyn Controller>).collect();
        black_box(run_trial(&open, &model, &mut c, SimConfig::default(), TrialLimits::default()));
    });

    // The paper's controller per vehicle and control step (issue #4's µs/vehicle step).
    let mut apf = fieldpilot::control::ApfDrlController::try_new(
        fieldpilot::control::DrlCascade::shipped(model.clone()),
        fieldpilot::control::AvoidParams::default(),
    )
    .unwrap();
    let mut sensed = Vec::new();
    let near = Vec3::new(-3.0, 0.5, 2.5);
    ideal_proximity(&world, &near, &[], 2.0, &mut sensed);
    let s_near = RigidBodyState { position_m: near, ..s };
    println!("  ({} obstacles within 2 m of the APF test point)", sensed.len());
    bench("APF + DRL update (Eq. 17-25 + cascade)", 31, 20_000, || {
        apf.sense(black_box(&sensed));
        black_box(apf.update(black_box(&s_near), black_box(&target), 0.02));
    });
    // fieldpilot's method (issue #15: at most 1 µs more than controller 1), side by side.
    let mut fp = fieldpilot::control::ApfDrlController::try_new(
        fieldpilot::control::DrlCascade::shipped(model.clone()),
        fieldpilot::control::AvoidParams::fieldpilot(),
    )
    .unwrap();
    for round in 1..=2 {
        bench(&format!("controller 1 update, round {round}"), 31, 20_000, || {
            apf.sense(black_box(&sensed));
            black_box(apf.update(black_box(&s_near), black_box(&target), 0.02));
        });
        bench(&format!("fieldpilot's method update, round {round}"), 31, 20_000, || {
            fp.sense(black_box(&sensed));
            black_box(fp.update(black_box(&s_near), black_box(&target), 0.02));
        });
    }
    // Issue #29, rules 8 and 9: the uwb preset's 40 ms flown forward (two periods of commands
    // through the model, 10 RK4 steps each) and the observer's one-period flight, with an
    // estimate that changes at every call (two states in turn) so that both run.
    let mut late = fieldpilot::control::ApfDrlController::try_new(
        fieldpilot::control::DrlCascade::shipped(model.clone()),
        fieldpilot::control::AvoidParams::fieldpilot(),
    )
    .unwrap();
    late.set_estimate_delay(0.04, 0.02);
    let s_next = RigidBodyState { position_m: near + Vec3::new(0.01, 0.0, 0.0), ..s_near };
    let mut flip = false;
    for round in 1..=2 {
        bench(&format!("fieldpilot's method update, on time, round {round}"), 31, 20_000, || {
            fp.sense(black_box(&sensed));
            black_box(fp.update(black_box(&s_near), black_box(&target), 0.02));
        });
        bench(&format!("fieldpilot's method update, 40 ms late (rules 8 + 9), round {round}"), 31, 20_000, || {
            flip = !flip;
            late.sense(black_box(&sensed));
            black_box(late.update(black_box(if flip { &s_near } else { &s_next }), black_box(&target), 0.02));
        });
    }
    let m = bench("APF + DRL vehicle step incl. ideal proximity", 31, 20_000, || {
        ideal_proximity(black_box(&world), black_box(&near), &[], 2.0, &mut out);
        apf.sense(&out);
        black_box(apf.update(black_box(&s_near), black_box(&target), 0.02));
    });
    report_target(m, 1.0, 1000.0, true, "vehicle control step ≤");
    // Issue #28: the same step with what realism adds per vehicle and step — PX4 SIH's
    // estimate (the filter, the fixes due, the delay line), the readings placed by it, and the
    // wind's gusts (the physics' air load is the sim's, not the controller's) — side by side.
    {
        use fieldpilot::estimate::{EstimateParams, EstimatePreset, Estimator};
        use fieldpilot::sensors::seen_by_estimate;
        let mut est = Estimator::new(EstimateParams::preset(EstimatePreset::Px4Sih), component_rng(1, "bench-est"));
        let mut gusts = fieldpilot::wind::Gusts::new(
            &fieldpilot::wind::WindParams::new(2.0, 90.0),
            0.02,
            component_rng(1, "bench-wind"),
        );
        for round in 1..=2 {
            let m0 = bench(&format!("vehicle control step (truth, still air), round {round}"), 31, 20_000, || {
                ideal_proximity(black_box(&world), black_box(&near), &[], 2.0, &mut out);
                apf.sense(&out);
                black_box(apf.update(black_box(&s_near), black_box(&target), 0.02));
            });
            let m1 =
                bench(&format!("vehicle control step, px4-sih estimate + wind, round {round}"), 31, 20_000, || {
                    black_box(gusts.step());
                    let e = est.step(black_box(&s_near), 0.02);
                    ideal_proximity(black_box(&world), black_box(&near), &[], 2.0, &mut out);
                    for r in out.iter_mut() {
                        *r = seen_by_estimate(r, &s_near, &e.state);
                    }
                    apf.sense(&out);
                    black_box(apf.update(black_box(&e.state), black_box(&target), 0.02));
                });
            if let (Some(a), Some(b)) = (m0, m1) {
                println!("  realism costs {:.1} % of a control step (target: ≤ 20 %)", (b / a - 1.0) * 100.0);
            }
        }
    }
    let sc = scan(&world, &near, 0.3, &[], &cfg, &mut rng);
    bench("scan clustering into obstacles", 31, 20_000, || {
        scan_obstacles(black_box(&sc), &near, 0.3, &ClusterParams::default(), 2.0, &mut out);
        black_box(&out);
    });

    // Trials/s of the paper's crossing protocol, 1 vs 2 worker threads, same 8 trials.
    use fieldpilot::eval::experiment::{Experiment, run};
    use fieldpilot::eval::tables::{Table, cells};
    let cascade = fieldpilot::control::DrlCascade::shipped(model.clone());
    let c = cells(Table::Crossing, &fieldpilot::control::AvoidParams::default(), &[(0.7, 12)], &[]);
    let c1 = vec![c[0].clone()];
    for threads in [1, 2].into_iter().filter(|t| selected(&format!("crossing trials, {t} thread(s)"))) {
        let e = Experiment { cells: c1.clone(), trials: 8, seed: 1, threads };
        let mut per_trial = Vec::new();
        for _ in 0..5 {
            let t = Instant::now();
            black_box(run(&model, &cascade, &e, &|_, _| {}));
            per_trial.push(t.elapsed().as_secs_f64() / 8.0);
        }
        per_trial.sort_by(f64::total_cmp);
        println!(
            "{:<48} median {:>7.1} trials/s   (min {:.1}, max {:.1}, 5 runs × 8 trials of (0.7, 12) c1)",
            format!("crossing trials, {threads} thread(s)"),
            1.0 / per_trial[2],
            1.0 / per_trial[4],
            1.0 / per_trial[0]
        );
    }

    if selected("bridge control tick") || selected("OBSTACLE_DISTANCE bytes in") {
        bridge_benches(&model, &world);
    }
}

/// Per-call timings (ns) → (median, p99).
/// Issue #29: the planning layer's step while the field makes progress (the map only), and a
/// search on every call, stalled 0.6 m in front of a wall of which 6 m are known (its foot
/// points gathered as the ideal proximity shows them along it); the goal 6 m beyond.
fn planner_benches() {
    use fieldpilot::control::planner::{PlanParams, Planner};
    use fieldpilot::sensors::{ObstacleId, ProximityReading};
    let flat = |x: f64, y: f64| ProximityReading {
        id: ObstacleId::Box(0),
        closest_point_m: Vec3::new(x, y, 2.5),
        horizontal_distance_m: 0.6,
        surface_radius_m: f64::INFINITY,
    };
    let goal = Vec3::new(6.0, 0.0, 2.5);
    // (Never stalled: the map's update and the progress watch alone.)
    let mut p = Planner::try_new(PlanParams { stall_s: 1e9, ..PlanParams::default() }).unwrap();
    let r = [flat(0.6, 0.0)];
    let mut k = 0u32;
    bench("planner step, field progressing (map update only)", 31, 20_000, || {
        k += 1;
        let at = Vec3::new(f64::from(k % 1000) * 1e-3, 0.0, 2.5);
        black_box(p.step(black_box(&at), &r, 0.0, 2.0, &goal, 0.02));
    });
    let every = PlanParams { replan_s: 0.02, ..PlanParams::default() };
    let mut p = Planner::try_new(every).unwrap();
    let here = Vec3::new(0.0, 0.0, 2.5);
    for y in -30..=30 {
        let y = f64::from(y) * 0.1;
        p.step(&Vec3::new(0.0, y, 2.5), &[flat(0.6, y)], 0.0, 2.0, &goal, 0.02);
    }
    for _ in 0..250 {
        p.step(&here, &r, 0.0, 2.0, &goal, 0.02);
    }
    let m = bench("planner search (A*, 0.2 m cells) at every step, stalled at a wall", 31, 200, || {
        black_box(p.step(black_box(&here), &r, 0.0, 2.0, &goal, 0.02));
    });
    report_target(m, 1.0, 200_000.0, true, "worst control step ≤");

    // The worst search there is: the goal walled in all round (a ring of 1 m about it), so
    // every search expands its whole box and finds nothing, at every step. Whole searches
    // (nodes_per_step 0) beside the shipped budget per step, side by side.
    for (label, per_step) in
        [("whole searches", 0usize), ("500 cells per step (shipped)", PlanParams::default().nodes_per_step)]
    {
        let mut p =
            Planner::try_new(PlanParams { replan_s: 0.02, nodes_per_step: per_step, ..PlanParams::default() }).unwrap();
        let ring: Vec<ProximityReading> = (0..126)
            .map(|k| {
                let t = f64::from(k) * std::f64::consts::TAU / 126.0;
                flat(goal.x + t.cos(), goal.y + t.sin())
            })
            .collect();
        for y in -30..=30 {
            let y = f64::from(y) * 0.1;
            p.step(&Vec3::new(0.0, y, 2.5), &[flat(0.6, y)], 0.0, 2.0, &goal, 0.02);
        }
        for _ in 0..250 {
            p.step(&here, &ring, 0.0, 2.0, &goal, 0.02);
        }
        let m = bench(&format!("planner, goal walled in: {label}"), 31, 50, || {
            black_box(p.step(black_box(&here), &r, 0.0, 2.0, &goal, 0.02));
        });
        report_target(m, 1.0, 200_000.0, true, "worst control step ≤");
        if m.is_some() {
            // One step at a time: the median and the slowest of 2000 (a batch's mean hides
            // the step that starts a search).
            let mut ns: Vec<f64> = (0..2000)
                .map(|_| {
                    let t = Instant::now();
                    black_box(p.step(black_box(&here), &r, 0.0, 2.0, &goal, 0.02));
                    t.elapsed().as_nanos() as f64
                })
                .collect();
            ns.sort_by(f64::total_cmp);
            println!(
                "  single steps: median {:.1} µs, 99th percentile {:.1} µs, slowest {:.1} µs of 2000",
                ns[1000] / 1e3,
                ns[1980] / 1e3,
                ns[1999] / 1e3
            );
        }
    }
}

/// The Python package's vector environment without Python (issue #32): 64 hover tasks (RPM
/// level) stepped once each, per vehicle step, one at a time and with four-lane physics.
fn env_benches(model: &Quadrotor) {
    use fieldpilot::train::tasks::{Task, TaskOptions, step_all, stream};
    use fieldpilot::vehicle::lanes::LaneModel;
    let n = 64;
    let one = Task::new("hover", model.clone(), &TaskOptions::default()).unwrap();
    let mut tasks = vec![one; n];
    let mut rngs: Vec<_> = (0..n as u64).map(stream).collect();
    for (t, r) in tasks.iter_mut().zip(rngs.iter_mut()) {
        t.reset(r);
    }
    let mut ended = vec![false; n];
    let actions: Vec<f32> = (0..n * 4).map(|i| (i % 7) as f32 * 0.01).collect();
    let lm = LaneModel::new(model);
    let mut out = Vec::with_capacity(n);
    let mut case = |name: &str, lanes: Option<&LaneModel>| {
        bench(name, 31, 200, || {
            out.clear();
            step_all(&mut tasks, &mut rngs, &mut ended, &actions, lanes, true, &mut out);
            black_box(&out);
        })
        .map(|m| m / n as f64)
    };
    let scalar = case("env batch: 64 hover tasks, one at a time", None);
    let lanes = case("env batch: 64 hover tasks, physics four at a time", Some(&lm));
    if let (Some(a), Some(b)) = (scalar, lanes) {
        println!(
            "{:<48} {:.0} ns / {:.0} ns per vehicle step: {:.2}x; {:.2} M vehicle steps/s in Rust",
            "  per vehicle step",
            a,
            b,
            a / b,
            1e3 / b
        );
    }
}

fn percentiles(mut ns: Vec<f64>) -> (f64, f64) {
    ns.sort_by(f64::total_cmp);
    (ns[ns.len() / 2], ns[ns.len() * 99 / 100])
}

fn bridge_benches(model: &Quadrotor, world: &fieldpilot::world::World) {
    use fieldpilot::bridge::{Bridge, BridgeConfig, ObstacleSource};
    use fieldpilot::wire::Msg;
    use fieldpilot::wire::dialect::std_msgs as m;
    use fieldpilot::wire::frame::{decode, encode_v2};
    // A vehicle in the middle of the (0.7, 15) forest, 15 obstacles reported (ranges kept ≤ 2 m).
    let p_ned = [0.3f32, -0.2, -2.5];
    let odometry =
        |t_us: u64| fieldpilot::wire::messages::odometry(t_us, p_ned, [1.0, 0.0, 0.0, 0.0], [0.4, 0.1, 0.0], [0.0; 3]);
    let obstacles = |t_ms: u32| -> Vec<Msg> {
        (0..15u16)
            .map(|k| {
                let a = f32::from(k) * 0.41;
                let r = 0.4 + 0.1 * f32::from(k);
                Msg::Std(m::MavMessage::OBSTACLE_DISTANCE_3D(m::OBSTACLE_DISTANCE_3D_DATA {
                    time_boot_ms: t_ms,
                    x: r * a.cos(),
                    y: r * a.sin(),
                    z: 0.0,
                    min_distance: 0.0,
                    max_distance: 2.0,
                    obstacle_id: k,
                    sensor_type: m::MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
                    frame: m::MavFrame::MAV_FRAME_BODY_FRD,
                }))
            })
            .collect()
    };
    let hb = fieldpilot::wire::messages::px4_heartbeat(
        6 << 16,
        m::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
        m::MavState::MAV_STATE_ACTIVE,
    );
    let mut b = Bridge::try_new(BridgeConfig::new(1), model.clone()).unwrap();
    let mut out = Vec::new();
    b.handle(&hb, 1, 1, 0.0, &mut out);
    b.set_goal(fieldpilot::math::Vec3::new(0.0, -8.0, 2.5), 0.0, &mut out);
    let mut ticks = Vec::with_capacity(20_000);
    for k in 0..20_000u32 {
        let t_ms = 20 * (k + 1);
        let t_s = f64::from(t_ms) / 1000.0;
        let obs = obstacles(t_ms);
        let odo = odometry(u64::from(t_ms) * 1000);
        out.clear();
        let t0 = Instant::now();
        for o in &obs {
            b.handle(o, 1, 1, t_s, &mut out);
        }
        b.handle(&odo, 1, 1, t_s, &mut out);
        ticks.push(t0.elapsed().as_nanos() as f64);
        if k % 50 == 0 {
            b.handle(&hb, 1, 1, t_s, &mut out);
        }
        black_box(&out);
    }
    assert!(out.iter().any(|m| matches!(m, Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(_)))), "the bridge answered");
    let (med, p99) = percentiles(ticks);
    println!(
        "{:<48} median {:>8.2} µs   p99 {:.2} µs (20000 ticks, 15 obstacles)",
        "bridge control tick (15 × 3D + ODOMETRY → setpoint)",
        med / 1e3,
        p99 / 1e3
    );

    // Latency from the arrival of an OBSTACLE_DISTANCE datagram to the encoded setpoint,
    // in process (decode, cluster, control, encode; the loopback socket adds its own).
    let mut cfg = BridgeConfig::new(1);
    cfg.obstacles = ObstacleSource::Scan;
    let mut b = Bridge::try_new(cfg, model.clone()).unwrap();
    b.handle(&hb, 1, 1, 0.0, &mut out);
    b.set_goal(fieldpilot::math::Vec3::new(0.0, -8.0, 2.5), 0.0, &mut out);
    let hdr = mavlink::MavHeader { system_id: 1, component_id: 1, sequence: 0 };
    let mut rng = component_rng(0, "bench-scan");
    let sc = scan(world, &Vec3::new(-0.2, 0.3, 2.5), 0.0, &[], &ScanConfig::default(), &mut rng);
    let mut lat = Vec::with_capacity(20_000);
    let mut frames = Vec::new();
    for k in 0..20_000u32 {
        let t_ms = 20 * (k + 1);
        let t_s = f64::from(t_ms) / 1000.0;
        let od = Msg::Std(m::MavMessage::OBSTACLE_DISTANCE(m::OBSTACLE_DISTANCE_DATA {
            time_usec: u64::from(t_ms) * 1000,
            distances: sc.distances_cm,
            min_distance: sc.min_distance_cm,
            max_distance: sc.max_distance_cm,
            sensor_type: m::MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
            increment: 5,
            increment_f: 5.0,
            angle_offset: 0.0,
            frame: m::MavFrame::MAV_FRAME_BODY_FRD,
        }));
        let mut datagram = encode_v2(hdr, &od);
        datagram.extend(encode_v2(hdr, &odometry(u64::from(t_ms) * 1000)));
        out.clear();
        let t0 = Instant::now();
        frames.clear();
        decode(&datagram, &mut frames);
        for f in &frames {
            b.handle(&f.msg, 1, 1, t_s, &mut out);
        }
        let bytes: Vec<Vec<u8>> = out.iter().map(|m| encode_v2(hdr, m)).collect();
        lat.push(t0.elapsed().as_nanos() as f64);
        black_box(bytes);
        if k % 50 == 0 {
            b.handle(&hb, 1, 1, t_s, &mut out);
        }
    }
    let (med, p99) = percentiles(lat);
    println!(
        "{:<48} median {:>8.2} µs   p99 {:.2} µs (20000 ticks)",
        "OBSTACLE_DISTANCE bytes in → setpoint bytes out",
        med / 1e3,
        p99 / 1e3
    );
}
