//! The paper's crossing experiments (§5.2–5.3.1): Table 2 (SCR and ART) and Table 3
//! (sharp turns) for the three controller variants in the four environments, headless and
//! in parallel. Trial k of an environment flies the world `crossing(d_min, N)` with seed
//! `derive_seed(master, "crossing/trial/k")`, the same world for every controller.
//!
//! Scoring (§5.2): a vehicle succeeds when it comes within 0.1 m of its target without a
//! collision within 3000 steps of 0.02 s. The paper does not say whether SCR counts vehicles
//! or trials; both are reported (per-vehicle SCR, and the share of trials in which all three
//! succeeded). ART and sharp turns are means over successful vehicles.

use crate::control::apf::{ApfParams, ApfVariant};
use crate::control::{ApfDrlController, Controller, DrlCascade};
use crate::rng::derive_seed;
use crate::sim::{Outcome, SimConfig, TrialLimits, run_trial};
use crate::vehicle::Quadrotor;
use crate::world::scenario::{CrossingParams, crossing};
use std::fmt::Write as _;

/// The paper's four environments (d_min, N).
pub const PAPER_ENVIRONMENTS: [(f64, usize); 4] = [(0.7, 15), (0.7, 12), (0.9, 12), (0.9, 9)];

/// The paper's Table 2 (SCR, ART s) and Table 3 (sharp turns) per environment, for
/// controllers 1, 2, 3.
pub const PAPER_TABLE2: [[(f64, f64, f64); 3]; 4] = [
    [(0.950, 29.545, 79.427), (0.886, 27.433, 73.855), (0.364, 32.236, 122.403)],
    [(0.968, 27.194, 54.788), (0.945, 25.223, 51.731), (0.675, 29.012, 90.938)],
    [(0.986, 26.000, 41.925), (0.953, 24.181, 33.658), (0.950, 27.836, 75.417)],
    [(0.989, 24.529, 30.434), (0.975, 22.801, 25.136), (0.968, 25.984, 53.372)],
];

/// What to run.
#[derive(Debug, Clone)]
pub struct CrossingEval {
    /// Environments (d_min, N).
    pub environments: Vec<(f64, usize)>,
    /// Controller variants.
    pub variants: Vec<ApfVariant>,
    /// Trials per (environment, variant).
    pub trials: usize,
    /// Master seed.
    pub seed: u64,
    /// Worker threads.
    pub threads: usize,
    /// APF parameters (the variant is set per job).
    pub apf: ApfParams,
}

/// One vehicle of one trial.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleRecord {
    /// Outcome.
    pub outcome: Outcome,
    /// Smallest clearance (m).
    pub min_clearance_m: f64,
    /// Sharp turns until reaching.
    pub sharp_turns: usize,
    /// Distance to the target at the end (m).
    pub final_error_m: f64,
}

/// One trial.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialRecord {
    /// Environment index.
    pub env: usize,
    /// Variant index.
    pub variant: usize,
    /// Trial number.
    pub trial: usize,
    /// Seed of its world.
    pub world_seed: u64,
    /// Per vehicle.
    pub vehicles: Vec<VehicleRecord>,
}

fn variant_number(v: ApfVariant) -> usize {
    match v {
        ApfVariant::Full => 1,
        ApfVariant::NoRadialCancellation => 2,
        ApfVariant::NoVelocity => 3,
    }
}

/// Runs every (environment, variant, trial) job on `threads` workers; `progress` is called
/// with (done, total) after each trial. Results come back in job order whatever the
/// thread count.
pub fn run_crossing(
    model: &Quadrotor,
    cascade: &DrlCascade,
    e: &CrossingEval,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Vec<TrialRecord> {
    let jobs: Vec<(usize, usize, usize)> = (0..e.environments.len())
        .flat_map(|env| (0..e.variants.len()).flat_map(move |v| (0..e.trials).map(move |t| (env, v, t))))
        .collect();
    let total = jobs.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let threads = e.threads.max(1);
    let run_job = |&(env, vi, trial): &(usize, usize, usize)| -> TrialRecord {
        let (d_min, n) = e.environments[env];
        let world_seed = derive_seed(e.seed, &format!("crossing/trial/{trial}"));
        let vehicles = match crossing(&CrossingParams::paper(d_min, n), world_seed) {
            Ok(world) => {
                let params = ApfParams { variant: e.variants[vi], ..e.apf };
                let mut ctrls: Vec<Box<dyn Controller>> = (0..world.vehicles.len())
                    .map(|_| match ApfDrlController::try_new(cascade.clone(), params) {
                        Ok(c) => Box::new(c) as Box<dyn Controller>,
                        Err(err) => panic!("APF parameters were validated before the run: {err}"),
                    })
                    .collect();
                let r = run_trial(&world, model, &mut ctrls, SimConfig::default(), TrialLimits::default());
                r.vehicles
                    .iter()
                    .map(|v| VehicleRecord {
                        outcome: v.outcome,
                        min_clearance_m: v.min_clearance_m,
                        sharp_turns: v.sharp_turns,
                        final_error_m: v.final_error_m,
                    })
                    .collect()
            }
            Err(_) => Vec::new(),
        };
        let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        progress(k, total);
        TrialRecord { env, variant: vi, trial, world_seed, vehicles }
    };
    let mut out: Vec<(usize, TrialRecord)> = std::thread::scope(|sc| {
        let handles: Vec<_> = (0..threads)
            .map(|w| {
                let jobs = &jobs;
                let run_job = &run_job;
                sc.spawn(move || {
                    jobs.iter().enumerate().skip(w).step_by(threads).map(|(i, j)| (i, run_job(j))).collect::<Vec<_>>()
                })
            })
            .collect();
        handles.into_iter().flat_map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p))).collect()
    });
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, r)| r).collect()
}

/// Markdown tables beside the paper's numbers.
pub fn to_markdown(e: &CrossingEval, records: &[TrialRecord]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Table 2/3 reproduction: {} trials per cell, master seed {}, 3 vehicles, 3000 steps of 0.02 s, success within 0.1 m.\n",
        e.trials, e.seed
    );
    s.push_str("| (d_min, N) | controller | SCR vehicles (paper) | SCR all-3 trials | ART s (paper) | sharp turns (paper) | collided | timed out |\n|---|---|---|---|---|---|---|---|\n");
    for (ei, env) in e.environments.iter().enumerate() {
        for (vi, v) in e.variants.iter().enumerate() {
            let recs: Vec<&TrialRecord> = records.iter().filter(|r| r.env == ei && r.variant == vi).collect();
            let veh: Vec<&VehicleRecord> = recs.iter().flat_map(|r| r.vehicles.iter()).collect();
            let ok: Vec<&&VehicleRecord> = veh.iter().filter(|v| v.outcome.is_success()).collect();
            let scr = ok.len() as f64 / veh.len().max(1) as f64;
            let all = recs
                .iter()
                .filter(|r| !r.vehicles.is_empty() && r.vehicles.iter().all(|v| v.outcome.is_success()))
                .count() as f64
                / recs.len().max(1) as f64;
            let times: Vec<f64> = ok
                .iter()
                .filter_map(|v| if let Outcome::Reached { time_s } = v.outcome { Some(time_s) } else { None })
                .collect();
            let art = if times.is_empty() { f64::NAN } else { times.iter().sum::<f64>() / times.len() as f64 };
            let turns = if ok.is_empty() {
                f64::NAN
            } else {
                ok.iter().map(|v| v.sharp_turns as f64).sum::<f64>() / ok.len() as f64
            };
            let collided = veh.iter().filter(|v| matches!(v.outcome, Outcome::Collided { .. })).count();
            let timed = veh.iter().filter(|v| matches!(v.outcome, Outcome::TimedOut)).count();
            let k = variant_number(*v);
            let paper = PAPER_ENVIRONMENTS.iter().position(|p| p == env).map(|i| PAPER_TABLE2[i][k - 1]);
            let (ps, pa, pt) = paper.map_or(("–".into(), "–".into(), "–".into()), |(a, b, c)| {
                (format!("{a:.3}"), format!("{b:.3}"), format!("{c:.3}"))
            });
            let _ = writeln!(
                s,
                "| ({}, {}) | {k} | {scr:.3} ({ps}) | {all:.3} | {art:.2} ({pa}) | {turns:.1} ({pt}) | {collided} | {timed} |",
                env.0, env.1
            );
        }
    }
    s
}

/// Every vehicle of every trial as CSV.
pub fn to_csv(e: &CrossingEval, records: &[TrialRecord]) -> String {
    let mut s = String::from(
        "d_min,n,controller,trial,world_seed,vehicle,outcome,time_s,min_clearance_m,sharp_turns,final_error_m\n",
    );
    for r in records {
        let (d, n) = e.environments[r.env];
        for (i, v) in r.vehicles.iter().enumerate() {
            let (kind, t) = match v.outcome {
                Outcome::Reached { time_s } => ("reached".to_string(), time_s),
                Outcome::Collided { hit, time_s } => (format!("collided:{hit}"), time_s),
                Outcome::TimedOut => ("timed_out".to_string(), f64::NAN),
                Outcome::Diverged { time_s } => ("diverged".to_string(), time_s),
            };
            let _ = writeln!(
                s,
                "{d},{n},{},{},{},{i},{kind},{t},{},{},{}",
                variant_number(e.variants[r.variant]),
                r.trial,
                r.world_seed,
                v.min_clearance_m,
                v.sharp_turns,
                v.final_error_m
            );
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::VehicleParams;

    #[test]
    fn results_do_not_depend_on_the_thread_count() {
        let model = Quadrotor::new(VehicleParams::cf2x());
        let cascade = DrlCascade::shipped(model.clone());
        let e = CrossingEval {
            environments: vec![(0.9, 9)],
            variants: vec![ApfVariant::Full, ApfVariant::NoVelocity],
            trials: 2,
            seed: 7,
            threads: 1,
            apf: ApfParams::default(),
        };
        let one = run_crossing(&model, &cascade, &e, &|_, _| {});
        let two = run_crossing(&model, &cascade, &CrossingEval { threads: 2, ..e.clone() }, &|_, _| {});
        assert_eq!(one, two);
        assert_eq!(one.len(), 4);
        assert!(one.iter().all(|r| r.vehicles.len() == 3));
        let md = to_markdown(&e, &one);
        assert!(md.contains("| (0.9, 9) | 1 |") && md.contains("(0.989)"));
        assert_eq!(to_csv(&e, &one).lines().count(), 1 + 4 * 3);
    }
}
