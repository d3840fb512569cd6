//! `fieldpilot eval` (the tables): the arguments checked into a plan, then per table the
//! experiment, its journal (resumable), the run with its progress line, the markdown, and
//! the files of `--out` with the command that made them.

use super::eval::{EvalSensor, TablesArgs};
use anyhow::{Context, Result, bail};
use fieldpilot::control::Avoider;
use fieldpilot::control::{AvoidParams, DrlCascade};
use fieldpilot::eval::experiment::{
    Experiment, SensorChoice, TrialRecord, WorldFiles, read_jsonl, summarize, to_csv, to_jsonl,
};
use fieldpilot::eval::journal::Journal;
use fieldpilot::eval::shard::{Shard, run_shard};
use fieldpilot::eval::tables::{Table, cells, files_cells, markdown};
use fieldpilot::sim::Realism;
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use std::path::Path;
use std::process::ExitCode;

/// What the arguments ask for, checked.
pub(super) struct Plan {
    model: Quadrotor,
    cascade: DrlCascade,
    base: AvoidParams,
    envs: Vec<(f64, usize)>,
    variants: Vec<Avoider>,
    files: Option<WorldFiles>,
    tables: Vec<Table>,
    realism: Realism,
    sensor: Option<SensorChoice>,
    threads: usize,
    shard: Option<Shard>,
    /// The sweep grid's points: each a list of (FP_* name, value).
    grid: Vec<Vec<(String, String)>>,
}

pub(super) fn eval_tables(a: TablesArgs) -> Result<ExitCode> {
    let plan = Plan::of(&a)?;
    for &table in &plan.tables {
        run_table(&a, &plan, table)?;
    }
    Ok(ExitCode::SUCCESS)
}

impl Plan {
    pub(super) fn of(a: &TablesArgs) -> Result<Self> {
        let model = Quadrotor::new(VehicleParams::cf2x());
        let cascade = match &a.policies {
            Some(d) => DrlCascade::new(model.clone(), fieldpilot::control::DrlPolicies::from_dir(d)?),
            None => DrlCascade::shipped(model.clone()),
        };
        let base = a.apf.params(&cascade)?;
        let envs = a
            .envs
            .iter()
            .map(|e| {
                let (d, n) = e.split_once(',').ok_or_else(|| anyhow::anyhow!("--env {e}: expected D_MIN,N"))?;
                Ok((d.trim().parse::<f64>()?, n.trim().parse::<usize>()?))
            })
            .collect::<Result<Vec<_>>>()?;
        let variants = a.controllers.iter().map(|k| k.avoider()).collect::<Result<Vec<_>>>()?;
        let files = if a.worlds.is_empty() { None } else { Some(super::common::read_world_files(&a.worlds)?) };
        let tables = Self::tables(a, files.is_some())?;
        let threads = a.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1);
        let realism = a.realism.realism(None)?;
        let shard = a.shard.as_deref().map(Shard::parse).transpose().map_err(|e| anyhow::anyhow!(e))?;
        let sensor = Self::sensor(a)?;
        let grid = sweep_grid(&a.sweeps, &base)?;
        Ok(Self { model, cascade, base, envs, variants, files, tables, realism, sensor, threads, shard, grid })
    }

    /// The tables asked for, each once, in order (default 2, 4, 5, 6, or `files` with --worlds).
    fn tables(a: &TablesArgs, with_files: bool) -> Result<Vec<Table>> {
        let names = match (with_files, a.tables.is_empty()) {
            (true, true) => vec!["files".into()],
            (_, true) => vec!["2".into(), "4".into(), "5".into(), "6".into()],
            (_, false) => a.tables.clone(),
        };
        if with_files != names.iter().any(|n| n == "files") {
            bail!("--table files and --worlds go together");
        }
        let mut tables: Vec<Table> = Vec::new();
        for t in &names {
            let t = Table::parse(t)
                .ok_or_else(|| anyhow::anyhow!("--table {t}: expected 2, 3, 4, 5, 6, 7, extras, beyond or world"))?;
            if !tables.contains(&t) {
                tables.push(t);
            }
        }
        Ok(tables)
    }

    fn sensor(a: &TablesArgs) -> Result<Option<SensorChoice>> {
        Ok(match a.sensor {
            EvalSensor::Ideal if a.scan_noise != 0.0 => bail!("--scan-noise needs --sensor scan"),
            EvalSensor::Ideal => None,
            EvalSensor::Scan if !(a.scan_noise.is_finite() && (0.0..=1.0).contains(&a.scan_noise)) => {
                bail!("--scan-noise {}: expected 0..1 m", a.scan_noise)
            }
            EvalSensor::Scan => Some(SensorChoice::Scan { noise_std_m: a.scan_noise }),
        })
    }

    /// `extras` and `beyond` choose their own sensors.
    fn sensor_of(&self, table: Table) -> Option<SensorChoice> {
        self.sensor.filter(|_| !matches!(table, Table::Extras | Table::Beyond))
    }

    /// The cells and trials of `table`, with this run's estimate, wind and sensor.
    pub(super) fn experiment(&self, a: &TablesArgs, table: Table) -> Result<Experiment> {
        let mut cells = match (&self.files, table) {
            (Some(f), Table::Files) => files_cells(f, &self.base, &self.variants, self.realism),
            _ => cells(table, &self.base, &self.envs, &self.variants),
        };
        if !matches!(table, Table::World | Table::Files) && !self.realism.is_off() {
            for c in &mut cells {
                c.realism = self.realism;
            }
        }
        let trials = match (table, &self.files) {
            (Table::Files, Some(f)) => a.trials.unwrap_or(f.worlds.len()),
            _ => a.trials.unwrap_or(100),
        };
        if let Some(s) = self.sensor_of(table) {
            for c in &mut cells {
                c.sensor = s;
            }
        }
        if !self.grid.is_empty() {
            cells = swept_cells(&cells, &self.grid)?;
        }
        Ok(Experiment { cells, trials, seed: a.seed, threads: self.threads })
    }
}

/// One table: run (resuming what `--out` holds), print, write.
fn run_table(a: &TablesArgs, plan: &Plan, table: Table) -> Result<()> {
    let e = plan.experiment(a, table)?;
    let total = fieldpilot::eval::shard::jobs(&e, plan.shard).len();
    let start = std::time::Instant::now();
    let name = table.name();
    let journal_name = match plan.shard {
        Some(s) => format!("{name}_trials.{}.jsonl", s.tag()),
        None => format!("{name}_trials.jsonl"),
    };
    // Incremental record: every finished trial is appended (and flushed) at once, so an
    // interrupted run loses nothing; `--resume` picks it up.
    let (done, sink) = match &a.out {
        Some(dir) => {
            if let Some(s) = plan.shard {
                super::eval_shards::write_manifest(dir, table, s)?;
            }
            let (done, journal) = open_journal(dir, &e, &journal_name, a.resume)?;
            (done, Some(journal))
        }
        None => (Vec::new(), None),
    };
    let on_record = |r: &TrialRecord| {
        if let Some(j) = &sink {
            j.record(&e, r);
        }
    };
    let kept = done.len();
    // A one-line progress bar on a terminal, a line per 10 % otherwise (logs, CI).
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let progress = |done: usize, total: usize| progress_line(name, tty, start, done, total);
    let records = run_shard(&plan.model, &plan.cascade, &e, plan.shard, done, &on_record, &progress);
    if tty {
        eprintln!();
    }
    if let Some(Err(err)) = sink.map(Journal::finish) {
        bail!("writing the trial records failed: {err}");
    }
    let failed = records.iter().filter(|r| r.error.is_some()).count();
    if failed > 0 {
        eprintln!("fieldpilot eval {name}: {failed} trial(s) panicked; they are in the JSON lines with their message");
    }
    let elapsed = start.elapsed().as_secs_f64();
    if let (Some(s), Some(dir)) = (plan.shard, &a.out) {
        // A shard's tables would be a slice's: only its complete, ordered records are written.
        let path = dir.join(&journal_name);
        let tmp = dir.join(format!("{journal_name}.tmp"));
        std::fs::write(&tmp, to_jsonl(&e, &records))?;
        std::fs::rename(&tmp, &path)?;
        println!(
            "fieldpilot eval {name}: shard {}/{}, {} trials in {elapsed:.1} s on {} thread(s), in {}; merge with `fieldpilot eval merge {} --out DIR`",
            s.k,
            s.n,
            records.len(),
            plan.threads,
            path.display(),
            dir.display()
        );
        return Ok(());
    }
    let md = table_markdown(a, plan, table, &e, &records);
    print!("{md}");
    println!("\n{total} trials in {elapsed:.1} s on {} thread(s)\n", plan.threads);
    if let Some(dir) = &a.out {
        // A resumed run says what it flew itself: the time is for those trials only.
        let flown = if kept > 0 {
            format!("{total} trials, {kept} kept from an earlier run and {} flown", total - kept)
        } else {
            format!("{total} trials")
        };
        let made = format!(
            "<!-- made by `{}`; {flown} in {elapsed:.1} s on {} thread(s) -->\n",
            made_by(a, plan, table, e.trials),
            plan.threads
        );
        write_table_files(dir, table, &e, &records, &(made + &md))?;
    }
    Ok(())
}

/// The markdown of `table`, saying which sensor it flew when not the paper's.
pub(super) fn table_markdown(
    a: &TablesArgs,
    plan: &Plan,
    table: Table,
    e: &Experiment,
    records: &[TrialRecord],
) -> String {
    let mut md = markdown(table, e, records);
    if !plan.grid.is_empty() {
        md.push_str(&format!("\n{}", fieldpilot::eval::tables::by_cell(e, records)));
    }
    if let Some(s) = &plan.sensor_of(table) {
        let said = format!(
            "Sensor: {} (`--sensor scan --scan-noise {}`), not the paper's ideal closest points.\n\n",
            fieldpilot::eval::tables::sensor_label(s),
            a.scan_noise
        );
        md.insert_str(0, &said);
    }
    md
}

/// The journal `file` in `dir`: the trials kept from an earlier run (`--resume`), and the
/// file rewritten with them (a torn last line dropped), to be appended to.
fn open_journal(
    dir: &Path,
    e: &Experiment,
    file: &str,
    resume: bool,
) -> Result<(Vec<TrialRecord>, Journal<std::fs::File>)> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let path = dir.join(file);
    let name = file.split('_').next().unwrap_or(file);
    let done = if resume && path.exists() {
        let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
        // Never mix trials of other options into this run, and never drop them when the
        // file is rewritten below: refuse instead.
        let read = read_jsonl(e, &text);
        if !read.foreign.is_empty() {
            bail!(
                "cannot resume {}: {}; run with the options that wrote it, or write to another --out",
                path.display(),
                read.foreign.join("; ")
            );
        }
        let (done, bad) = (read.records, read.unreadable);
        eprintln!("fieldpilot eval {name}: resuming, {} trials done, {bad} unreadable line(s) skipped", done.len());
        done
    } else {
        Vec::new()
    };
    let f = std::fs::File::create(&path).with_context(|| format!("cannot write {}", path.display()))?;
    let journal = Journal::new(f, e, &done).with_context(|| format!("cannot write {}", path.display()))?;
    Ok((done, journal))
}

/// The progress of a run: a bar redrawn on a terminal (every 1 %), a line per 10 % otherwise.
fn progress_line(name: &str, tty: bool, start: std::time::Instant, done: usize, total: usize) {
    let every = if tty { (total / 100).max(1) } else { (total / 10).max(1) };
    if done.is_multiple_of(every) || done == total {
        let el = start.elapsed().as_secs_f64();
        let eta = el / done as f64 * (total - done) as f64;
        let bar: String = (0..30).map(|i| if i * total < 30 * done { '#' } else { '.' }).collect();
        let line = format!("fieldpilot eval {name}: [{bar}] {done}/{total} trials, {el:.1} s, ~{eta:.0} s left");
        if tty { eprint!("\r{line}") } else { eprintln!("{line}") }
    }
}

/// The command line that makes `table` again, as the markdown's first line says.
pub(super) fn made_by(a: &TablesArgs, plan: &Plan, table: Table, trials: usize) -> String {
    let name = table.name();
    let realism_args = if plan.realism.is_off() || table == Table::World {
        String::new()
    } else {
        format!(
            "{}{}{}",
            a.realism.estimate.as_ref().map(|s| format!(" --estimate {s}")).unwrap_or_default(),
            a.realism.wind.as_ref().map(|s| format!(" --wind {s}")).unwrap_or_default(),
            a.realism.gusts.map(|g| format!(" --gusts {g}")).unwrap_or_default()
        )
    };
    format!(
        "fieldpilot eval --table {} --trials {} --seed {}{}{}{realism_args}{}{}{}{}",
        name.strip_prefix("table").unwrap_or(name),
        trials,
        a.seed,
        a.worlds.iter().map(|w| format!(" --worlds '{w}'")).collect::<String>(),
        a.policies.as_ref().map(|d| format!(" --policies {}", d.display())).unwrap_or_default(),
        plan.sensor_of(table).map(|_| format!(" --sensor scan --scan-noise {}", a.scan_noise)).unwrap_or_default(),
        a.apf.fp.flags(),
        a.sweeps.iter().map(|w| format!(" --sweep {w}")).collect::<String>(),
        if a.envs.is_empty() && a.controllers.is_empty() { "" } else { " (restricted: see --env/--controller)" }
    )
}

/// `<table>.md`, `_trials.csv`, the complete `_trials.jsonl` and `_scr.svg` in `dir`.
pub(super) fn write_table_files(
    dir: &Path,
    table: Table,
    e: &Experiment,
    records: &[TrialRecord],
    doc: &str,
) -> Result<()> {
    let name = table.name();
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    std::fs::write(dir.join(format!("{name}.md")), doc)?;
    std::fs::write(dir.join(format!("{name}_trials.csv")), to_csv(e, records))?;
    // The complete, ordered file (written beside, then renamed over the incremental one).
    let tmp = dir.join(format!("{name}_trials.jsonl.tmp"));
    std::fs::write(&tmp, to_jsonl(e, records))?;
    std::fs::rename(&tmp, dir.join(format!("{name}_trials.jsonl")))?;
    let sums: Vec<_> = (0..e.cells.len()).map(|i| summarize(records, i)).collect();
    let groups: Vec<String> = e.cells.iter().map(|c| c.label.clone()).collect();
    let scr: Vec<f64> = sums.iter().map(|m| m.scr()).collect();
    let title = format!("{name}: success rate per vehicle ({} trials per cell)", e.trials);
    let grid = (table == Table::World).then(|| fieldpilot::eval::tables::world_grid(&scr)).flatten();
    let svg = match grid {
        Some((rows, columns, panels)) => fieldpilot::eval::plot::heat_grid(&title, &rows, &columns, &panels),
        None => fieldpilot::eval::plot::bar_chart(&title, "SCR", &groups, &[("SCR".into(), scr)]),
    };
    std::fs::write(dir.join(format!("{name}_scr.svg")), svg)?;
    Ok(())
}

/// `--sweep NAME=V1,V2` options as the points of their grid (the first option varies
/// slowest), each checked against the base: a known parameter, values it takes, and a change
/// in what the avoidance flies (a bridge-only parameter would sweep nothing).
fn sweep_grid(sweeps: &[String], base: &AvoidParams) -> Result<Vec<Vec<(String, String)>>> {
    let mut grid: Vec<Vec<(String, String)>> = vec![Vec::new()];
    for w in sweeps {
        let (name, values) = w.split_once('=').with_context(|| format!("--sweep {w}: expected NAME=V1,V2,…"))?;
        let name = name.trim().to_string();
        let values: Vec<String> = values.split(',').map(|v| v.trim().to_string()).filter(|v| !v.is_empty()).collect();
        if values.is_empty() {
            bail!("--sweep {w}: no values");
        }
        let flown: Vec<AvoidParams> =
            values.iter().map(|v| swept(base, &[(name.clone(), v.clone())])).collect::<Result<_>>()?;
        if flown.windows(2).all(|p| p[0] == p[1]) && values.len() > 1 {
            bail!(
                "--sweep {w}: {name} does not change what eval flies (a bridge-only setting, or a planner knob without --fp-plan?)"
            );
        }
        let mut next = Vec::with_capacity(grid.len() * values.len());
        for point in &grid {
            for v in &values {
                let mut p = point.clone();
                p.push((name.clone(), v.clone()));
                next.push(p);
            }
        }
        grid = next;
    }
    Ok(if sweeps.is_empty() { Vec::new() } else { grid })
}

/// `p` with the grid point's FP_* parameters set, as the bridge sets them.
fn swept(p: &AvoidParams, point: &[(String, String)]) -> Result<AvoidParams> {
    let mut c = fieldpilot::bridge::BridgeConfig::new(1);
    (c.apf, c.shaping, c.plan) = (p.apf, p.shaping, p.plan);
    if let Some(fp) = c.shaping {
        c.stall_t_s = fp.stall_time_s;
    }
    for (n, v) in point {
        c = fieldpilot::bridge::params::assign(&c, &format!("{n}={v}")).map_err(|e| anyhow::anyhow!("--sweep: {e}"))?;
    }
    Ok(c.avoid())
}

/// Every APF cell once per grid point, the point in its label; other cells (A*) once.
fn swept_cells(
    cells: &[fieldpilot::eval::experiment::Cell],
    grid: &[Vec<(String, String)>],
) -> Result<Vec<fieldpilot::eval::experiment::Cell>> {
    use fieldpilot::eval::experiment::Method;
    let mut out = Vec::new();
    for c in cells {
        let Method::Apf(p) = &c.method else {
            out.push(c.clone());
            continue;
        };
        for point in grid {
            let said: Vec<String> = point.iter().map(|(n, v)| format!("{n}={v}")).collect();
            let method = Method::Apf(swept(p, point)?);
            out.push(fieldpilot::eval::experiment::Cell {
                label: format!("{} {}", c.label, said.join(" ")),
                method,
                ..c.clone()
            });
        }
    }
    Ok(out)
}
