//! `fieldpilot eval` (the paper's Tables 2–7 and the controller report) and `fieldpilot plot`
//! (one trial from above).

use super::common::{ApfArgs, ControllerArg, RealismArgs, ScenarioArgs, ScenarioKind, VehicleOpt, read_world};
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
    /// Merge the shards of one run (`--shard K/N`) into its tables, after checking that they
    /// are exactly one run: the same cells, options and seed, no trial twice, none missing.
    Merge(super::eval_shards::MergeArgs),
    /// Per shard of the runs in a directory: done, running, stopped or missing.
    Status(super::eval_shards::StatusArgs),
}

/// The paper's experiments: `fieldpilot eval --table 2 --trials 1000` is its protocol.
#[derive(Args, Debug)]
pub(super) struct TablesArgs {
    /// Table to run: 2 (also gives 3 and 7), 4, 5, 6, `extras` (beyond the paper's
    /// switches), `beyond` (fieldpilot's method beside controller 1, every scenario and
    /// sensor) or `world` (both in every real-world family, estimate preset and two winds);
    /// repeatable; default 2, 4, 5 and 6 (or, with --worlds, your files).
    #[arg(long = "table")]
    pub(super) tables: Vec<String>,
    /// Fly these world files (a file, a directory, or a pattern with `*` in the file name,
    /// e.g. 'DIR/*.toml'; repeatable) with controller 1 and fieldpilot's method (or
    /// --controller): the `files` table. Trial k flies file k mod N; --trials defaults to N.
    #[arg(long = "worlds", value_name = "PATTERN")]
    pub(super) worlds: Vec<String>,
    /// Trials per cell; the paper's protocol is 1000. Default 100 (with --worlds: one per file).
    #[arg(long)]
    pub(super) trials: Option<usize>,
    /// Master seed of the worlds (trial k of every cell flies the same world).
    #[arg(long, default_value_t = 1)]
    pub(super) seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub(super) threads: Option<usize>,
    /// Table 2 only: this environment, as D_MIN,N (repeatable); default the paper's four.
    #[arg(long = "env", value_name = "D_MIN,N")]
    pub(super) envs: Vec<String>,
    /// Tables 2 and 4 only: these controllers (the paper's 1, 2, 3, or `fieldpilot`;
    /// repeatable); default the paper's three.
    #[arg(long = "controller", value_enum)]
    pub(super) controllers: Vec<ControllerArg>,
    /// Write <table>.md, <table>_trials.csv, <table>_trials.jsonl and <table>_scr.svg here;
    /// the JSON lines grow trial by trial while the run goes.
    #[arg(long)]
    pub(super) out: Option<PathBuf>,
    /// Continue an interrupted run: keep the trials already in <out>/<table>_trials.jsonl and
    /// run only the missing ones (same options and seed required: trials of a cell this run does
    /// not have, or flown with other options, make it refuse with the reason).
    #[arg(long, requires = "out")]
    pub(super) resume: bool,
    /// Fly only shard K of N of each table's trials (the trials whose index, cell × trials +
    /// trial, is K − 1 modulo N), into <out>/<table>_trials.shard-K-of-N.jsonl with its
    /// manifest; `fieldpilot eval merge` makes the tables of all N (docs/experiments.md).
    #[arg(long, value_name = "K/N", requires = "out")]
    pub(super) shard: Option<String>,
    /// Fly every APF cell once per value of a bridge parameter (FP_LAMBDA, FP_CLIP, FP_V_BAR,
    /// FP_VORTEX, FP_PLAN, … as `fieldpilot bridge` takes them), e.g. FP_LAMBDA=0.12,0.18,0.24;
    /// repeatable: the grid of all. Each value is in its cells' labels and recorded configs,
    /// and a table by cell is added.
    #[arg(long = "sweep", value_name = "NAME=V1,V2,…")]
    pub(super) sweeps: Vec<String>,
    /// Directory with angular.toml, vertical.toml, horizontal.toml to fly instead of the
    /// shipped policies (e.g. networks trained without the odd symmetry).
    #[arg(long)]
    pub(super) policies: Option<PathBuf>,
    /// What the APF controllers sense in Tables 2-6: the paper's ideal closest points, or the
    /// 72 × 5° scan clustered into obstacles (`extras` and `beyond` choose their own).
    #[arg(long, value_enum, default_value_t = EvalSensor::Ideal)]
    pub(super) sensor: EvalSensor,
    /// With `--sensor scan`: the scan's range noise, standard deviation (m).
    #[arg(long, default_value_t = 0.0, value_name = "M")]
    pub(super) scan_noise: f64,
    /// The estimate and wind of every cell (the `world` table sets its own; with --worlds, a
    /// file's [environment] when these are not given).
    #[command(flatten)]
    pub(super) realism: RealismArgs,
    #[command(flatten)]
    pub(super) apf: ApfArgs,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum EvalSensor {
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
    #[arg(long, value_enum, default_value_t = ControllerArg::Paper1)]
    controller: ControllerArg,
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
        Some(EvalWhat::Merge(m)) => super::eval_shards::merge(m),
        Some(EvalWhat::Status(m)) => super::eval_shards::status(m),
        None => super::eval_tables::eval_tables(a.tables),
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

pub(crate) fn plot(a: PlotArgs) -> Result<ExitCode> {
    use fieldpilot::eval::experiment::{Cell, Method, SensorChoice, fly};
    use fieldpilot::eval::plot::{Track, top_view};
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
    let method = match a.controller {
        ControllerArg::Astar => Method::AstarSe3(fieldpilot::eval::astar::PlannerParams::default()),
        c => Method::Apf(c.avoider()?.params(&base)),
    };
    let sensor = if a.scan { SensorChoice::Scan { noise_std_m: 0.0 } } else { SensorChoice::Ideal };
    let realism = a.realism.realism(Some(&world))?;
    let cell = Cell { label: a.controller.name().to_string(), scenario, method, sensor, max_steps: 3000, realism };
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
    let plan = if a.apf.fp.fp_plan && a.controller == ControllerArg::Fieldpilot { "+plan" } else { "" };
    let title = format!(
        "{} — controller {}{plan}{}{extra}",
        world.name,
        a.controller.name(),
        if a.scan { ", scan" } else { "" }
    );
    std::fs::write(&a.out, top_view(&title, &world, &tracks))
        .with_context(|| format!("cannot write {}", a.out.display()))?;
    for v in &r.vehicles {
        println!("{}: {} (min clearance {:.3} m, {} sharp turns)", v.name, v.outcome, v.min_clearance_m, v.sharp_turns);
    }
    println!("wrote {}", a.out.display());
    Ok(if r.any_collision() { ExitCode::from(3) } else { ExitCode::SUCCESS })
}
