//! Seed sweeps of `fieldpilot train` (issue #33): `--seeds A..B [--shard K/N]` trains once
//! per master seed into <out>/seed-S, each shard recording its run in a manifest;
//! `train merge` checks the sweep is complete and of one run, and picks each network's best
//! seed by its learning curve's end.

use super::train::{TrainArgs, train_one};
use anyhow::{Context, Result, bail};
use clap::Args;
use fieldpilot::eval::shard::Shard;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args, Debug)]
pub(crate) struct MergeArgs {
    /// The sweep's --out directory (its seed-S directories and manifests).
    dir: PathBuf,
    /// Write each network's best policy file here, with seeds.md.
    #[arg(long)]
    out: PathBuf,
}

/// `A..B` (inclusive), A ≤ B.
fn parse_seeds(s: &str) -> Result<(u64, u64)> {
    let (a, b) = s.split_once("..").with_context(|| format!("--seeds {s}: expected A..B, e.g. 1..8"))?;
    let (a, b): (u64, u64) = (a.trim().parse()?, b.trim().parse()?);
    if a > b {
        bail!("--seeds {s}: A must not be above B");
    }
    Ok((a, b))
}

fn manifest_name(s: Option<Shard>) -> String {
    s.map_or_else(|| "seeds.json".to_string(), |s| format!("seeds.{}.json", s.tag()))
}

/// `train --seeds A..B [--shard K/N]`.
pub(super) fn sweep(a: TrainArgs) -> Result<ExitCode> {
    let (first, last) = parse_seeds(a.seeds.as_deref().unwrap_or_default())?;
    let shard = a.shard.as_deref().map(Shard::parse).transpose().map_err(|e| anyhow::anyhow!(e))?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let args = super::common::run_args("train", &["--seeds", "--shard", "--out", "--threads", "--print-every"]);
    let manifest = serde_json::json!({
        "seeds": format!("{first}..{last}"),
        "shard": shard.map(|s| format!("{}/{}", s.k, s.n)),
        "args": args,
    });
    std::fs::write(a.out.join(manifest_name(shard)), format!("{manifest}\n"))?;
    for (i, seed) in (first..=last).enumerate() {
        if shard.is_some_and(|s| !s.owns(i)) {
            continue;
        }
        let mut one = a.clone();
        (one.seed, one.seeds, one.shard, one.out) = (seed, None, None, a.out.join(format!("seed-{seed}")));
        eprintln!("fieldpilot train: seed {seed} into {}", one.out.display());
        train_one(one)?;
    }
    Ok(ExitCode::SUCCESS)
}

/// A network's score from a learning curve: the mean final |e| over its last tenth of
/// episodes (at least one), per network name.
fn scores(csv: &str) -> Vec<(String, f64)> {
    let mut by: Vec<(String, Vec<f64>)> = Vec::new();
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let (Some(name), Some(e)) = (f.first(), f.get(3).and_then(|x| x.parse::<f64>().ok())) else { continue };
        match by.iter_mut().find(|x| x.0 == *name) {
            Some(x) => x.1.push(e),
            None => by.push(((*name).to_string(), vec![e])),
        }
    }
    by.into_iter()
        .map(|(name, e)| {
            let tail = (e.len() / 10).max(1);
            let last = &e[e.len() - tail..];
            (name, last.iter().sum::<f64>() / last.len() as f64)
        })
        .collect()
}

/// `train merge`.
pub(super) fn merge(m: MergeArgs) -> Result<ExitCode> {
    let mut manifests: Vec<(PathBuf, serde_json::Value)> = Vec::new();
    for entry in std::fs::read_dir(&m.dir).with_context(|| format!("cannot read {}", m.dir.display()))? {
        let p = entry?.path();
        let name = p.file_name().and_then(|f| f.to_str()).unwrap_or_default();
        if name.starts_with("seeds") && name.ends_with(".json") {
            let text = std::fs::read_to_string(&p)?;
            manifests
                .push((p.clone(), serde_json::from_str(&text).with_context(|| format!("{}: not JSON", p.display()))?));
        }
    }
    manifests.sort_by(|x, y| x.0.cmp(&y.0));
    let Some((p0, m0)) = manifests.first() else { bail!("no seed sweep (seeds*.json) in {}", m.dir.display()) };
    for (p, v) in &manifests {
        if v.get("args") != m0.get("args") || v.get("seeds") != m0.get("seeds") {
            bail!("{} is of another sweep than {}", p.display(), p0.display());
        }
    }
    let seeds = m0.get("seeds").and_then(|s| s.as_str()).context("the manifest has no seeds")?;
    let (first, last) = parse_seeds(seeds)?;
    let shards =
        m0.get("shard").and_then(|s| s.as_str()).map(Shard::parse).transpose().map_err(|e| anyhow::anyhow!(e))?;
    let mut rows: Vec<(u64, Vec<(String, f64)>)> = Vec::new();
    let mut missing = Vec::new();
    for (i, seed) in (first..=last).enumerate() {
        let dir = m.dir.join(format!("seed-{seed}"));
        let Ok(csv) = std::fs::read_to_string(dir.join("learning_curve.csv")) else {
            let shard = shards.map(|s| format!(" (shard {}/{})", i % s.n + 1, s.n)).unwrap_or_default();
            missing.push(format!("{seed}{shard}"));
            continue;
        };
        let s = scores(&csv);
        if let Some((name, _)) = s.iter().find(|(name, _)| !dir.join(format!("{name}.toml")).exists()) {
            bail!("{}: the learning curve has {name} but there is no {name}.toml", dir.display());
        }
        rows.push((seed, s));
    }
    if !missing.is_empty() {
        bail!("{} of seeds {first}..{last} not trained (or not finished): {}", missing.len(), missing.join(", "));
    }
    let report = pick(&m.dir, &m.out, &rows)?;
    print!("{report}");
    std::fs::write(
        m.out.join("seeds.md"),
        format!("<!-- made by `fieldpilot train merge {}` -->\n{report}", m.dir.display()),
    )?;
    Ok(ExitCode::SUCCESS)
}

/// Each network's lowest-scoring seed (the first on a tie) copied into `out`; the table.
fn pick(dir: &Path, out: &Path, rows: &[(u64, Vec<(String, f64)>)]) -> Result<String> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut names: Vec<String> = rows.iter().flat_map(|r| r.1.iter().map(|x| x.0.clone())).collect();
    names.dedup();
    names.sort();
    names.dedup();
    let score = |row: &(u64, Vec<(String, f64)>), n: &str| row.1.iter().find(|x| x.0 == n).map(|x| x.1);
    let mut best: Vec<(String, u64)> = Vec::new();
    for n in &names {
        let b = rows
            .iter()
            .filter_map(|r| score(r, n).map(|s| (r.0, s)))
            .min_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)))
            .context("no seed trained this network")?;
        let from = dir.join(format!("seed-{}", b.0)).join(format!("{n}.toml"));
        std::fs::copy(&from, out.join(format!("{n}.toml")))
            .with_context(|| format!("cannot copy {}", from.display()))?;
        best.push((n.clone(), b.0));
    }
    let mut s = format!(
        "**Seed sweep** — mean final |e| over each network's last tenth of episodes, per seed ({} seeds); * the seed picked\n\n| seed |",
        rows.len()
    );
    for n in &names {
        let _ = write!(s, " {n} |");
    }
    s.push_str("\n|---|");
    s.push_str(&"---|".repeat(names.len()));
    s.push('\n');
    for r in rows {
        let _ = write!(s, "| {} |", r.0);
        for n in &names {
            let mark = if best.iter().any(|b| b.0 == *n && b.1 == r.0) { "*" } else { "" };
            match score(r, n) {
                Some(v) => {
                    let _ = write!(s, " {v:.4}{mark} |");
                }
                None => s.push_str(" – |"),
            }
        }
        s.push('\n');
    }
    let picked: Vec<String> = best.iter().map(|(n, seed)| format!("{n} from seed {seed}")).collect();
    let _ = writeln!(s, "\nPicked into {}: {}.", out.display(), picked.join(", "));
    Ok(s)
}
