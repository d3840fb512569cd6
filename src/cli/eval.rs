//! `fieldpilot eval` (the paper's Tables 2–7 and the controller report) and `fieldpilot plot`
//! (one trial from above).

use super::common::{ApfArgs, RealismArgs, ScenarioArgs, ScenarioKind, VehicleOpt, read_world};
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub(crate) struct EvalArgs {
    #[command(subcommand)]
    what: Option<EvalWhat>,
    #[command(flatten)]
    tables: TablesArgs,
}

#[derive(Subcommand, Debug)]
enum EvalWhat {
    /// Step responses and point-to-point flights: DRL cascade beside the SE(3) baseline.
    Controllers(ControllersArgs),
}

/// The paper's experiments: `fieldpilot eval --table 2 --trials 1000` is its protocol.
#[derive(Args, Debug)]
struct TablesArgs {
    /// Table to run: 2 (also gives 3 and 7), 4, 5, 6, `extras` (beyond the paper's
    /// switches), `beyond` (fieldpilot's method beside controller 1, every scenario and
    /// sensor) or `world` (both in every real-world family, estimate preset and two winds);
    /// repeatable; default 2, 4, 5 and 6 (or, with --worlds, your files).
    #[arg(long = "table")]
    tables: Vec<String>,
    /// Fly these world files (a file, a directory, or a pattern with `*` in the file name,
    /// e.g. 'DIR/*.toml'; repeatable) with controller 1 and fieldpilot's method (or
    /// --controller): the `files` table. Trial k flies file k mod N; --trials defaults to N.
    #[arg(long = "worlds", value_name = "PATTERN")]
    worlds: Vec<String>,
    /// Trials per cell; the paper's protocol is 1000. Default 100 (with --worlds: one per file).
    #[arg(long)]
    trials: Option<usize>,
    /// Master seed of the worlds (trial k of every cell flies the same world).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Table 2 only: this environment, as D_MIN,N (repeatable); default the paper's four.
    #[arg(long = "env", value_name = "D_MIN,N")]
    envs: Vec<String>,
    /// Tables 2 and 4 only: these controllers (the paper's 1, 2, 3, or `fieldpilot`;
    /// repeatable); default the paper's three.
    #[arg(long = "controller")]
    controllers: Vec<String>,
    /// Write <table>.md, <table>_trials.csv, <table>_trials.jsonl and <table>_scr.svg here;
    /// the JSON lines grow trial by trial while the run goes.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue an interrupted run: keep the trials already in <out>/<table>_trials.jsonl and
    /// run only the missing ones (same options and seed required: trials of a cell this run does
    /// not have, or flown with other options, make it refuse with the reason).
    #[arg(long, requires = "out")]
    resume: bool,
    /// Directory with angular.toml, vertical.toml, horizontal.toml to fly instead of the
    /// shipped policies (e.g. networks trained without the odd symmetry).
    #[arg(long)]
    policies: Option<PathBuf>,
    /// What the APF controllers sense in Tables 2-6: the paper's ideal closest points, or the
    /// 72 × 5° scan clustered into obstacles (`extras` and `beyond` choose their own).
    #[arg(long, value_enum, default_value_t = EvalSensor::Ideal)]
    sensor: EvalSensor,
    /// With `--sensor scan`: the scan's range noise, standard deviation (m).
    #[arg(long, default_value_t = 0.0, value_name = "M")]
    scan_noise: f64,
    /// The estimate and wind of every cell (the `world` table sets its own; with --worlds, a
    /// file's [environment] when these are not given).
    #[command(flatten)]
    realism: RealismArgs,
    #[command(flatten)]
    apf: ApfArgs,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum EvalSensor {
    /// The closest point of every obstacle within the sensing range (the paper's).
    Ideal,
    /// The 72-sector scan (OBSTACLE_DISTANCE's), clustered.
    Scan,
}

#[derive(Args, Debug)]
struct ControllersArgs {
    /// Seed of the random targets.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Attitude, vertical and horizontal steps per section.
    #[arg(long, default_value_t = 20)]
    steps: usize,
    /// 3-D point-to-point flights.
    #[arg(long, default_value_t = 100)]
    flights: usize,
    /// Directory with angular.toml, vertical.toml, horizontal.toml (default: the shipped policies).
    #[arg(long)]
    policies: Option<PathBuf>,
    #[command(flatten)]
    vehicle: VehicleOpt,
    /// Write controllers.md and controllers.json here.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// `fieldpilot plot`: one trial, flown in-process, drawn from above.
#[derive(Args, Debug)]
pub(crate) struct PlotArgs {
    /// The world: one of the paper's scenarios (default crossing; ignored with --world).
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Fly this world file instead of a generated one.
    #[arg(long)]
    world: Option<PathBuf>,
    /// Controller: 1, 2, 3 (the paper's APF + DRL variants), `fieldpilot` (fieldpilot's
    /// method) or `astar` (A* + SE(3)).
    #[arg(long, default_value = "1")]
    controller: String,
    /// Feed the controllers the clustered 72-sector scan instead of ideal proximity.
    #[arg(long)]
    scan: bool,
    /// Output SVG (default trial.svg).
    #[arg(long, default_value = "trial.svg")]
    out: PathBuf,
    #[command(flatten)]
    realism: RealismArgs,
    #[command(flatten)]
    apf: ApfArgs,
}

pub(crate) fn eval(a: EvalArgs) -> Result<ExitCode> {
    match a.what {
        Some(EvalWhat::Controllers(c)) => eval_controllers(c),
        None => eval_tables(a.tables),
    }
}

fn eval_controllers(a: ControllersArgs) -> Result<ExitCode> {
    use fieldpilot::control::{DrlCascade, DrlPolicies};
    let model = a.vehicle.load()?;
    let policies = match &a.policies {
        Some(d) => DrlPolicies::from_dir(d)?,
        None => DrlPolicies::shipped(),
    };
    let drl = DrlCascade::new(model.clone(), policies);
    let report = fieldpilot::eval::controllers::run(&model, &drl, a.seed, a.steps, a.flights);
    let shipped = a.policies.as_ref().map(|_| DrlCascade::shipped(model.clone()));
    let realism = fieldpilot::eval::controllers::run_realism(&model, &drl, shipped.as_ref(), a.seed, a.flights);
    let md = report.to_markdown() + &realism.to_markdown();
    print!("{md}");
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        std::fs::write(dir.join("controllers.md"), &md)?;
        std::fs::write(dir.join("controllers.json"), report.to_json())?;
    }
    Ok(ExitCode::SUCCESS)
}

fn eval_tables(a: TablesArgs) -> Result<ExitCode> {
    use fieldpilot::eval::experiment::{Experiment, summarize, to_csv, to_jsonl};
    use fieldpilot::eval::tables::{Table, TableController, cells, markdown};
    let model = Quadrotor::new(VehicleParams::cf2x());
    let cascade = match &a.policies {
        Some(d) => fieldpilot::control::DrlCascade::new(model.clone(), fieldpilot::control::DrlPolicies::from_dir(d)?),
        None => fieldpilot::control::DrlCascade::shipped(model.clone()),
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
    let variants = a
        .controllers
        .iter()
        .map(|k| {
            TableController::parse(k)
                .ok_or_else(|| anyhow::anyhow!("--controller {k}: expected 1, 2, 3 (the paper's) or fieldpilot"))
        })
        .collect::<Result<Vec<_>>>()?;
    let files = if a.worlds.is_empty() { None } else { Some(super::common::read_world_files(&a.worlds)?) };
    let names = match (&files, a.tables.is_empty()) {
        (Some(_), true) => vec!["files".into()],
        (_, true) => vec!["2".into(), "4".into(), "5".into(), "6".into()],
        (_, false) => a.tables.clone(),
    };
    if files.is_some() != names.iter().any(|n| n == "files") {
        bail!("--table files and --worlds go together");
    }
    let realism = a.realism.realism(None)?;
    let mut tables: Vec<Table> = Vec::new();
    for t in &names {
        let t = Table::parse(t)
            .ok_or_else(|| anyhow::anyhow!("--table {t}: expected 2, 3, 4, 5, 6, 7, extras, beyond or world"))?;
        if !tables.contains(&t) {
            tables.push(t);
        }
    }
    let sensor = match a.sensor {
        EvalSensor::Ideal if a.scan_noise != 0.0 => anyhow::bail!("--scan-noise needs --sensor scan"),
        EvalSensor::Ideal => None,
        EvalSensor::Scan if !(a.scan_noise.is_finite() && (0.0..=1.0).contains(&a.scan_noise)) => {
            anyhow::bail!("--scan-noise {}: expected 0..1 m", a.scan_noise)
        }
        EvalSensor::Scan => Some(fieldpilot::eval::experiment::SensorChoice::Scan { noise_std_m: a.scan_noise }),
    };
    let threads = a.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1);
    for table in tables {
        let mut cells = match (&files, table) {
            (Some(f), Table::Files) => fieldpilot::eval::tables::files_cells(f, &base, &variants, realism),
            _ => cells(table, &base, &envs, &variants),
        };
        if !matches!(table, Table::World | Table::Files) && !realism.is_off() {
            for c in &mut cells {
                c.realism = realism;
            }
        }
        let trials = match (table, &files) {
            (Table::Files, Some(f)) => a.trials.unwrap_or(f.worlds.len()),
            _ => a.trials.unwrap_or(100),
        };
        // `extras` and `beyond` choose their own sensors.
        let sensor = sensor.filter(|_| !matches!(table, Table::Extras | Table::Beyond));
        if let Some(s) = sensor {
            for c in &mut cells {
                c.sensor = s;
            }
        }
        let e = Experiment { cells, trials, seed: a.seed, threads };
        let total = e.cells.len() * e.trials;
        let start = std::time::Instant::now();
        let name = table.name();
        // A one-line progress bar on a terminal, a line per 10 % otherwise (logs, CI).
        let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
        // Incremental record: every finished trial is appended (and flushed) at once, so an
        // interrupted run loses nothing; `--resume` picks it up.
        let (done, sink) = match &a.out {
            Some(dir) => {
                std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
                let path = dir.join(format!("{name}_trials.jsonl"));
                let done = if a.resume && path.exists() {
                    let text =
                        std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
                    // Never mix trials of other options into this run, and never drop them
                    // when the file is rewritten below: refuse instead.
                    let read = fieldpilot::eval::experiment::read_jsonl(&e, &text);
                    if !read.foreign.is_empty() {
                        anyhow::bail!(
                            "cannot resume {}: {}; run with the options that wrote it, or write to another --out",
                            path.display(),
                            read.foreign.join("; ")
                        );
                    }
                    let (done, bad) = (read.records, read.unreadable);
                    eprintln!(
                        "fieldpilot eval {name}: resuming, {} trials done, {bad} unreadable line(s) skipped",
                        done.len()
                    );
                    done
                } else {
                    Vec::new()
                };
                // Rewrite what is kept (drops a torn last line), then append.
                let f = std::fs::File::create(&path).with_context(|| format!("cannot write {}", path.display()))?;
                let journal = fieldpilot::eval::journal::Journal::new(f, &e, &done)
                    .with_context(|| format!("cannot write {}", path.display()))?;
                (done, Some(journal))
            }
            None => (Vec::new(), None),
        };
        let on_record = |r: &fieldpilot::eval::experiment::TrialRecord| {
            if let Some(j) = &sink {
                j.record(&e, r);
            }
        };
        let kept = done.len();
        let records =
            fieldpilot::eval::experiment::run_resumable(&model, &cascade, &e, done, &on_record, &|done, total| {
                let every = if tty { (total / 100).max(1) } else { (total / 10).max(1) };
                if done % every == 0 || done == total {
                    let el = start.elapsed().as_secs_f64();
                    let eta = el / done as f64 * (total - done) as f64;
                    let bar: String = (0..30).map(|i| if i * total < 30 * done { '#' } else { '.' }).collect();
                    let line =
                        format!("fieldpilot eval {name}: [{bar}] {done}/{total} trials, {el:.1} s, ~{eta:.0} s left");
                    if tty { eprint!("\r{line}") } else { eprintln!("{line}") }
                }
            });
        if tty {
            eprintln!();
        }
        if let Some(Err(err)) = sink.map(fieldpilot::eval::journal::Journal::finish) {
            bail!("writing the trial records failed: {err}");
        }
        let failed = records.iter().filter(|r| r.error.is_some()).count();
        if failed > 0 {
            eprintln!(
                "fieldpilot eval {name}: {failed} trial(s) panicked; they are in the JSON lines with their message"
            );
        }
        let mut md = markdown(table, &e, &records);
        if let Some(s) = &sensor {
            let said = format!(
                "Sensor: {} (`--sensor scan --scan-noise {}`), not the paper's ideal closest points.\n\n",
                fieldpilot::eval::tables::sensor_label(s),
                a.scan_noise
            );
            md.insert_str(0, &said);
        }
        let elapsed = start.elapsed().as_secs_f64();
        print!("{md}");
        println!("\n{total} trials in {elapsed:.1} s on {threads} thread(s)\n");
        if let Some(dir) = &a.out {
            std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
            let realism_args = if realism.is_off() || table == Table::World {
                String::new()
            } else {
                format!(
                    "{}{}{}",
                    a.realism.estimate.as_ref().map(|s| format!(" --estimate {s}")).unwrap_or_default(),
                    a.realism.wind.as_ref().map(|s| format!(" --wind {s}")).unwrap_or_default(),
                    a.realism.gusts.map(|g| format!(" --gusts {g}")).unwrap_or_default()
                )
            };
            let cmd = format!(
                "fieldpilot eval --table {} --trials {} --seed {}{}{}{realism_args}{}{}{}",
                name.strip_prefix("table").unwrap_or(name),
                trials,
                a.seed,
                a.worlds.iter().map(|w| format!(" --worlds '{w}'")).collect::<String>(),
                a.policies.as_ref().map(|d| format!(" --policies {}", d.display())).unwrap_or_default(),
                sensor.map(|_| format!(" --sensor scan --scan-noise {}", a.scan_noise)).unwrap_or_default(),
                a.apf.fp.flags(),
                if a.envs.is_empty() && a.controllers.is_empty() {
                    ""
                } else {
                    " (restricted: see --env/--controller)"
                }
            );
            // A resumed run says what it flew itself: the time is for those trials only.
            let flown = if kept > 0 {
                format!("{total} trials, {kept} kept from an earlier run and {} flown", total - kept)
            } else {
                format!("{total} trials")
            };
            let doc = format!("<!-- made by `{cmd}`; {flown} in {elapsed:.1} s on {threads} thread(s) -->\n{md}");
            std::fs::write(dir.join(format!("{name}.md")), doc)?;
            std::fs::write(dir.join(format!("{name}_trials.csv")), to_csv(&e, &records))?;
            // The complete, ordered file (written beside, then renamed over the incremental one).
            let tmp = dir.join(format!("{name}_trials.jsonl.tmp"));
            std::fs::write(&tmp, to_jsonl(&e, &records))?;
            std::fs::rename(&tmp, dir.join(format!("{name}_trials.jsonl")))?;
            let sums: Vec<_> = (0..e.cells.len()).map(|i| summarize(&records, i)).collect();
            let groups: Vec<String> = e.cells.iter().map(|c| c.label.clone()).collect();
            let scr: Vec<f64> = sums.iter().map(|m| m.scr()).collect();
            let title = format!("{name}: success rate per vehicle ({} trials per cell)", e.trials);
            let grid = (table == Table::World).then(|| fieldpilot::eval::tables::world_grid(&scr)).flatten();
            let svg = match grid {
                Some((rows, columns, panels)) => fieldpilot::eval::plot::heat_grid(&title, &rows, &columns, &panels),
                None => fieldpilot::eval::plot::bar_chart(&title, "SCR", &groups, &[("SCR".into(), scr)]),
            };
            std::fs::write(dir.join(format!("{name}_scr.svg")), svg)?;
        }
    }
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn plot(a: PlotArgs) -> Result<ExitCode> {
    use fieldpilot::eval::experiment::{Cell, Method, SensorChoice, fly};
    use fieldpilot::eval::plot::{Track, top_view};
    use fieldpilot::eval::tables::TableController;
    use fieldpilot::sim::Outcome;
    let model = Quadrotor::new(VehicleParams::cf2x());
    let cascade = fieldpilot::control::DrlCascade::shipped(model.clone());
    let base = a.apf.params(&cascade)?;
    let scenario = a.scenario.eval_scenario(ScenarioKind::Crossing);
    let seed = a.scenario.seed_or(0);
    let world = match &a.world {
        Some(p) => read_world(p)?,
        None => a.scenario.generate(ScenarioKind::Crossing, 0, None)?,
    };
    let method = if a.controller == "astar" {
        Method::AstarSe3(fieldpilot::eval::astar::PlannerParams::default())
    } else {
        let c = TableController::parse(&a.controller)
            .ok_or_else(|| anyhow::anyhow!("--controller {}: expected 1, 2, 3, fieldpilot or astar", a.controller))?;
        Method::Apf(c.params(&base))
    };
    let sensor = if a.scan { SensorChoice::Scan { noise_std_m: 0.0 } } else { SensorChoice::Ideal };
    let realism = a.realism.realism(Some(&world))?;
    let cell = Cell { label: a.controller.clone(), scenario, method, sensor, max_steps: 3000, realism };
    let Some(r) = fly(&model, &cascade, &cell, &world, seed) else {
        bail!("A* found no path in this world");
    };
    let dt = fieldpilot::sim::SimConfig::default().control_dt();
    let tracks: Vec<Track> = r
        .vehicles
        .iter()
        .zip(&world.vehicles)
        .map(|(v, spec)| {
            let collision = match v.outcome {
                Outcome::Collided { time_s, .. } => {
                    let k = ((time_s / dt).round() as usize).min(v.path_m.len().saturating_sub(1));
                    v.path_m.get(k).map(|p| (p.x, p.y))
                }
                _ => None,
            };
            Track {
                name: format!("{}: {}", v.name, v.outcome),
                points: v.path_m.iter().map(|p| (p.x, p.y)).collect(),
                target: (spec.target_m[0], spec.target_m[1]),
                collision,
            }
        })
        .collect();
    let extra = if realism.is_off() { String::new() } else { format!(", {}", realism.describe()) };
    let plan = if a.apf.fp.fp_plan && a.controller == "fieldpilot" { "+plan" } else { "" };
    let title =
        format!("{} — controller {}{plan}{}{extra}", world.name, a.controller, if a.scan { ", scan" } else { "" });
    std::fs::write(&a.out, top_view(&title, &world, &tracks))
        .with_context(|| format!("cannot write {}", a.out.display()))?;
    for v in &r.vehicles {
        println!("{}: {} (min clearance {:.3} m, {} sharp turns)", v.name, v.outcome, v.min_clearance_m, v.sharp_turns);
    }
    println!("wrote {}", a.out.display());
    Ok(if r.any_collision() { ExitCode::from(3) } else { ExitCode::SUCCESS })
}
