//! The shards of an `eval` run (issue #33): each shard's manifest (the run's own arguments,
//! so that the merge rebuilds exactly its cells), `eval merge` (checked by
//! [`fieldpilot::eval::shard::merge`], then the tables an unsharded run writes) and
//! `eval status` (done / running / stopped / missing per shard). Nothing here knows about
//! a scheduler: `tools/slurm/` drives these commands.

use super::eval::TablesArgs;
use super::eval_tables::{Plan, made_by, table_markdown, write_table_files};
use anyhow::{Context, Result, bail};
use clap::{Args, Parser};
use fieldpilot::eval::experiment::{Experiment, read_jsonl};
use fieldpilot::eval::shard::{Shard, jobs};
use fieldpilot::eval::tables::Table;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args, Debug)]
pub(crate) struct MergeArgs {
    /// Shard files (<table>_trials.shard-K-of-N.jsonl) or directories holding them; each
    /// file's manifest (<table>.shard-K-of-N.json) must be beside it.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Write the merged tables here: the files an unsharded `eval --out` writes.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args, Debug)]
pub(crate) struct StatusArgs {
    /// The shards' --out directory.
    dir: PathBuf,
    /// Print only the shards to run again (neither done nor running) as K,K,… (one line per
    /// table, "table2 K,K"), for `sbatch --array`; nothing when all are done or running.
    #[arg(long)]
    missing: bool,
    /// A shard whose records changed this recently (s) counts as running.
    #[arg(long, default_value_t = 120.0)]
    running_within: f64,
}

/// The saved arguments, parsed as `eval` parses its own.
#[derive(Parser, Debug)]
struct SavedRun {
    #[command(flatten)]
    args: TablesArgs,
}

/// What a shard's manifest says.
#[derive(Debug, Clone, PartialEq)]
struct Manifest {
    /// The table, as `--table` spells it.
    table: String,
    shard: Shard,
    /// The run's `eval` arguments, without --shard, --out, --resume and --threads.
    args: Vec<String>,
}

fn table_key(table: Table) -> &'static str {
    let name = table.name();
    name.strip_prefix("table").unwrap_or(name)
}

fn manifest_path(dir: &Path, table_name: &str, s: Shard) -> PathBuf {
    dir.join(format!("{table_name}.{}.json", s.tag()))
}

/// Writes shard `s`'s manifest of `table` into `dir`.
pub(super) fn write_manifest(dir: &Path, table: Table, s: Shard) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let m = serde_json::json!({ "table": table_key(table), "shard": format!("{}/{}", s.k, s.n), "args": super::common::run_args("eval", &["--shard", "--out", "--threads"]) });
    let path = manifest_path(dir, table.name(), s);
    std::fs::write(&path, format!("{m}\n")).with_context(|| format!("cannot write {}", path.display()))
}

fn read_manifest(path: &Path) -> Result<Manifest> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read the manifest {}", path.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let field = |k: &str| v.get(k).with_context(|| format!("{}: no \"{k}\"", path.display()));
    let table = field("table")?.as_str().context("\"table\" is not a string")?.to_string();
    let shard = Shard::parse(field("shard")?.as_str().context("\"shard\" is not a string")?)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let args = field("args")?
        .as_array()
        .context("\"args\" is not a list")?
        .iter()
        .map(|a| a.as_str().map(str::to_string).context("an argument is not a string"))
        .collect::<Result<_>>()?;
    Ok(Manifest { table, shard, args })
}

/// The plan and experiment of a manifest's run.
fn rebuild(m: &Manifest) -> Result<(TablesArgs, Plan, Table, Experiment)> {
    let saved = SavedRun::try_parse_from(std::iter::once("eval".to_string()).chain(m.args.iter().cloned()))
        .map_err(|e| anyhow::anyhow!("the manifest's arguments do not parse: {e}"))?;
    let args = saved.args;
    let plan = Plan::of(&args)?;
    let table = Table::parse(&m.table).with_context(|| format!("the manifest's table {} is unknown", m.table))?;
    let e = plan.experiment(&args, table)?;
    Ok((args, plan, table, e))
}

/// `NAME_trials.shard-K-of-N.jsonl` → (NAME, shard).
fn shard_file(path: &Path) -> Option<(String, Shard)> {
    let file = path.file_name()?.to_str()?;
    let rest = file.strip_suffix(".jsonl")?;
    let (name, tag) = rest.split_once("_trials.shard-")?;
    let (k, n) = tag.split_once("-of-")?;
    Some((name.to_string(), Shard::parse(&format!("{k}/{n}")).ok()?))
}

/// The shard files named, directories expanded, in name order.
fn shard_files(given: &[PathBuf]) -> Result<Vec<(PathBuf, String, Shard)>> {
    let mut out = Vec::new();
    for p in given {
        if p.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("cannot read {}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| shard_file(f).is_some())
                .collect();
            found.sort();
            out.extend(found);
        } else if shard_file(p).is_some() {
            out.push(p.clone());
        } else {
            bail!("{}: not a shard file (NAME_trials.shard-K-of-N.jsonl)", p.display());
        }
    }
    Ok(out
        .into_iter()
        .filter_map(|p| {
            let (name, s) = shard_file(&p)?;
            Some((p, name, s))
        })
        .collect())
}

/// `fieldpilot eval merge`.
pub(crate) fn merge(a: MergeArgs) -> Result<ExitCode> {
    let files = shard_files(&a.files)?;
    if files.is_empty() {
        bail!("no shard files (NAME_trials.shard-K-of-N.jsonl) in {:?}", a.files);
    }
    let mut names: Vec<&str> = files.iter().map(|f| f.1.as_str()).collect();
    names.dedup();
    names.sort_unstable();
    names.dedup();
    for name in names {
        let mine: Vec<&(PathBuf, String, Shard)> = files.iter().filter(|f| f.1 == name).collect();
        let manifests: Vec<Manifest> = mine
            .iter()
            .map(|(p, _, s)| read_manifest(&manifest_path(p.parent().unwrap_or(Path::new(".")), name, *s)))
            .collect::<Result<_>>()?;
        let first = &manifests[0];
        for (m, (p, ..)) in manifests.iter().zip(&mine) {
            if m.args != first.args || m.table != first.table {
                bail!(
                    "{} is of another run than {}: `eval {}` against `eval {}`",
                    p.display(),
                    mine[0].0.display(),
                    m.args.join(" "),
                    first.args.join(" ")
                );
            }
            if m.shard.n != first.shard.n {
                bail!("{} is shard {}/{}, the others are of {}", p.display(), m.shard.k, m.shard.n, first.shard.n);
            }
        }
        let (args, plan, table, e) = rebuild(first)?;
        let texts: Vec<(String, String)> = mine
            .iter()
            .map(|(p, ..)| {
                let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
                Ok((p.display().to_string(), text))
            })
            .collect::<Result<_>>()?;
        let n = first.shard.n;
        let records =
            fieldpilot::eval::shard::merge(&e, &texts, Some(n)).map_err(|err| anyhow::anyhow!("{name}: {err}"))?;
        let md = table_markdown(&args, &plan, table, &e, &records);
        print!("{md}");
        let made = format!(
            "<!-- made by `{}`; merged from {n} shards by `fieldpilot eval merge` -->\n",
            made_by(&args, &plan, table, e.trials)
        );
        write_table_files(&a.out, table, &e, &records, &(made + &md))?;
        println!("\n{name}: {} trials merged from {n} shards into {}\n", records.len(), a.out.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// What one shard is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ShardState {
    Done,
    Running,
    Stopped,
    Missing,
}

/// `fieldpilot eval status`.
pub(crate) fn status(a: StatusArgs) -> Result<ExitCode> {
    let mut manifests: Vec<(String, Manifest)> = Vec::new();
    for entry in std::fs::read_dir(&a.dir).with_context(|| format!("cannot read {}", a.dir.display()))? {
        let p = entry?.path();
        let Some(file) = p.file_name().and_then(|f| f.to_str()) else { continue };
        if let Some((name, _)) = file.strip_suffix(".json").and_then(|r| r.split_once(".shard-")) {
            manifests.push((name.to_string(), read_manifest(&p)?));
        }
    }
    if manifests.is_empty() {
        bail!("no shard manifests (NAME.shard-K-of-N.json) in {}", a.dir.display());
    }
    manifests.sort_by(|x, y| (&x.0, x.1.shard.k).cmp(&(&y.0, y.1.shard.k)));
    let mut names: Vec<String> = manifests.iter().map(|m| m.0.clone()).collect();
    names.dedup();
    for name in names {
        let mine: Vec<&Manifest> = manifests.iter().filter(|m| m.0 == name).map(|m| &m.1).collect();
        let n = mine[0].shard.n;
        if mine.iter().any(|m| m.shard.n != n || m.args != mine[0].args) {
            bail!("{}: the manifests of {name} are of more than one run", a.dir.display());
        }
        let (.., e) = rebuild(mine[0])?;
        let mut again = Vec::new();
        let mut counts = [0usize; 4];
        for k in 1..=n {
            let s = Shard { k, n };
            let expected = jobs(&e, Some(s)).len();
            let path = a.dir.join(format!("{name}_trials.{}.jsonl", s.tag()));
            let (state, done) = shard_state(&e, &path, expected, mine.iter().any(|m| m.shard.k == k), a.running_within);
            counts[state as usize] += 1;
            if matches!(state, ShardState::Stopped | ShardState::Missing) {
                again.push(k.to_string());
            }
            if !a.missing {
                println!("{name} shard {k}/{n}: {:<8} {done}/{expected} trials", format!("{state:?}").to_lowercase());
            }
        }
        if a.missing {
            if !again.is_empty() {
                println!(
                    "{}{}",
                    if manifests.iter().any(|m| m.0 != name) { format!("{name} ") } else { String::new() },
                    again.join(",")
                );
            }
        } else {
            println!(
                "{name}: {} done, {} running, {} stopped, {} missing of {n} shards",
                counts[0], counts[1], counts[2], counts[3]
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// A shard's state from its records file: all its trials there (done), some and written to
/// within `running_within` s (running), some but not lately (stopped), no file (missing).
fn shard_state(
    e: &Experiment,
    path: &Path,
    expected: usize,
    has_manifest: bool,
    running_within: f64,
) -> (ShardState, usize) {
    let Ok(text) = std::fs::read_to_string(path) else {
        return (if has_manifest { ShardState::Stopped } else { ShardState::Missing }, 0);
    };
    let done = read_jsonl(e, &text).records.len();
    let fresh = std::fs::metadata(path)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.elapsed().ok())
        .is_some_and(|age| age.as_secs_f64() <= running_within);
    let state = if done >= expected {
        ShardState::Done
    } else if fresh {
        ShardState::Running
    } else {
        ShardState::Stopped
    };
    (state, done)
}
