//! One runner for every table: an experiment is a list of cells (scenario × method ×
//! options), each flown on the same seeded worlds, trial by trial, on all cores.
//!
//! Trial k of a cell flies the world of its scenario with seed
//! `derive_seed(master, "<scenario>/trial/k")` — the same world for every cell that shares
//! the scenario, so controllers are compared on identical forests. Results come back in job
//! order whatever the thread count, so an experiment is bitwise reproducible from its seed.

use crate::control::AvoidParams;
use crate::control::{ApfDrlController, Controller, DrlCascade, Se3Controller};
use crate::eval::astar::{PathFollower, PlannerParams, VoxelGrid, astar};
use crate::math::Vec3;
use crate::rng::derive_seed;
use crate::sensors::{ClusterParams, ScanConfig};
use crate::sim::{Outcome, Realism, Sensing, SimConfig, TrialLimits, TrialResult, TrialSetup, run_trial_with};
use crate::vehicle::Quadrotor;
use crate::world::World;
use crate::world::families::Family;
use crate::world::scenario::{CrossingParams, GenerationError, crossing, single_agent, trap};
use std::fmt::Write as _;

/// A set of world files a user brings (`fieldpilot eval --worlds 'DIR/*.toml'`): trial k flies
/// file k mod N (file names sorted), each repetition with its own noise seeds.
#[derive(Clone, PartialEq)]
pub struct WorldFiles {
    /// What the user asked for (the pattern), for labels.
    pub label: String,
    /// FNV-1a of every file's name and text, in order: a cell's config changes with the files.
    pub digest: u64,
    /// (file name, world), sorted by name.
    pub worlds: std::sync::Arc<Vec<(String, World)>>,
}

impl std::fmt::Debug for WorldFiles {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "WorldFiles({:?}, {} files, {:016x})", self.label, self.worlds.len(), self.digest)
    }
}

impl WorldFiles {
    /// The set `label` of `worlds` ((name, file text, world)), sorted by name.
    pub fn new(label: &str, mut worlds: Vec<(String, String, World)>) -> Self {
        worlds.sort_by(|a, b| a.0.cmp(&b.0));
        let mut text = String::new();
        for (name, body, _) in &worlds {
            text.push_str(name);
            text.push('\0');
            text.push_str(body);
        }
        Self {
            label: label.to_string(),
            digest: derive_seed(0, &text),
            worlds: std::sync::Arc::new(worlds.into_iter().map(|(n, _, w)| (n, w)).collect()),
        }
    }
}

/// The worlds of the paper's experiments, the real world's families, and world files.
#[derive(Debug, Clone, PartialEq)]
pub enum Scenario {
    /// §5.2: three vehicles cross a forest of N cylinders with gaps ≥ d_min.
    Crossing {
        /// Smallest surface gap between cylinders (m).
        d_min_m: f64,
        /// Number of cylinders.
        n: usize,
    },
    /// §5.3.2 / Table 4: three vehicles start inside a triangle of three large cylinders.
    Trap,
    /// §5.3.4 / Table 6: one vehicle through twelve small cylinders.
    Single,
    /// Beyond the paper: a family of the real world's shapes (issue #28).
    Family(Family),
    /// World files a user brought.
    Files(WorldFiles),
}

impl Scenario {
    /// Tag of the world seeds.
    pub fn tag(&self) -> &'static str {
        match self {
            Self::Crossing { .. } => "crossing",
            Self::Trap => "trap",
            Self::Single => "single",
            Self::Family(f) => f.name(),
            Self::Files(_) => "files",
        }
    }

    /// The world of trial `trial`, whose world seed is `seed`.
    ///
    /// # Errors
    /// [`GenerationError`] when the generator cannot place the obstacles.
    pub fn world(&self, trial: usize, seed: u64) -> Result<World, GenerationError> {
        match self {
            Self::Crossing { d_min_m, n } => crossing(&CrossingParams::paper(*d_min_m, *n), seed),
            // The paper gives no gap for the trap; 0.7 m, the densest forest's d_min.
            Self::Trap => trap(0.7, seed),
            Self::Single => single_agent(seed),
            Self::Family(f) => f.world(seed),
            Self::Files(files) => {
                files.worlds.get(trial % files.worlds.len().max(1)).map(|(_, w)| w.clone()).ok_or(GenerationError {
                    what: "world files",
                    count: 0,
                    d_min_m: 0.0,
                    reason: "the set is empty".into(),
                })
            }
        }
    }

    /// Short label.
    pub fn label(&self) -> String {
        match self {
            Self::Crossing { d_min_m, n } => format!("({d_min_m}, {n})"),
            Self::Trap => "trap".into(),
            Self::Single => "single".into(),
            Self::Family(f) => f.label(),
            Self::Files(f) => f.label.clone(),
        }
    }
}

/// How the vehicles are steered.
// One per table cell, copied a handful of times per trial: the APF variant's size (its
// parameters, 248 bytes) costs nothing worth a box and the `Copy` it would take away.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// APF + DRL (the paper's controllers 1–3 and the beyond-the-paper switches).
    Apf(AvoidParams),
    /// A* on voxels of the known map + SE(3) tracking (Table 6's baseline).
    AstarSe3(PlannerParams),
}

/// What the APF controllers sense.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SensorChoice {
    /// The paper's ideal closest points.
    Ideal,
    /// The 72 × 5° scan, cm-truncated, with this range noise (m, 1σ), clustered.
    Scan {
        /// Range noise (m).
        noise_std_m: f64,
    },
}

/// One column/row of a table.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// Label in the tables.
    pub label: String,
    /// World.
    pub scenario: Scenario,
    /// Controller.
    pub method: Method,
    /// Sensor model.
    pub sensor: SensorChoice,
    /// Control steps before a trial is cut off (the paper: 3000; 5000 for d_c ≤ 0.4).
    pub max_steps: u64,
    /// The estimate the controllers see and the wind ([`Realism::OFF`] in the paper's tables);
    /// its noise and gusts are drawn from the trial's world seed.
    pub realism: Realism,
}

/// An experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct Experiment {
    /// Cells.
    pub cells: Vec<Cell>,
    /// Trials per cell.
    pub trials: usize,
    /// Master seed.
    pub seed: u64,
    /// Worker threads.
    pub threads: usize,
}

/// One vehicle of one trial.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleRecord {
    /// Outcome.
    pub outcome: Outcome,
    /// Smallest clearance to any cylinder or vehicle (m).
    pub min_clearance_m: f64,
    /// Sharp turns (|κ| > 1000) until reaching (or the end).
    pub sharp_turns: usize,
    /// Mean |κ| over the same stretch (1/m).
    pub mean_abs_curvature: f64,
    /// Distance to the target at the end (m).
    pub final_error_m: f64,
    /// Closest the vehicle came to its target (m).
    pub min_target_distance_m: f64,
    /// Farthest the vehicle was from its target (m).
    pub max_target_distance_m: f64,
    /// Horizontal distance from the origin at the end (m).
    pub final_origin_distance_m: f64,
    /// Speed over the last control step (m/s): a timed-out vehicle at ~0 is stalled in an
    /// APF equilibrium, not still on its way.
    pub final_speed_mps: f64,
}

/// One trial.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialRecord {
    /// Cell index.
    pub cell: usize,
    /// Trial number.
    pub trial: usize,
    /// Seed of its world.
    pub world_seed: u64,
    /// Per vehicle; empty when the world could not be generated or the trial failed.
    pub vehicles: Vec<VehicleRecord>,
    /// Set when the trial panicked (the message): reported, never dropped silently.
    pub error: Option<String>,
}

/// The controllers of a cell for `world`; `None` if A* finds no path for some vehicle.
pub fn controllers(
    model: &Quadrotor,
    cascade: &DrlCascade,
    method: &Method,
    world: &World,
) -> Option<Vec<Box<dyn Controller>>> {
    world
        .vehicles
        .iter()
        .map(|v| -> Option<Box<dyn Controller>> {
            match method {
                Method::Apf(params) => match ApfDrlController::try_new(cascade.clone(), *params) {
                    Ok(c) => Some(Box::new(c)),
                    Err(err) => panic!("APF parameters are validated before a run: {err}"),
                },
                Method::AstarSe3(p) => {
                    let grid = VoxelGrid::from_world(world, model.params().body.collision_radius_m, p);
                    let path = astar(&grid, &Vec3::from(v.start_m), &Vec3::from(v.target_m))?;
                    Some(Box::new(PathFollower::new(Se3Controller::new(model.clone()), path, p.speed_mps)))
                }
            }
        })
        .collect()
}

/// The sensing of a cell for a trial whose world seed is `world_seed`.
pub fn sensing(sensor: &SensorChoice, method: &Method, world_seed: u64) -> Sensing {
    match (sensor, method) {
        (SensorChoice::Scan { noise_std_m }, Method::Apf(a)) => Sensing::Scan {
            config: ScanConfig {
                max_distance_m: a.apf.sensing_range_m,
                noise_std_m: *noise_std_m,
                ..ScanConfig::default()
            },
            cluster: ClusterParams::default(),
            seed: derive_seed(world_seed, "scan"),
        },
        _ => Sensing::Ideal,
    }
}

/// Flies one trial of `cell` (for `fieldpilot plot` and the runner).
pub fn fly(
    model: &Quadrotor,
    cascade: &DrlCascade,
    cell: &Cell,
    world: &World,
    world_seed: u64,
) -> Option<TrialResult> {
    let mut ctrls = controllers(model, cascade, &cell.method, world)?;
    let limits = TrialLimits { max_steps: cell.max_steps, ..TrialLimits::default() };
    // A world file's own conditions apply when the cell sets none (`eval --worlds`); read and
    // checked when the files were loaded.
    let realism = match (&world.environment, cell.realism.is_off()) {
        (Some(env), true) => Realism::of_environment(env).unwrap_or(cell.realism),
        _ => cell.realism,
    };
    let setup = TrialSetup {
        sensing: sensing(&cell.sensor, &cell.method, world_seed),
        realism,
        realism_seed: derive_seed(world_seed, "realism"),
        ..TrialSetup::new(SimConfig::default(), limits)
    };
    Some(run_trial_with(world, model, &mut ctrls, &setup))
}

/// Condenses a trial result to records.
/// `dt` is the control period the path was sampled at.
pub fn records_of(world: &World, r: &TrialResult, dt: f64) -> Vec<VehicleRecord> {
    r.vehicles
        .iter()
        .zip(&world.vehicles)
        .map(|(v, spec)| {
            let target = Vec3::from(spec.target_m);
            let dist = v.path_m.iter().map(|p| (p - target).norm());
            VehicleRecord {
                outcome: v.outcome,
                min_clearance_m: v.min_clearance_m,
                sharp_turns: v.sharp_turns,
                mean_abs_curvature: v.mean_abs_curvature,
                final_error_m: v.final_error_m,
                min_target_distance_m: dist.clone().fold(f64::INFINITY, f64::min),
                max_target_distance_m: dist.fold(0.0, f64::max),
                final_origin_distance_m: v.path_m.last().map_or(f64::NAN, |p| p.xy().norm()),
                final_speed_mps: match v.path_m.as_slice() {
                    [.., a, b] => (b - a).norm() / dt,
                    _ => 0.0,
                },
            }
        })
        .collect()
}

/// Runs every (cell, trial) on `threads` workers; `progress(done, total)` after each trial.
pub fn run(
    model: &Quadrotor,
    cascade: &DrlCascade,
    e: &Experiment,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Vec<TrialRecord> {
    run_resumable(model, cascade, e, Vec::new(), &|_| {}, progress)
}

/// [`run`] that skips the trials already in `done` (a resumed run), hands every new record
/// to `on_record` as soon as it exists (for incremental files), and records a trial that
/// panics as a failed trial instead of losing it. The result holds `done` and the new
/// records, in job order.
pub fn run_resumable(
    model: &Quadrotor,
    cascade: &DrlCascade,
    e: &Experiment,
    done_records: Vec<TrialRecord>,
    on_record: &(dyn Fn(&TrialRecord) + Sync),
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Vec<TrialRecord> {
    let all = (0..e.cells.len()).flat_map(|c| (0..e.trials).map(move |t| (c, t))).collect();
    run_jobs(model, cascade, e, all, done_records, on_record, progress)
}

/// [`run_resumable`] of the (cell, trial) `jobs` only (a shard's: [`super::shard::run_shard`]).
pub fn run_jobs(
    model: &Quadrotor,
    cascade: &DrlCascade,
    e: &Experiment,
    jobs: Vec<(usize, usize)>,
    done_records: Vec<TrialRecord>,
    on_record: &(dyn Fn(&TrialRecord) + Sync),
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Vec<TrialRecord> {
    let have: std::collections::BTreeSet<(usize, usize)> = done_records.iter().map(|r| (r.cell, r.trial)).collect();
    let jobs: Vec<(usize, usize)> = jobs.into_iter().filter(|j| !have.contains(j)).collect();
    let total = jobs.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let threads = e.threads.max(1);
    let run_job = |&(cell, trial): &(usize, usize)| -> TrialRecord {
        let c = &e.cells[cell];
        let world_seed = trial_world_seed(e.seed, &c.scenario, trial);
        let flown =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match c.scenario.world(trial, world_seed) {
                Ok(world) => match fly(model, cascade, c, &world, world_seed) {
                    Some(r) => records_of(&world, &r, SimConfig::default().control_dt()),
                    // No A* path: every vehicle counts as a failure that never moved.
                    None => no_path_records(&world),
                },
                Err(_) => Vec::new(),
            }));
        let (vehicles, error) = match flown {
            Ok(v) => (v, None),
            Err(p) => {
                let msg = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| (*s).to_string()))
                    .unwrap_or_else(|| "panic".into());
                (Vec::new(), Some(msg))
            }
        };
        let rec = TrialRecord { cell, trial, world_seed, vehicles, error };
        on_record(&rec);
        let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        progress(k, total);
        rec
    };
    let new: Vec<TrialRecord> = std::thread::scope(|sc| {
        let handles: Vec<_> = (0..threads)
            .map(|w| {
                let (jobs, run_job) = (&jobs, &run_job);
                sc.spawn(move || jobs.iter().skip(w).step_by(threads).map(run_job).collect::<Vec<_>>())
            })
            .collect();
        handles.into_iter().flat_map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p))).collect()
    });
    let mut out: Vec<TrialRecord> = done_records.into_iter().chain(new).collect();
    out.sort_by_key(|r| (r.cell, r.trial));
    out
}

fn parse_hit(s: &str) -> Option<crate::world::Hit> {
    use crate::world::Hit;
    let mut w = s.split_whitespace();
    match (w.next()?, w.next()) {
        ("floor", None) => Some(Hit::Floor),
        ("ceiling", None) => Some(Hit::Ceiling),
        ("cylinder", Some(k)) => k.parse().ok().map(Hit::Cylinder),
        ("box", Some(k)) => k.parse().ok().map(Hit::Box),
        ("prism", Some(k)) => k.parse().ok().map(Hit::Prism),
        ("vehicle", Some(k)) => k.parse().ok().map(Hit::Vehicle),
        _ => None,
    }
}

/// What [`read_jsonl`] found in a file.
#[derive(Debug, Clone, Default)]
pub struct JsonlRead {
    /// The records this experiment resumes.
    pub records: Vec<TrialRecord>,
    /// Lines that do not parse, repeat a trial or lie beyond the trial count (an interrupted
    /// write leaves at most one partial last line).
    pub unreadable: usize,
    /// Lines this experiment would not resume, each reason once: a cell it has no cell for,
    /// one whose recorded `config` ([`cell_config`]) differs (other options), or another
    /// master seed. Lines without a `config` (files from before it) match by label.
    pub foreign: Vec<String>,
}

/// Reads the records of a JSON-lines file written by [`to_jsonl_line`] for experiment `e`
/// (cells matched by label, then by config and world seed).
pub fn read_jsonl(e: &Experiment, text: &str) -> JsonlRead {
    let configs: Vec<String> = e.cells.iter().map(cell_config).collect();
    let mut out = JsonlRead::default();
    let mut seen = std::collections::BTreeSet::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
            out.unreadable += 1;
            continue;
        };
        let label = v.get("cell").and_then(serde_json::Value::as_str).unwrap_or_default();
        let cell = e.cells.iter().position(|c| c.label == label);
        let why = match cell {
            None => Some(format!("cell \"{label}\" is not in this run")),
            Some(c) if v.get("config").and_then(serde_json::Value::as_str).is_some_and(|k| k != configs[c]) => {
                Some(format!("cell \"{label}\" was flown with other options"))
            }
            Some(c) if !seed_matches(e, &e.cells[c], &v) => {
                Some(format!("cell \"{label}\" was flown with another --seed"))
            }
            Some(_) => None,
        };
        if let Some(why) = why {
            if !out.foreign.contains(&why) {
                out.foreign.push(why);
            }
            continue;
        }
        let parsed = (|| -> Option<TrialRecord> {
            let cell = cell?;
            let trial = usize::try_from(v.get("trial")?.as_u64()?).ok()?;
            let world_seed = v.get("world_seed")?.as_u64()?;
            let error = v.get("error").and_then(|x| x.as_str()).map(str::to_string);
            let num = |x: &serde_json::Value, k: &str| x.get(k).and_then(serde_json::Value::as_f64).unwrap_or(f64::NAN);
            let mut vehicles = Vec::new();
            for x in v.get("vehicles")?.as_array()? {
                let kind = x.get("outcome")?.as_str()?;
                let t = num(x, "time_s");
                let outcome = match kind {
                    "reached" => Outcome::Reached { time_s: t },
                    "timed_out" => Outcome::TimedOut,
                    "diverged" => Outcome::Diverged { time_s: t },
                    k => Outcome::Collided { hit: parse_hit(k.strip_prefix("collided:")?)?, time_s: t },
                };
                vehicles.push(VehicleRecord {
                    outcome,
                    min_clearance_m: num(x, "min_clearance_m"),
                    sharp_turns: usize::try_from(x.get("sharp_turns")?.as_u64()?).ok()?,
                    mean_abs_curvature: num(x, "mean_abs_curvature"),
                    final_error_m: num(x, "final_error_m"),
                    min_target_distance_m: num(x, "min_target_distance_m"),
                    max_target_distance_m: num(x, "max_target_distance_m"),
                    final_origin_distance_m: num(x, "final_origin_distance_m"),
                    final_speed_mps: num(x, "final_speed_mps"),
                });
            }
            Some(TrialRecord { cell, trial, world_seed, vehicles, error })
        })();
        match parsed {
            Some(r) if trial_in_range(e, &r) && seen.insert((r.cell, r.trial)) => out.records.push(r),
            _ => out.unreadable += 1,
        }
    }
    out
}

/// What a cell's trials depend on besides the seed, as 16 hex digits: its scenario, method (every
/// APF and fieldpilot parameter), sensor and step limit. Written into every JSON line, so that
/// `--resume` never mixes trials flown with other options under the same label.
pub fn cell_config(c: &Cell) -> String {
    let mut text = format!("{:?}|{:?}|{:?}|{}", c.scenario, c.method, c.sensor, c.max_steps);
    // The paper's cells keep the configs they had before realism existed (their files resume).
    if !c.realism.is_off() {
        text.push_str(&format!("|{:?}", c.realism));
    }
    format!("{:016x}", derive_seed(0, &text))
}

/// The world seed the line records is the one this experiment's master seed gives its trial.
fn seed_matches(e: &Experiment, c: &Cell, v: &serde_json::Value) -> bool {
    let (Some(trial), Some(seed)) =
        (v.get("trial").and_then(serde_json::Value::as_u64), v.get("world_seed").and_then(serde_json::Value::as_u64))
    else {
        return true;
    };
    usize::try_from(trial).is_ok_and(|t| seed == trial_world_seed(e.seed, &c.scenario, t))
}

/// The world of trial `trial` of `scenario` under master seed `master`: the same for every cell
/// that shares the scenario (module doc).
pub fn trial_world_seed(master: u64, scenario: &Scenario, trial: usize) -> u64 {
    derive_seed(master, &format!("{}/trial/{trial}", scenario.tag()))
}

fn trial_in_range(e: &Experiment, r: &TrialRecord) -> bool {
    r.trial < e.trials
}

fn no_path_records(world: &World) -> Vec<VehicleRecord> {
    world
        .vehicles
        .iter()
        .map(|v| {
            let d = (Vec3::from(v.start_m) - Vec3::from(v.target_m)).norm();
            VehicleRecord {
                outcome: Outcome::TimedOut,
                min_clearance_m: f64::NAN,
                sharp_turns: 0,
                mean_abs_curvature: 0.0,
                final_error_m: d,
                min_target_distance_m: d,
                max_target_distance_m: d,
                final_origin_distance_m: Vec3::from(v.start_m).xy().norm(),
                final_speed_mps: 0.0,
            }
        })
        .collect()
}

/// Aggregates of one cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Trials whose world was generated.
    pub trials: usize,
    /// Vehicles flown.
    pub vehicles: usize,
    /// Vehicles that reached.
    pub reached: usize,
    /// Trials in which every vehicle reached.
    pub all_reached_trials: usize,
    /// Mean reaching time of successful vehicles (s).
    pub art_s: f64,
    /// Mean sharp turns of successful vehicles.
    pub sharp_turns: f64,
    /// Mean of mean |κ| over successful vehicles (1/m).
    pub mean_abs_curvature: f64,
    /// Vehicles that collided.
    pub collided: usize,
    /// Vehicles that timed out.
    pub timed_out: usize,
    /// Of those, vehicles that ended stalled (final speed < 0.05 m/s) more than 0.3 m from
    /// their targets: caught in an APF equilibrium (a local minimum).
    pub stalled: usize,
    /// GNRON (Table 7): vehicles that failed the 0.1 m criterion but entered 0.3 m.
    pub gnron: usize,
    /// Trials with a vehicle ever more than 10 m from its target (Table 4's overshoot).
    pub overshoot_trials: usize,
    /// Trials with a vehicle ending within 4 m of the origin (Table 4's trapped).
    pub trapped_trials: usize,
    /// Smallest clearance of any vehicle (m).
    pub min_clearance_m: f64,
    /// Trials that panicked (counted here, their vehicles in no other column).
    pub failed_trials: usize,
}

impl Summary {
    /// Per-vehicle success rate.
    pub fn scr(&self) -> f64 {
        self.reached as f64 / self.vehicles.max(1) as f64
    }
}

/// Summary of cell `cell`.
pub fn summarize(records: &[TrialRecord], cell: usize) -> Summary {
    let recs: Vec<&TrialRecord> = records.iter().filter(|r| r.cell == cell && !r.vehicles.is_empty()).collect();
    let veh: Vec<&VehicleRecord> = recs.iter().flat_map(|r| r.vehicles.iter()).collect();
    let ok: Vec<&&VehicleRecord> = veh.iter().filter(|v| v.outcome.is_success()).collect();
    let mean = |f: &dyn Fn(&VehicleRecord) -> f64| {
        if ok.is_empty() { f64::NAN } else { ok.iter().map(|v| f(v)).sum::<f64>() / ok.len() as f64 }
    };
    Summary {
        trials: recs.len(),
        vehicles: veh.len(),
        reached: ok.len(),
        all_reached_trials: recs.iter().filter(|r| r.vehicles.iter().all(|v| v.outcome.is_success())).count(),
        art_s: mean(&|v| if let Outcome::Reached { time_s } = v.outcome { time_s } else { f64::NAN }),
        sharp_turns: mean(&|v| v.sharp_turns as f64),
        mean_abs_curvature: mean(&|v| v.mean_abs_curvature),
        collided: veh.iter().filter(|v| matches!(v.outcome, Outcome::Collided { .. })).count(),
        timed_out: veh.iter().filter(|v| matches!(v.outcome, Outcome::TimedOut)).count(),
        stalled: veh
            .iter()
            .filter(|v| matches!(v.outcome, Outcome::TimedOut) && v.final_speed_mps < 0.05 && v.final_error_m > 0.3)
            .count(),
        gnron: veh.iter().filter(|v| !v.outcome.is_success() && v.min_target_distance_m <= 0.3).count(),
        overshoot_trials: recs.iter().filter(|r| r.vehicles.iter().any(|v| v.max_target_distance_m > 10.0)).count(),
        trapped_trials: recs.iter().filter(|r| r.vehicles.iter().any(|v| v.final_origin_distance_m < 4.0)).count(),
        min_clearance_m: veh.iter().map(|v| v.min_clearance_m).fold(f64::INFINITY, f64::min),
        failed_trials: records.iter().filter(|r| r.cell == cell && r.error.is_some()).count(),
    }
}

fn outcome_fields(o: &Outcome) -> (String, f64) {
    match o {
        Outcome::Reached { time_s } => ("reached".into(), *time_s),
        Outcome::Collided { hit, time_s } => (format!("collided:{hit}"), *time_s),
        Outcome::TimedOut => ("timed_out".into(), f64::NAN),
        Outcome::Diverged { time_s } => ("diverged".into(), *time_s),
    }
}

/// Every vehicle of every trial as CSV.
pub fn to_csv(e: &Experiment, records: &[TrialRecord]) -> String {
    let mut s = String::from(
        "cell,scenario,trial,world_seed,vehicle,outcome,time_s,min_clearance_m,sharp_turns,mean_abs_curvature,final_error_m,min_target_distance_m,max_target_distance_m,final_origin_distance_m,final_speed_mps\n",
    );
    for r in records {
        let c = &e.cells[r.cell];
        for (i, v) in r.vehicles.iter().enumerate() {
            let (kind, t) = outcome_fields(&v.outcome);
            let _ = writeln!(
                s,
                "\"{}\",\"{}\",{},{},{i},{kind},{t},{},{},{},{},{},{},{},{}",
                c.label,
                c.scenario.label(),
                r.trial,
                r.world_seed,
                v.min_clearance_m,
                v.sharp_turns,
                v.mean_abs_curvature,
                v.final_error_m,
                v.min_target_distance_m,
                v.max_target_distance_m,
                v.final_origin_distance_m,
                v.final_speed_mps
            );
        }
    }
    s
}

fn json_num(x: f64) -> String {
    if x.is_finite() { format!("{x}") } else { "null".into() }
}

/// One trial as a JSON line (non-finite numbers are `null`; a failed trial carries `error`).
pub fn to_jsonl_line(e: &Experiment, r: &TrialRecord) -> String {
    let c = &e.cells[r.cell];
    let vs: Vec<String> = r
        .vehicles
        .iter()
        .map(|v| {
            let (kind, t) = outcome_fields(&v.outcome);
            format!(
                "{{\"outcome\":\"{kind}\",\"time_s\":{},\"min_clearance_m\":{},\"sharp_turns\":{},\"mean_abs_curvature\":{},\"final_error_m\":{},\"min_target_distance_m\":{},\"max_target_distance_m\":{},\"final_origin_distance_m\":{},\"final_speed_mps\":{}}}",
                json_num(t),
                json_num(v.min_clearance_m),
                v.sharp_turns,
                json_num(v.mean_abs_curvature),
                json_num(v.final_error_m),
                json_num(v.min_target_distance_m),
                json_num(v.max_target_distance_m),
                json_num(v.final_origin_distance_m),
                json_num(v.final_speed_mps)
            )
        })
        .collect();
    let err =
        r.error.as_ref().map_or(String::new(), |m| format!(",\"error\":{}", serde_json::Value::String(m.clone())));
    // Which estimate and wind (only when not the paper's), and which file.
    let realism = if c.realism.is_off() {
        String::new()
    } else {
        format!(",\"realism\":{}", serde_json::Value::String(c.realism.describe()))
    };
    let file = match &c.scenario {
        Scenario::Files(f) => f
            .worlds
            .get(r.trial % f.worlds.len().max(1))
            .map_or(String::new(), |(n, _)| format!(",\"world\":{}", serde_json::Value::String(n.clone()))),
        _ => String::new(),
    };
    format!(
        "{{\"cell\":{},\"config\":\"{}\",\"scenario\":\"{}\",\"trial\":{},\"world_seed\":{}{file}{realism},\"vehicles\":[{}]{err}}}",
        serde_json::Value::String(c.label.clone()),
        cell_config(c),
        c.scenario.label(),
        r.trial,
        r.world_seed,
        vs.join(",")
    )
}

/// Every trial as JSON lines.
pub fn to_jsonl(e: &Experiment, records: &[TrialRecord]) -> String {
    records.iter().map(|r| to_jsonl_line(e, r) + "\n").collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::tables::{Table, cells};

    #[test]
    fn records_round_trip_through_json_lines_and_a_resumed_run_redoes_nothing() {
        let model = Quadrotor::new(crate::vehicle::VehicleParams::cf2x());
        let cascade = DrlCascade::shipped(model.clone());
        let c = cells(Table::Crossing, &AvoidParams::default(), &[(0.9, 9)], &[]);
        let e = Experiment { cells: c, trials: 2, seed: 3, threads: 2 };
        let all = run(&model, &cascade, &e, &|_, _| {});
        let text = to_jsonl(&e, &all);
        let JsonlRead { records: back, unreadable: bad, .. } = read_jsonl(&e, &text);
        assert_eq!(bad, 0);
        for (a, b) in all.iter().zip(&back) {
            assert_eq!((a.cell, a.trial, a.world_seed), (b.cell, b.trial, b.world_seed));
            assert_eq!(a.vehicles.len(), b.vehicles.len());
            for (x, y) in a.vehicles.iter().zip(&b.vehicles) {
                assert_eq!(format!("{:?}", x.outcome), format!("{:?}", y.outcome));
                assert_eq!(x.sharp_turns, y.sharp_turns);
            }
        }
        // Interrupted after 4 of 6 trials, with a torn last line: resuming runs only the rest.
        let mut partial: String = text.lines().take(4).map(|l| format!("{l}\n")).collect();
        partial.push_str("{\"cell\":\"(0.9, 9) c");
        let JsonlRead { records: done, unreadable: bad, .. } = read_jsonl(&e, &partial);
        assert_eq!((done.len(), bad), (4, 1));
        let new = std::sync::Mutex::new(Vec::new());
        let resumed =
            run_resumable(&model, &cascade, &e, done, &|r| new.lock().unwrap().push((r.cell, r.trial)), &|_, _| {});
        assert_eq!(new.lock().unwrap().len(), 2, "only the missing trials ran");
        assert_eq!(to_jsonl(&e, &resumed), text, "the same records as an uninterrupted run");
        assert!(read_jsonl(&e, &text).foreign.is_empty());
    }

    #[test]
    fn trials_flown_with_other_options_or_other_cells_are_never_resumed_into_a_run() {
        let apf = AvoidParams::default();
        let e = Experiment { cells: cells(Table::Crossing, &apf, &[(0.9, 9)], &[]), trials: 2, seed: 3, threads: 1 };
        let seed0 = trial_world_seed(3, &e.cells[0].scenario, 0);
        let rec = |cell| TrialRecord { cell, trial: 0, world_seed: seed0, vehicles: Vec::new(), error: None };
        let line = to_jsonl_line(&e, &rec(0));
        // The same cell with the scan (the label is the same: `--sensor` is per run).
        let mut scan = e.clone();
        scan.cells[0].sensor = SensorChoice::Scan { noise_std_m: 0.0 };
        assert_eq!(scan.cells[0].label, e.cells[0].label);
        assert_ne!(cell_config(&scan.cells[0]), cell_config(&e.cells[0]));
        let r = read_jsonl(&scan, &line);
        assert_eq!((r.foreign.len(), r.records.len(), r.unreadable), (1, 0, 0), "{r:?}");
        // Another APF parameter, another cell; a file from before `config` matches by label.
        let mut other = e.clone();
        other.cells[0].method =
            Method::Apf(AvoidParams::paper(crate::control::apf::ApfParams { lambda: 0.2, ..apf.apf }));
        assert!(read_jsonl(&other, &line).foreign[0].contains("other options"));
        let missing = Experiment { cells: e.cells[1..].to_vec(), ..e.clone() };
        assert!(read_jsonl(&missing, &line).foreign[0].contains("not in this run"));
        let reseeded = Experiment { seed: 4, ..e.clone() };
        assert!(read_jsonl(&reseeded, &line).foreign[0].contains("another --seed"));
        let old = line.replacen(&format!(",\"config\":\"{}\"", cell_config(&e.cells[0])), "", 1);
        assert!(!old.contains("config"));
        assert!(read_jsonl(&e, &old).foreign.is_empty());
        assert_eq!(read_jsonl(&e, &old).records.len(), 1);
    }
}
