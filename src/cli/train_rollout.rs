//! `fieldpilot train rollout`: one episode of a training or hover task flown with given
//! actions, written step by step — what the Python package's environments must reproduce bit
//! for bit (issue #32; python/tests compare them).

use anyhow::{Context, Result, bail};
use clap::Args;
use fieldpilot::train::env::Randomize;
use fieldpilot::train::hover::ActionLevel;
use fieldpilot::train::tasks::{Task, TaskOptions, policies, stream};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use std::io::Write;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub(crate) struct RolloutArgs {
    /// The task: angular, vertical, horizontal, hover, waypoint.
    #[arg(long)]
    task: String,
    /// Action level of hover and waypoint: rpm, attitude, position.
    #[arg(long, default_value = "rpm")]
    level: String,
    /// The episode's seed (the Python environment's `reset(seed=…)`).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Randomise the episode as `train --randomize`.
    #[arg(long)]
    randomize: bool,
    /// Trained networks (`train --out`); the shipped ones by default.
    #[arg(long)]
    policies: Option<PathBuf>,
    /// Episode length of hover and waypoint (s).
    #[arg(long, default_value_t = 8.0)]
    episode_s: f64,
    /// CSV of actions, one row per step (no header), as many columns as the task's action;
    /// the rollout stops at the last row or when the episode ends.
    #[arg(long)]
    actions: PathBuf,
    /// Where the steps go (CSV: step, observation…, reward, terminated, truncated; step 0 is
    /// the reset); standard output by default.
    #[arg(long)]
    out: Option<PathBuf>,
}

pub(crate) fn rollout(a: RolloutArgs) -> Result<()> {
    let level = ActionLevel::from_name(&a.level)
        .with_context(|| format!("unknown --level {:?} (rpm, attitude, position)", a.level))?;
    let options = TaskOptions {
        level,
        randomize: a.randomize.then(Randomize::default),
        policies: policies(a.policies.as_deref()).map_err(anyhow::Error::msg)?,
        episode_s: a.episode_s,
    };
    let mut task = Task::new(&a.task, Quadrotor::new(VehicleParams::cf2x()), &options).map_err(anyhow::Error::msg)?;
    let text = std::fs::read_to_string(&a.actions).with_context(|| format!("reading {}", a.actions.display()))?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let row: Vec<f32> = line
            .split(',')
            .map(|x| x.trim().parse::<f32>())
            .collect::<Result<_, _>>()
            .with_context(|| format!("{} line {}: not numbers", a.actions.display(), i + 1))?;
        if row.len() != task.act_dim() {
            bail!(
                "{} line {}: {} values, the task's action has {}",
                a.actions.display(),
                i + 1,
                row.len(),
                task.act_dim()
            );
        }
        rows.push(row);
    }
    let mut w: Box<dyn Write> = match &a.out {
        Some(p) => Box::new(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
        None => Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
    };
    let mut rng = stream(a.seed);
    let first = task.reset(&mut rng);
    let line = |k: usize, obs: &[f32], r: f32, te: bool, tr: bool| {
        // Rust's shortest round-trip formatting: Python's float() reads back the same f32.
        let o: Vec<String> = obs.iter().map(|x| format!("{x:?}")).collect();
        format!("{k},{},{r:?},{},{}\n", o.join(","), u8::from(te), u8::from(tr))
    };
    w.write_all(line(0, &first, 0.0, false, false).as_bytes())?;
    for (k, act) in rows.iter().enumerate() {
        let s = task.step(act);
        w.write_all(line(k + 1, &s.state, s.reward, s.terminated, s.truncated).as_bytes())?;
        if s.terminated || s.truncated {
            break;
        }
    }
    w.flush()?;
    Ok(())
}
