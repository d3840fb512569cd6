//! Runs split across machines (issue #33): shard K of N flies the trials whose job index
//! (cell × trials + trial, the order of an unsharded run) is K − 1 modulo N — any N, slices
//! that do not depend on thread counts or on which machine runs them — and [`merge`] checks
//! that a set of shard records is exactly one run (the same cells, options and seeds; no
//! trial twice; none missing) before it gives the records an unsharded run would have given.
//!
//! Pure: texts in, records or a named refusal out. Files, manifests and the command line are
//! the CLI's; nothing here knows about a scheduler.

use super::experiment::{Experiment, TrialRecord, read_jsonl, run_jobs};
use crate::control::DrlCascade;
use crate::vehicle::Quadrotor;

/// Shard `k` (1-based) of `n`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// Which one, 1..=n.
    pub k: usize,
    /// Of how many.
    pub n: usize,
}

impl Shard {
    /// `K/N` with 1 ≤ K ≤ N.
    ///
    /// # Errors
    /// What is wrong with the text.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (k, n) = s.split_once('/').ok_or_else(|| format!("--shard {s}: expected K/N, e.g. 3/8"))?;
        let (k, n) = (k.trim().parse::<usize>(), n.trim().parse::<usize>());
        match (k, n) {
            (Ok(k), Ok(n)) if (1..=n).contains(&k) => Ok(Self { k, n }),
            _ => Err(format!("--shard {s}: expected K/N with 1 ≤ K ≤ N")),
        }
    }

    /// Whether job `index` is this shard's.
    pub fn owns(self, index: usize) -> bool {
        index % self.n == self.k - 1
    }

    /// `K-of-N`, for file names.
    pub fn tag(self) -> String {
        format!("shard-{}-of-{}", self.k, self.n)
    }
}

/// The (cell, trial) jobs of `shard` (all without one), in the order of an unsharded run.
pub fn jobs(e: &Experiment, shard: Option<Shard>) -> Vec<(usize, usize)> {
    (0..e.cells.len())
        .flat_map(|c| (0..e.trials).map(move |t| (c, t)))
        .enumerate()
        .filter(|&(i, _)| shard.is_none_or(|s| s.owns(i)))
        .map(|(_, j)| j)
        .collect()
}

/// Runs shard `shard`'s trials of `e` (all without one), skipping those in `done`, as
/// [`super::experiment::run_resumable`] does.
pub fn run_shard(
    model: &Quadrotor,
    cascade: &DrlCascade,
    e: &Experiment,
    shard: Option<Shard>,
    done: Vec<TrialRecord>,
    on_record: &(dyn Fn(&TrialRecord) + Sync),
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Vec<TrialRecord> {
    run_jobs(model, cascade, e, jobs(e, shard), done, on_record, progress)
}

/// Why a set of shard files is not one complete run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MergeError {
    /// A file has trials of other cells, options or seeds.
    Foreign {
        /// The file's name.
        file: String,
        /// Each reason once.
        why: Vec<String>,
    },
    /// A file has lines that are not trial records of this run.
    Unreadable {
        /// The file's name.
        file: String,
        /// How many.
        lines: usize,
    },
    /// The same trial in two files (or twice in one).
    Twice {
        /// The first few, as "cell label, trial k: file a and file b".
        first: Vec<String>,
        /// How many in all.
        count: usize,
    },
    /// Trials no file has.
    Missing {
        /// The first few, as "cell label trial k (shard K/N)".
        first: Vec<String>,
        /// How many in all.
        count: usize,
        /// The shards (1-based) they belong to, when the run was split in `n`.
        shards: Vec<usize>,
    },
}

impl std::fmt::Display for MergeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Foreign { file, why } => write!(f, "{file} is not a shard of this run: {}", why.join("; ")),
            Self::Unreadable { file, lines } => {
                write!(
                    f,
                    "{file}: {lines} line(s) are not trial records of this run (a torn write? run that shard again)"
                )
            }
            Self::Twice { first, count } => write!(f, "{count} trial(s) in more than one file: {}", first.join("; ")),
            Self::Missing { first, count, shards } => {
                let list: Vec<String> = shards.iter().map(ToString::to_string).collect();
                write!(
                    f,
                    "{count} trial(s) missing ({}); shards with missing trials: {}",
                    first.join(", "),
                    list.join(",")
                )
            }
        }
    }
}

impl std::error::Error for MergeError {}

/// How many examples an error names.
const FIRST: usize = 5;

/// The records of experiment `e` from shard files (name, text): exactly those of an unsharded
/// run, in its order, or why not. `n` is the number of shards the run was split in, for
/// naming the shards that miss trials.
///
/// # Errors
/// [`MergeError`]: foreign or unreadable lines, a trial twice, trials missing.
pub fn merge(e: &Experiment, files: &[(String, String)], n: Option<usize>) -> Result<Vec<TrialRecord>, MergeError> {
    let mut by_job: std::collections::BTreeMap<(usize, usize), (usize, TrialRecord)> = Default::default();
    let (mut twice, mut twice_first) = (0usize, Vec::new());
    for (f, (name, text)) in files.iter().enumerate() {
        let read = read_jsonl(e, text);
        if !read.foreign.is_empty() {
            return Err(MergeError::Foreign { file: name.clone(), why: read.foreign });
        }
        // `read_jsonl` counts a trial repeated within a file among the unreadable lines.
        let repeats = repeated_in(text);
        if read.unreadable > repeats {
            return Err(MergeError::Unreadable { file: name.clone(), lines: read.unreadable - repeats });
        }
        if repeats > 0 {
            twice += repeats;
            twice_first.push(format!("{repeats} trial(s) twice in {name}"));
        }
        for r in read.records {
            let key = (r.cell, r.trial);
            if let Some((g, _)) = by_job.get(&key) {
                twice += 1;
                if twice_first.len() < FIRST {
                    twice_first
                        .push(format!("\"{}\" trial {}: {} and {name}", e.cells[r.cell].label, r.trial, files[*g].0));
                }
                continue;
            }
            by_job.insert(key, (f, r));
        }
    }
    if twice > 0 {
        return Err(MergeError::Twice { first: twice_first, count: twice });
    }
    let all = jobs(e, None);
    let missing: Vec<(usize, (usize, usize))> =
        all.iter().copied().enumerate().filter(|(_, j)| !by_job.contains_key(j)).collect();
    if !missing.is_empty() {
        let shard_of = |i: usize| n.map(|n| i % n + 1);
        let first = missing
            .iter()
            .take(FIRST)
            .map(|&(i, (c, t))| {
                let s = shard_of(i).map(|k| format!(" (shard {k}/{})", n.unwrap_or(1))).unwrap_or_default();
                format!("\"{}\" trial {t}{s}", e.cells[c].label)
            })
            .collect();
        let mut shards: Vec<usize> = missing.iter().filter_map(|&(i, _)| shard_of(i)).collect();
        shards.dedup();
        shards.sort_unstable();
        shards.dedup();
        return Err(MergeError::Missing { first, count: missing.len(), shards });
    }
    Ok(by_job.into_values().map(|(_, r)| r).collect())
}

/// How many lines of a JSON-lines text repeat an earlier line's (cell, trial).
fn repeated_in(text: &str) -> usize {
    let mut seen = std::collections::BTreeSet::new();
    let mut repeats = 0;
    for line in text.lines() {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else { continue };
        let cell = v.get("cell").and_then(serde_json::Value::as_str).map(str::to_string);
        if let (Some(c), Some(t)) = (cell, v.get("trial").and_then(serde_json::Value::as_u64))
            && !seen.insert((c, t))
        {
            repeats += 1;
        }
    }
    repeats
}

#[cfg(test)]
mod tests;
