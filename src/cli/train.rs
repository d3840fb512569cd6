//! `fieldpilot train`: TD3 (paper §4.1, Table 1) for the three actor networks, with the
//! per-network seeds, the learning curves and a table of rates.

use super::common::VehicleOpt;
use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum TrainWhich {
    /// The angular network α_a (pitch prototype).
    Angular,
    /// The vertical network α_v.
    Vertical,
    /// The horizontal network α_h (flies through the angular and vertical networks of --policies).
    Horizontal,
}

/// `fieldpilot train`, or `train merge` of a seed sweep.
#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub(crate) struct TrainCmd {
    #[command(subcommand)]
    what: Option<TrainWhat>,
    #[command(flatten)]
    args: TrainArgs,
}

#[derive(clap::Subcommand, Debug)]
enum TrainWhat {
    /// Check that a seed sweep (`--seeds A..B`, in shards or not) is complete and of one run,
    /// and pick each network's best seed (lowest mean final |e| over its last tenth of
    /// episodes) into --out, with a table of every seed.
    Merge(super::train_seeds::MergeArgs),
    /// Fly one episode of a training, hover or waypoint task with the actions of a CSV file
    /// and write every step (what the Python environments reproduce bit for bit).
    Rollout(super::train_rollout::RolloutArgs),
}

#[derive(Args, Debug, Clone)]
pub(crate) struct TrainArgs {
    /// Master seed; the same seeds give bit-identical policy files on the same machine.
    /// The shipped policies come from `--seed 1 --angular-seed 3` (see README).
    #[arg(long, default_value_t = 1)]
    pub(super) seed: u64,
    /// Seed of the angular network only (default: --seed).
    #[arg(long)]
    angular_seed: Option<u64>,
    /// Seed of the vertical network only (default: --seed).
    #[arg(long)]
    vertical_seed: Option<u64>,
    /// Seed of the horizontal network only (default: --seed).
    #[arg(long)]
    horizontal_seed: Option<u64>,
    /// Episodes per controller (the paper: 200).
    #[arg(long, default_value_t = 200)]
    episodes: usize,
    /// Output directory for the policy files, learning curve CSV and SVG.
    #[arg(long, default_value = "train-out")]
    pub(super) out: PathBuf,
    /// Train only one controller.
    #[arg(long, value_enum)]
    pub(super) only: Option<TrainWhich>,
    /// Directory with angular.toml and vertical.toml for `--only horizontal` (default: the shipped ones).
    #[arg(long)]
    policies: Option<PathBuf>,
    #[command(flatten)]
    vehicle: VehicleOpt,
    /// Print a line every N episodes (0 = only the summary).
    #[arg(long, default_value_t = 1)]
    print_every: usize,
    /// Uniformly random actions for this many steps before the actor acts (default: the Td3Config default).
    #[arg(long)]
    random_steps: Option<usize>,
    /// Exploration noise σ on the actor's action, for every network (default: 0.1, and 0.2 for the horizontal one).
    #[arg(long)]
    exploration_noise: Option<f32>,
    /// Adam learning rate (the paper: 1e-3).
    #[arg(long)]
    learning_rate: Option<f32>,
    /// Training kernel: `fused` (fast, fused multiply-add) or `reference` (the original
    /// loops, which retrain the shipped policies bit for bit; see docs/model.md).
    #[arg(long, default_value = "fused", value_parser = ["fused", "reference"])]
    kernel: String,
    /// Train the angular and horizontal actors as plain networks, the paper's form, instead
    /// of odd-symmetric ones (μ(0) = 0 is then not built in; issue #15's symmetry experiment).
    #[arg(long)]
    no_symmetry: bool,
    /// Cores to keep busy (default: all). 1 trains one network after the other; with 2 or
    /// more, angular and vertical train at once and a free core runs the second critic's
    /// half of every update. The policy files are the same with any value; on a machine
    /// whose cores are busy with other work, 1 is faster.
    #[arg(long)]
    threads: Option<usize>,
    /// Domain randomisation (issue #28): every episode flies a vehicle of ±10 % mass and
    /// 0.5-1.5 x the motor time constant, in up to 2 m/s of gusting wind, seeing its state
    /// through a random estimate preset (truth, mocap, uwb, px4-sih); rewards stay the true
    /// errors'. Compare with `fieldpilot eval controllers --policies OUT`.
    #[arg(long)]
    randomize: bool,
    /// Train once per master seed A, A+1, …, B, each into <out>/seed-S (a seed sweep);
    /// `fieldpilot train merge <out> --out BEST` picks the best of each network.
    #[arg(long, value_name = "A..B")]
    pub(super) seeds: Option<String>,
    /// With --seeds: only the seeds whose index in A..B is K − 1 modulo N.
    #[arg(long, value_name = "K/N", requires = "seeds")]
    pub(super) shard: Option<String>,
}

pub(crate) fn train(c: TrainCmd) -> Result<ExitCode> {
    match (c.what, &c.args.seeds) {
        (Some(TrainWhat::Merge(m)), _) => super::train_seeds::merge(m),
        (Some(TrainWhat::Rollout(r)), _) => super::train_rollout::rollout(r).map(|()| std::process::ExitCode::SUCCESS),
        (None, Some(_)) => super::train_seeds::sweep(c.args),
        (None, None) => train_one(c.args),
    }
}

/// One training run.
pub(super) fn train_one(a: TrainArgs) -> Result<ExitCode> {
    use fieldpilot::eval::plot::{Series, line_chart};
    use fieldpilot::train::report::{Spans, curves, learning_curve_csv, progress_line, speed_table};
    use fieldpilot::train::{EpisodeLog, Trained, train_selected};
    use std::time::Instant;

    let model = a.vehicle.load()?;
    let cfg = config(&a)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let start = Instant::now();
    let every = a.print_every;
    // Per network: wall time from its start to its last episode, taken from the progress.
    let spans = Spans::default();
    let record = |l: &EpisodeLog| {
        let now = start.elapsed().as_secs_f64();
        if every > 0 && (l.episode.is_multiple_of(every) || l.episode == 1) {
            eprintln!("{}", progress_line(l, now));
        }
        spans.seen(l.controller, now);
    };
    let trained = train_selected(&model, &cfg, a.only.map(TrainWhich::kind), &given_policies(&a)?, &record);
    let results: Vec<(Trained, f64)> = trained
        .into_iter()
        .map(|t| {
            let secs = spans.seconds(t.kind);
            (t, secs)
        })
        .collect();
    let command = command_line(&a);
    for (t, _) in &results {
        let steps = t.env_steps / t.log.len().max(1);
        let file = t.policy_file(&cfg, &model.params().name, steps, &command);
        let path = a.out.join(format!("{}.toml", t.kind.name()));
        std::fs::write(&path, file.to_toml_string()).with_context(|| format!("cannot write {}", path.display()))?;
    }
    print!("{}", speed_table(&results));
    let panels: Vec<(String, Vec<Series>)> = results
        .iter()
        .map(|(t, _)| {
            let (title, series) = curves(t);
            (title, series.into_iter().map(|(name, points)| Series { name, points }).collect())
        })
        .collect();
    std::fs::write(a.out.join("learning_curve.csv"), learning_curve_csv(results.iter().map(|r| &r.0)))?;
    std::fs::write(
        a.out.join("learning_curve.svg"),
        line_chart("fieldpilot train: learning curves", "episode", "return / final |e|", &panels),
    )?;
    println!(
        "total wall time {:.1} s; policies, learning_curve.csv and learning_curve.svg in {}",
        start.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The training settings the arguments give.
fn config(a: &TrainArgs) -> Result<fieldpilot::train::TrainConfig> {
    if a.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let mut cfg = fieldpilot::train::TrainConfig {
        episodes: a.episodes,
        seed: a.seed,
        seed_overrides: [a.angular_seed, a.vertical_seed, a.horizontal_seed],
        threads: a.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1),
        ..fieldpilot::train::TrainConfig::default()
    };
    if let Some(v) = a.random_steps {
        cfg.td3.random_steps = v;
    }
    if let Some(v) = a.exploration_noise {
        cfg.td3.exploration_noise = v;
        cfg.horizontal_exploration_noise = v;
    }
    if let Some(v) = a.learning_rate {
        cfg.td3.learning_rate = v;
    }
    cfg.td3.kernel = fieldpilot::nn::Kernel::from_name(&a.kernel).context("--kernel")?;
    cfg.symmetric_actors = !a.no_symmetry;
    cfg.randomize = a.randomize.then(fieldpilot::train::env::Randomize::default);
    Ok(cfg)
}

/// The networks not trained: the shipped ones, or the angular and vertical of --policies.
fn given_policies(a: &TrainArgs) -> Result<fieldpilot::control::DrlPolicies> {
    use fieldpilot::control::DrlPolicies;
    Ok(match &a.policies {
        Some(d) => DrlPolicies {
            angular: fieldpilot::control::drl::load_policy(d, "angular", 2)?,
            vertical: fieldpilot::control::drl::load_policy(d, "vertical", 2)?,
            horizontal: DrlPolicies::shipped().horizontal,
        },
        None => DrlPolicies::shipped(),
    })
}

/// The command line recorded in each policy file.
fn command_line(a: &TrainArgs) -> String {
    let mut command = format!("fieldpilot train --seed {} --episodes {}", a.seed, a.episodes);
    for (flag, v) in [("angular", a.angular_seed), ("vertical", a.vertical_seed), ("horizontal", a.horizontal_seed)] {
        if let Some(v) = v {
            command.push_str(&format!(" --{flag}-seed {v}"));
        }
    }
    if let Some(w) = a.only {
        command.push_str(&format!(" --only {}", format!("{w:?}").to_lowercase()));
    }
    for (flag, v) in [
        ("random-steps", a.random_steps.map(|v| v.to_string())),
        ("exploration-noise", a.exploration_noise.map(|v| v.to_string())),
        ("learning-rate", a.learning_rate.map(|v| v.to_string())),
        ("kernel", Some(a.kernel.clone())),
    ] {
        if let Some(v) = v {
            command.push_str(&format!(" --{flag} {v}"));
        }
    }
    if a.randomize {
        command.push_str(" --randomize");
    }
    if a.no_symmetry {
        command.push_str(" --no-symmetry");
    }
    command
}

impl TrainWhich {
    pub(super) fn kind(self) -> fieldpilot::train::ControllerKind {
        use fieldpilot::train::ControllerKind;
        match self {
            Self::Angular => ControllerKind::Angular,
            Self::Vertical => ControllerKind::Vertical,
            Self::Horizontal => ControllerKind::Horizontal,
        }
    }
}
