//! The paper's Tables 2–7 and the beyond-the-paper comparison, as experiments
//! ([`super::experiment`]) plus Markdown beside the paper's numbers.
//!
//! Scoring follows §5.2: success = within 0.1 m of the target, no collision, within 3000
//! steps of 0.02 s. The paper does not say whether SCR counts vehicles or trials: SCR here
//! is per vehicle, and the share of trials in which every vehicle succeeded is shown too.
//! ART, sharp turns and |κ| are means over successful vehicles.

use super::experiment::{
    Cell, Experiment, Method, Scenario, SensorChoice, Summary, TrialRecord, WorldFiles, summarize,
};
use crate::control::AvoidParams;
use crate::control::apf::{ApfParams, ApfVariant, TargetVelocityMethod};
use crate::control::choice::{Avoider, variant_number};
use crate::estimate::{EstimateParams, EstimatePreset};
use crate::eval::astar::PlannerParams;
use crate::sim::Realism;
use crate::wind::WindParams;
use crate::world::families::Family;
use std::fmt::Write as _;

/// The paper's four forests (d_min, N).
pub const PAPER_ENVIRONMENTS: [(f64, usize); 4] = [(0.7, 15), (0.7, 12), (0.9, 12), (0.9, 9)];

/// Table 2 (SCR, ART s) and Table 3 (sharp turns) per environment, controllers 1, 2, 3.
pub const PAPER_TABLE2: [[(f64, f64, f64); 3]; 4] = [
    [(0.950, 29.545, 79.427), (0.886, 27.433, 73.855), (0.364, 32.236, 122.403)],
    [(0.968, 27.194, 54.788), (0.945, 25.223, 51.731), (0.675, 29.012, 90.938)],
    [(0.986, 26.000, 41.925), (0.953, 24.181, 33.658), (0.950, 27.836, 75.417)],
    [(0.989, 24.529, 30.434), (0.975, 22.801, 25.136), (0.968, 25.984, 53.372)],
];

/// Table 4: (overshooting cases, trapped cases) of 1000 trials, controllers 1, 2, 3.
pub const PAPER_TABLE4: [(usize, usize); 3] = [(23, 24), (145, 199), (481, 641)];

/// Table 5: (d_c, SCR, ART s) for controller 1 in (0.7, 12); d_c ≤ 0.4 ran 5000 steps.
pub const PAPER_TABLE5: [(f64, f64, f64); 8] = [
    (0.3, 0.517, 43.437),
    (0.4, 0.930, 34.983),
    (0.5, 0.968, 27.194),
    (0.6, 0.941, 22.340),
    (0.7, 0.851, 19.606),
    (0.8, 0.714, 18.705),
    (0.9, 0.585, 19.146),
    (1.0, 0.568, 17.710),
];

/// Table 6: (method, SCR, ART s, mean |κ|, sharp turns).
pub const PAPER_TABLE6: [(&str, f64, f64, f64, f64); 4] = [
    ("APF + TD3", 0.983, 15.312, 7.121, 0.651),
    ("A* + SE(3)", 0.969, 19.458, 4.794, 0.480),
    ("DQN + PPO", 0.885, 36.694, 6.610, 0.431),
    ("Controller 3", 0.761, 18.249, 11.426, 1.112),
];

/// Table 7: GNRON cases per environment (columns as [`PAPER_ENVIRONMENTS`]), controllers 1–3.
pub const PAPER_TABLE7: [[usize; 4]; 3] = [[19, 12, 10, 8], [20, 10, 11, 3], [6, 4, 4, 1]];

/// The tables `fieldpilot eval` can run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Table {
    /// Tables 2, 3 and 7 (one run of the crossing protocol gives all three).
    Crossing,
    /// Table 4: the triangular trap.
    Trap,
    /// Table 5: the d_c sweep.
    ClipSweep,
    /// Table 6: single agent, APF + TD3 vs A* + SE(3) vs controller 3.
    Single,
    /// Beyond the paper: GNRON damping, Hessian, vortex, realistic sensor.
    Extras,
    /// fieldpilot's method beside the paper's controller 1 in every scenario and sensor
    /// (issue #15).
    Beyond,
    /// The real world (issue #28): controller 1 and fieldpilot's method in every family of
    /// [`crate::world::families`], under every estimate preset, in still air and in 2 m/s of
    /// gusting wind.
    World,
    /// World files a user brought (`eval --worlds`): one row per controller.
    Files,
}

impl Table {
    /// From the paper's table number (2, 3, 7 → the crossing run) or "extras".
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "2" | "3" | "7" => Some(Self::Crossing),
            "4" => Some(Self::Trap),
            "5" => Some(Self::ClipSweep),
            "6" => Some(Self::Single),
            "extras" => Some(Self::Extras),
            "beyond" => Some(Self::Beyond),
            "world" => Some(Self::World),
            "files" => Some(Self::Files),
            _ => None,
        }
    }

    /// File stem of the outputs.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Crossing => "table2",
            Self::Trap => "table4",
            Self::ClipSweep => "table5",
            Self::Single => "table6",
            Self::Extras => "extras",
            Self::Beyond => "beyond",
            Self::World => "world",
            Self::Files => "files",
        }
    }
}

/// The name of a cell's controller in the tables, and the paper's controller its row is
/// compared with (fieldpilot's method: controller 1, which it builds on).
fn controller_of(a: &AvoidParams) -> (String, usize) {
    match a.shaping {
        Some(_) if a.plan.is_some() => ("fieldpilot+plan".into(), 1),
        Some(_) => ("fieldpilot".into(), 1),
        None => (variant_number(a.apf.variant).to_string(), variant_number(a.apf.variant)),
    }
}

const VARIANTS: [ApfVariant; 3] = [ApfVariant::Full, ApfVariant::NoRadialCancellation, ApfVariant::NoVelocity];

fn apf_cell(label: String, scenario: Scenario, a: AvoidParams) -> Cell {
    Cell {
        label,
        scenario,
        method: Method::Apf(a),
        sensor: SensorChoice::Ideal,
        max_steps: 3000,
        realism: Realism::OFF,
    }
}

/// The cells of a table. `base` carries λ, d, d_c, v̄, ṽ and options; `envs` and
/// `variants` restrict the crossing table (empty = the paper's).
pub fn cells(table: Table, base: &AvoidParams, envs: &[(f64, usize)], controllers: &[Avoider]) -> Vec<Cell> {
    let envs = if envs.is_empty() { PAPER_ENVIRONMENTS.to_vec() } else { envs.to_vec() };
    let variants: Vec<Avoider> = if controllers.is_empty() {
        VARIANTS.iter().map(|&v| Avoider::Paper(v)).collect()
    } else {
        controllers.to_vec()
    };
    match table {
        Table::Crossing => crossing_cells(base, &envs, &variants),
        Table::Trap => {
            variants.iter().map(|&c| apf_cell(format!("trap {}", c.label()), Scenario::Trap, c.params(base))).collect()
        }
        Table::ClipSweep => clip_sweep_cells(base),
        Table::Single => single_cells(base),
        Table::Beyond => beyond_cells(base, &envs),
        Table::World => world_cells(base),
        // Made by `files_cells`, which has the files.
        Table::Files => Vec::new(),
        Table::Extras => extras_cells(base),
    }
}

/// A paper variant of the APF with `base`'s gains.
fn paper_variant(base: &AvoidParams, v: ApfVariant) -> AvoidParams {
    AvoidParams::paper(ApfParams { variant: v, ..base.apf })
}

/// Table 2: every environment × controller.
fn crossing_cells(base: &AvoidParams, envs: &[(f64, usize)], variants: &[Avoider]) -> Vec<Cell> {
    envs.iter()
        .flat_map(|&(d_min_m, n)| {
            variants.iter().map(move |&c| {
                apf_cell(format!("({d_min_m}, {n}) {}", c.label()), Scenario::Crossing { d_min_m, n }, c.params(base))
            })
        })
        .collect()
}

/// Table 5: the clip distance d_c swept in the (0.7, 12) environment.
fn clip_sweep_cells(base: &AvoidParams) -> Vec<Cell> {
    PAPER_TABLE5
        .iter()
        .map(|&(clip_m, _, _)| Cell {
            max_steps: if clip_m <= 0.4 { 5000 } else { 3000 },
            ..apf_cell(
                format!("d_c {clip_m}"),
                Scenario::Crossing { d_min_m: 0.7, n: 12 },
                AvoidParams::paper(ApfParams { clip_m, ..paper_variant(base, ApfVariant::Full).apf }),
            )
        })
        .collect()
}

/// Table 6: the single-agent world with APF + TD3, fieldpilot, A* + SE(3) and controller 3.
fn single_cells(base: &AvoidParams) -> Vec<Cell> {
    vec![
        apf_cell("APF + TD3".into(), Scenario::Single, paper_variant(base, ApfVariant::Full)),
        apf_cell("fieldpilot".into(), Scenario::Single, Avoider::Fieldpilot.params(base)),
        Cell {
            label: "A* + SE(3)".into(),
            scenario: Scenario::Single,
            method: Method::AstarSe3(PlannerParams::default()),
            sensor: SensorChoice::Ideal,
            max_steps: 3000,
            realism: Realism::OFF,
        },
        apf_cell("Controller 3".into(), Scenario::Single, paper_variant(base, ApfVariant::NoVelocity)),
    ]
}

/// `beyond`: controller 1 beside fieldpilot's method in every scenario, with each sensor.
fn beyond_cells(base: &AvoidParams, envs: &[(f64, usize)]) -> Vec<Cell> {
    let scenarios =
        envs.iter().map(|&(d_min_m, n)| Scenario::Crossing { d_min_m, n }).chain([Scenario::Trap, Scenario::Single]);
    let sensors =
        [SensorChoice::Ideal, SensorChoice::Scan { noise_std_m: 0.0 }, SensorChoice::Scan { noise_std_m: 0.02 }];
    let mut out = Vec::new();
    for scenario in scenarios {
        for sensor in sensors {
            for c in [Avoider::Paper(ApfVariant::Full), Avoider::Fieldpilot] {
                out.push(Cell {
                    sensor,
                    ..apf_cell(
                        format!("{} {} {}", scenario.label(), sensor_label(&sensor), c.label()),
                        scenario.clone(),
                        c.params(base),
                    )
                });
            }
        }
    }
    out
}

/// `world`: controller 1 beside fieldpilot's method in every family and condition (always the
/// pair: the table shows them side by side).
fn world_cells(base: &AvoidParams) -> Vec<Cell> {
    let pair = [Avoider::Paper(ApfVariant::Full), Avoider::Fieldpilot];
    let mut out = Vec::new();
    for f in Family::defaults() {
        for (cond, realism) in world_conditions() {
            for &c in &pair {
                out.push(Cell {
                    realism,
                    ..apf_cell(format!("{} {cond} {}", f.label(), c.label()), Scenario::Family(f), c.params(base))
                });
            }
        }
    }
    out
}

/// `extras`: the switches beyond the paper (GNRON damping, the Hessian target velocity, the
/// vortex field, the scan) one at a time on controller 1.
fn extras_cells(base: &AvoidParams) -> Vec<Cell> {
    let full = paper_variant(base, ApfVariant::Full);
    let hessian = AvoidParams::paper(ApfParams { target_velocity: TargetVelocityMethod::Hessian, ..full.apf });
    let scan = |noise_std_m: f64| SensorChoice::Scan { noise_std_m };
    let mut out = Vec::new();
    for scenario in [Scenario::Crossing { d_min_m: 0.7, n: 12 }, Scenario::Trap, Scenario::Single] {
        let l = scenario.label();
        let cell = |name: &str, p: AvoidParams| apf_cell(format!("{l} {name}"), scenario.clone(), p);
        out.push(cell("paper (c1)", full));
        out.push(cell("+ GNRON damping", AvoidParams::paper(ApfParams { gnron_radius_m: 1.0, ..full.apf })));
        out.push(cell("+ Hessian v_tar", hessian));
        out.push(cell("+ vortex", AvoidParams::paper(ApfParams { vortex_gain: 1.0, ..full.apf })));
        out.push(cell("+ vortex + Hessian", AvoidParams::paper(ApfParams { vortex_gain: 1.0, ..hessian.apf })));
        out.push(Cell { sensor: scan(0.0), ..cell("scan 72×5°", full) });
        out.push(Cell { sensor: scan(0.0), ..cell("scan + Hessian", hessian) });
        out.push(Cell { sensor: scan(0.02), ..cell("scan 2 cm noise + Hessian", hessian) });
    }
    out
}

/// The conditions of the `world` table: every estimate preset, in still air and in 2 m/s of
/// wind from the north with the handbook's gusts (σ_u ≈ 0.39 m/s), as (label, realism).
pub fn world_conditions() -> Vec<(String, Realism)> {
    let mut out = Vec::new();
    for wind in [None, Some(WindParams::new(2.0, 0.0))] {
        for p in EstimatePreset::ALL {
            let label = format!("{}{}", p.name(), if wind.is_some() { " wind 2" } else { "" });
            out.push((label, Realism { estimate: EstimateParams::preset(p), wind }));
        }
    }
    out
}

/// The `world` table's success rates as a grid: rows the families, columns the conditions
/// ([`world_conditions`]), one panel per controller (the paper's controller 1, fieldpilot's
/// method), from `scr` in the order [`cells`] makes them; `None` when the table was restricted
/// (`--env`, `--controller`) and the cells no longer fill the grid.
#[allow(clippy::type_complexity)]
pub fn world_grid(scr: &[f64]) -> Option<(Vec<String>, Vec<String>, Vec<(String, Vec<Vec<f64>>)>)> {
    let families: Vec<String> = Family::defaults().iter().map(|f| f.label()).collect();
    let conditions: Vec<String> = world_conditions().into_iter().map(|(l, _)| l).collect();
    let (nf, nc) = (families.len(), conditions.len());
    if scr.len() != nf * nc * 2 {
        return None;
    }
    let panel = |k: usize| (0..nf).map(|f| (0..nc).map(|c| scr[(f * nc + c) * 2 + k]).collect()).collect();
    let panels = vec![("controller 1 (the paper)".to_string(), panel(0)), ("fieldpilot".to_string(), panel(1))];
    Some((families, conditions, panels))
}

/// The cells of the `files` table: each controller (default: the paper's controller 1 and
/// fieldpilot's method) on the world files `files`, in `realism`.
pub fn files_cells(files: &WorldFiles, base: &AvoidParams, controllers: &[Avoider], realism: Realism) -> Vec<Cell> {
    let pair = if controllers.is_empty() {
        vec![Avoider::Paper(ApfVariant::Full), Avoider::Fieldpilot]
    } else {
        controllers.to_vec()
    };
    pair.iter()
        .map(|&c| {
            let name = match c {
                Avoider::Paper(v) => format!("c{}", variant_number(v)),
                Avoider::Fieldpilot => "fieldpilot".into(),
            };
            Cell {
                realism,
                ..apf_cell(format!("{} {name}", files.label), Scenario::Files(files.clone()), c.params(base))
            }
        })
        .collect()
}

/// `ideal`, `scan`, `scan 2 cm`.
pub fn sensor_label(s: &SensorChoice) -> String {
    match *s {
        SensorChoice::Ideal => "ideal".into(),
        SensorChoice::Scan { noise_std_m: 0.0 } => "scan".into(),
        SensorChoice::Scan { noise_std_m } => format!("scan {} cm", noise_std_m * 100.0),
    }
}

/// `truth`, `uwb, wind 2 m/s from 0°`.
fn describe_conditions(r: &Realism) -> String {
    match &r.wind {
        None => r.estimate.spec(),
        Some(w) => format!("{}, wind {} m/s from {}°", r.estimate.spec(), w.speed_mps, w.from_deg),
    }
}

fn f3(x: f64) -> String {
    if x.is_finite() { format!("{x:.3}") } else { "–".into() }
}

fn f2(x: f64) -> String {
    if x.is_finite() { format!("{x:.2}") } else { "–".into() }
}

fn env_of(c: &Cell) -> Option<usize> {
    match c.scenario {
        Scenario::Crossing { d_min_m, n } => PAPER_ENVIRONMENTS.iter().position(|&(d, k)| d == d_min_m && k == n),
        _ => None,
    }
}

/// The cell's controller name and the paper's controller it is compared with.
fn variant_of_cell(c: &Cell) -> (String, usize) {
    match c.method {
        Method::Apf(a) => controller_of(&a),
        Method::AstarSe3(_) => ("A* + SE(3)".into(), 0),
    }
}

/// Every cell by its label: the table of a sweep (`eval --sweep`), whose cells differ in
/// what their labels say and nothing the paper's tables show.
pub fn by_cell(e: &Experiment, records: &[TrialRecord]) -> String {
    let mut s = String::from(
        "**By cell** — every cell of the run by its label\n\n| cell | SCR per vehicle | all reached | ART s | collided | timed out (stalled) |\n|---|---|---|---|---|---|\n",
    );
    for (i, c) in e.cells.iter().enumerate() {
        let m = summarize(records, i);
        let art = if m.reached > 0 { format!("{:.2}", m.art_s) } else { "–".into() };
        let all = m.all_reached_trials as f64 / m.trials.max(1) as f64;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {art} | {} | {} ({}) |",
            c.label,
            f3(m.scr()),
            f3(all),
            m.collided,
            m.timed_out,
            m.stalled
        );
    }
    s
}

/// Markdown for `table` from the records of experiment `e`.
pub fn markdown(table: Table, e: &Experiment, records: &[TrialRecord]) -> String {
    let sums: Vec<Summary> = (0..e.cells.len()).map(|i| summarize(records, i)).collect();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{} trials per cell, master seed {}; success = within 0.1 m, no collision, within the step limit (0.02 s steps). Paper values in parentheses.\n",
        e.trials, e.seed
    );
    // The second controller of the beyond and world tables: the method, with or without the
    // planning layer.
    let fp_name = e.cells.get(1).map_or_else(|| "fieldpilot".to_string(), |c| variant_of_cell(c).0);
    let plan_said = if fp_name == "fieldpilot+plan" { " with its planning layer (`--fp-plan`)" } else { "" };
    let failed: usize = sums.iter().map(|m| m.failed_trials).sum();
    if failed > 0 {
        let _ = writeln!(
            s,
            "**{failed} trial(s) panicked** and are counted in no column; their messages are in the JSON lines.\n"
        );
    }
    let write: TableWriter = match table {
        Table::Crossing => crossing,
        Table::Trap => trap_table,
        Table::ClipSweep => clip_sweep,
        Table::Single => single,
        Table::Beyond => beyond,
        Table::World => world,
        Table::Files => files,
        Table::Extras => extras,
    };
    write(&mut s, &Rows { e, records, sums: &sums, fp_name: &fp_name, plan_said });
    s
}

/// A table's rows: its header and a line per cell (or pair of cells), from [`Rows`].
type TableWriter = fn(&mut String, &Rows);

/// What a table's rows are written from.
#[derive(Clone, Copy)]
struct Rows<'a> {
    e: &'a Experiment,
    records: &'a [TrialRecord],
    /// One summary per cell, in the experiment's order.
    sums: &'a [Summary],
    /// The second controller of the beyond and world tables, and how the header says it.
    fp_name: &'a str,
    plan_said: &'a str,
}

/// Tables 2 (crossing forests).
fn crossing(s: &mut String, rows: &Rows) {
    let Rows { e, sums, .. } = *rows;
    s.push_str("**Table 2** — success rate and average reaching time\n\n| (d_min, N) | controller | SCR per vehicle (paper) | all 3 reached | ART s (paper) | collided | timed out (stalled) |\n|---|---|---|---|---|---|---|\n");
    for (c, m) in e.cells.iter().zip(sums) {
        let (name, k) = variant_of_cell(c);
        let p = env_of(c).and_then(|i| PAPER_TABLE2[i].get(k.wrapping_sub(1)).copied());
        let _ = writeln!(
            s,
            "| {} | {name} | {} ({}) | {} | {} ({}) | {} | {} ({}) |",
            c.scenario.label(),
            f3(m.scr()),
            p.map_or("–".into(), |p| f3(p.0)),
            f3(m.all_reached_trials as f64 / m.trials.max(1) as f64),
            f2(m.art_s),
            p.map_or("–".into(), |p| f3(p.1)),
            m.collided,
            m.timed_out,
            m.stalled
        );
    }
    s.push_str("\n**Table 3** — mean number of sharp turns (|κ| > 1000, Eq. 26) over successful vehicles\n\n| (d_min, N) | controller | sharp turns (paper) | mean abs κ 1/m |\n|---|---|---|---|\n");
    for (c, m) in e.cells.iter().zip(sums) {
        let (name, k) = variant_of_cell(c);
        let p = env_of(c).and_then(|i| PAPER_TABLE2[i].get(k.wrapping_sub(1)).copied());
        let _ = writeln!(
            s,
            "| {} | {name} | {} ({}) | {} |",
            c.scenario.label(),
            f2(m.sharp_turns),
            p.map_or("–".into(), |p| f3(p.2)),
            f2(m.mean_abs_curvature)
        );
    }
    s.push_str("\n**Table 7** — GNRON cases: vehicles that failed the 0.1 m criterion but came within 0.3 m\n\n| (d_min, N) | controller | GNRON vehicles (paper, of its 1000 trials) |\n|---|---|---|\n");
    for (c, m) in e.cells.iter().zip(sums) {
        let (name, k) = variant_of_cell(c);
        let p = env_of(c).and_then(|i| PAPER_TABLE7.get(k.wrapping_sub(1)).map(|row| row[i]));
        let _ = writeln!(
            s,
            "| {} | {name} | {} ({}) |",
            c.scenario.label(),
            m.gnron,
            p.map_or("–".into(), |p| p.to_string())
        );
    }
}

/// Table 4 (the trap).
fn trap_table(s: &mut String, rows: &Rows) {
    let Rows { e, sums, .. } = *rows;
    s.push_str("**Table 4** — triangular trap: overshooting trials (a vehicle > 10 m from its target), trapped trials (a vehicle ends within 4 m of the origin)\n\n| controller | overshooting (paper /1000) | trapped (paper /1000) | SCR per vehicle | ART s | collided | timed out |\n|---|---|---|---|---|---|---|\n");
    for (c, m) in e.cells.iter().zip(sums) {
        let (name, k) = variant_of_cell(c);
        let p = PAPER_TABLE4.get(k.wrapping_sub(1));
        let _ = writeln!(
            s,
            "| {name} | {} ({}) | {} ({}) | {} | {} | {} | {} |",
            m.overshoot_trials,
            p.map_or("–".into(), |p| p.0.to_string()),
            m.trapped_trials,
            p.map_or("–".into(), |p| p.1.to_string()),
            f3(m.scr()),
            f2(m.art_s),
            m.collided,
            m.timed_out
        );
    }
}

/// Table 5 (the clipping bound d_c).
fn clip_sweep(s: &mut String, rows: &Rows) {
    let Rows { e, sums, .. } = *rows;
    s.push_str("**Table 5** — clipping bound d_c, controller 1 in (0.7, 12); d_c ≤ 0.4 allowed 5000 steps\n\n| d_c m | SCR (paper) | ART s (paper) | collided | timed out |\n|---|---|---|---|---|\n");
    for (c, m) in e.cells.iter().zip(sums) {
        let clip = if let Method::Apf(a) = c.method { a.apf.clip_m } else { f64::NAN };
        let p = PAPER_TABLE5.iter().find(|p| p.0 == clip);
        let _ = writeln!(
            s,
            "| {clip} | {} ({}) | {} ({}) | {} | {} |",
            f3(m.scr()),
            p.map_or("–".into(), |p| f3(p.1)),
            f2(m.art_s),
            p.map_or("–".into(), |p| f3(p.2)),
            m.collided,
            m.timed_out
        );
    }
}

/// Table 6 (the single agent).
fn single(s: &mut String, rows: &Rows) {
    let Rows { e, sums, .. } = *rows;
    s.push_str("**Table 6** — single agent, (0, 4.5) → (0, −4.5), twelve r = 0.4 m cylinders\n\n| method | SCR (paper) | ART s (paper) | mean abs κ 1/m (paper) | sharp turns (paper) | collided | timed out |\n|---|---|---|---|---|---|---|\n");
    for (c, m) in e.cells.iter().zip(sums) {
        let p = PAPER_TABLE6.iter().find(|p| p.0 == c.label);
        let _ = writeln!(
            s,
            "| {} | {} ({}) | {} ({}) | {} ({}) | {} ({}) | {} | {} |",
            c.label,
            f3(m.scr()),
            p.map_or("–".into(), |p| f3(p.1)),
            f2(m.art_s),
            p.map_or("–".into(), |p| f3(p.2)),
            f2(m.mean_abs_curvature),
            p.map_or("–".into(), |p| f3(p.3)),
            f2(m.sharp_turns),
            p.map_or("–".into(), |p| f3(p.4)),
            m.collided,
            m.timed_out
        );
    }
    s.push_str("| DQN + PPO | not reproduced (0.885) | (36.694) | (6.610) | (0.431) | | |\n");
}

/// The beyond table: fieldpilot's method beside controller 1.
fn beyond(s: &mut String, rows: &Rows) {
    let Rows { e, sums, fp_name, plan_said, .. } = *rows;
    let _ = write!(
        s,
        "**fieldpilot's method{plan_said} beside the paper's controller 1** — same worlds per trial; sensor: the paper's ideal closest points, the clustered 72 × 5° scan, the scan with 2 cm range noise. Paper: its controller 1 (ideal sensor).\n\n| scenario | sensor | SCR c1 | SCR {fp_name} | paper c1 | collided c1 / fp | timed out c1 / fp (stalled) | ART s c1 / fp | sharp turns c1 / fp | trap: overshooting, trapped trials c1 / fp |\n|---|---|---|---|---|---|---|---|---|---|\n"
    );
    for (pair, m) in e.cells.chunks(2).zip(sums.chunks(2)) {
        let [c1, _] = pair else { continue };
        let [a, b] = m else { continue };
        let paper = match &c1.scenario {
            Scenario::Crossing { .. } => env_of(c1).map(|i| f3(PAPER_TABLE2[i][0].0)),
            Scenario::Single => Some(f3(PAPER_TABLE6[0].1)),
            Scenario::Trap | Scenario::Family(_) | Scenario::Files(_) => None,
        };
        // Overshooting and trapped are the trap's measures (Table 4); elsewhere "–".
        let trap = |m: &Summary| {
            if c1.scenario == Scenario::Trap {
                format!("{}, {}", m.overshoot_trials, m.trapped_trials)
            } else {
                "–".into()
            }
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | **{}** | {} | {} / {} | {} ({}) / {} ({}) | {} / {} | {} / {} | {} / {} |",
            c1.scenario.label(),
            sensor_label(&c1.sensor),
            f3(a.scr()),
            f3(b.scr()),
            paper.unwrap_or_else(|| "–".into()),
            a.collided,
            b.collided,
            a.timed_out,
            a.stalled,
            b.timed_out,
            b.stalled,
            f2(a.art_s),
            f2(b.art_s),
            f2(a.sharp_turns),
            f2(b.sharp_turns),
            trap(a),
            trap(b)
        );
    }
}

/// The real-world table (issue #28).
fn world(s: &mut String, rows: &Rows) {
    let Rows { e, sums, fp_name, plan_said, .. } = *rows;
    let _ = write!(
        s,
        "**The real world** (issue #28) — the paper's controller 1 and fieldpilot's method{plan_said}, as they are, in the families of `fieldpilot world` (same worlds per trial for both), under each estimate preset (docs/model.md) and in still air or 2 m/s of wind from the north with Dryden gusts (σ_u 0.39 m/s). Success, collisions and times are judged on the true state.\n\n| family | estimate, wind | SCR c1 | SCR {fp_name} | collided c1 / fp | timed out c1 / fp (stalled) | ART s c1 / fp | min clearance m c1 / fp |\n|---|---|---|---|---|---|---|---|\n"
    );
    for (pair, m) in e.cells.chunks(2).zip(sums.chunks(2)) {
        let [c1, _] = pair else { continue };
        let [a, b] = m else { continue };
        let cond = describe_conditions(&c1.realism);
        let _ = writeln!(
            s,
            "| {} | {cond} | {} | **{}** | {} / {} | {} ({}) / {} ({}) | {} / {} | {} / {} |",
            c1.scenario.label(),
            f3(a.scr()),
            f3(b.scr()),
            a.collided,
            b.collided,
            a.timed_out,
            a.stalled,
            b.timed_out,
            b.stalled,
            f2(a.art_s),
            f2(b.art_s),
            f3(a.min_clearance_m),
            f3(b.min_clearance_m),
        );
    }
}

/// The table of the user's world files.
fn files(s: &mut String, rows: &Rows) {
    let Rows { e, records, sums, .. } = *rows;
    s.push_str("**Your worlds** — each controller on every file (trial k flies file k mod N, sorted by name); success, collisions and times judged on the true state.\n\n| cell | conditions | SCR | all reached | collided | timed out (stalled) | ART s | min clearance m | worlds with a failure |\n|---|---|---|---|---|---|---|---|---|\n");
    for (i, (c, m)) in e.cells.iter().zip(sums).enumerate() {
        let names: Vec<String> = match &c.scenario {
            Scenario::Files(f) => {
                let mut n: Vec<String> = records
                    .iter()
                    .filter(|r| r.cell == i && r.vehicles.iter().any(|v| !v.outcome.is_success()))
                    .filter_map(|r| f.worlds.get(r.trial % f.worlds.len().max(1)).map(|w| w.0.clone()))
                    .collect();
                n.dedup();
                n
            }
            _ => Vec::new(),
        };
        let shown = if names.len() > 12 {
            format!("{} and {} more", names[..12].join(", "), names.len() - 12)
        } else {
            names.join(", ")
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {}/{} | {} | {} ({}) | {} | {} | {} |",
            c.label,
            describe_conditions(&c.realism),
            f3(m.scr()),
            m.all_reached_trials,
            m.trials,
            m.collided,
            m.timed_out,
            m.stalled,
            f2(m.art_s),
            f3(m.min_clearance_m),
            if shown.is_empty() { "–".into() } else { shown }
        );
    }
}

/// The extras table: switches beyond the paper.
fn extras(s: &mut String, rows: &Rows) {
    let Rows { e, sums, .. } = *rows;
    s.push_str("**Beyond the paper** — each switch on top of controller 1, on the same worlds\n\n| cell | SCR per vehicle | all reached | ART s | sharp turns | GNRON | overshoot trials | trapped trials | collided | timed out (stalled) |\n|---|---|---|---|---|---|---|---|---|---|\n");
    for (c, m) in e.cells.iter().zip(sums) {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} ({}) |",
            c.label,
            f3(m.scr()),
            f3(m.all_reached_trials as f64 / m.trials.max(1) as f64),
            f2(m.art_s),
            f2(m.sharp_turns),
            m.gnron,
            m.overshoot_trials,
            m.trapped_trials,
            m.collided,
            m.timed_out,
            m.stalled
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::DrlCascade;
    use crate::eval::experiment::run;
    use crate::vehicle::{Quadrotor, VehicleParams};

    #[test]
    fn every_table_runs_and_is_bitwise_deterministic_per_seed_and_thread_count() {
        let model = Quadrotor::new(VehicleParams::cf2x());
        let cascade = DrlCascade::shipped(model.clone());
        let base = AvoidParams::default();
        for (table, expect_cells) in [
            (Table::Crossing, 2),
            (Table::Trap, 2),
            (Table::ClipSweep, 8),
            (Table::Single, 4),
            (Table::Extras, 24),
            (Table::Beyond, 18),
        ] {
            let mut c = cells(
                table,
                &base,
                &[(0.9, 9)],
                &[Avoider::Paper(ApfVariant::Full), Avoider::Paper(ApfVariant::NoVelocity)],
            );
            assert_eq!(c.len(), expect_cells, "{table:?}");
            if table != Table::Crossing {
                c.truncate(2); // keep the test fast; every kind of cell is still covered below
            }
            let e = Experiment { cells: c, trials: 1, seed: 5, threads: 1 };
            let one = run(&model, &cascade, &e, &|_, _| {});
            let two = run(&model, &cascade, &Experiment { threads: 2, ..e.clone() }, &|_, _| {});
            assert_eq!(one, two, "{table:?}: thread count changed the results");
            assert!(one.iter().all(|r| !r.vehicles.is_empty()));
            let md = markdown(table, &e, &one);
            assert!(md.contains("| ") && md.contains("paper") || table == Table::Extras, "{md}");
            if table == Table::Beyond {
                assert_eq!(md.matches("\n| (0.9, 9) | ideal |").count(), 1, "one row per controller pair: {md}");
            }
        }
    }

    #[test]
    fn a_seeded_a_star_and_scan_cell_fly() {
        let model = Quadrotor::new(VehicleParams::cf2x());
        let cascade = DrlCascade::shipped(model.clone());
        let single = cells(Table::Single, &AvoidParams::default(), &[], &[]);
        let extras = cells(Table::Extras, &AvoidParams::default(), &[], &[]);
        let scan = extras.iter().find(|c| matches!(c.sensor, SensorChoice::Scan { .. })).unwrap().clone();
        let astar = single.iter().find(|c| matches!(c.method, Method::AstarSe3(_))).unwrap().clone();
        let e = Experiment { cells: vec![astar, scan], trials: 1, seed: 2, threads: 2 };
        let r = run(&model, &cascade, &e, &|_, _| {});
        assert_eq!(r[0].vehicles.len(), 1);
        assert!(r[0].vehicles[0].outcome.is_success(), "A* + SE(3) reaches: {:?}", r[0].vehicles[0]);
        assert!(r[0].vehicles[0].min_clearance_m > 0.0);
        assert_eq!(r[1].vehicles.len(), 3);
    }
}
