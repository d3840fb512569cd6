//! Argument groups and helpers shared by several subcommands: the paper's scenarios, the
//! vehicle file, the control and physics rates, the APF parameters, world files, output.

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use fieldpilot::control::AvoidParams;
use fieldpilot::control::DrlCascade;
use fieldpilot::control::apf::{ApfParams, TargetVelocityMethod};
use fieldpilot::estimate::EstimateParams;
use fieldpilot::eval::experiment::Scenario;
use fieldpilot::sim::{Realism, SimConfig};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use fieldpilot::wind::WindParams;
use fieldpilot::world::families::{Family, PocketShape};
use fieldpilot::world::{World, scenario};
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// The bundled default world of `fieldpilot run`.
pub(crate) const OPEN_CROSSING: &str = include_str!("../../missions/worlds/open_crossing.toml");
/// The bundled default world of `fieldpilot sim`: PX4 SITL's open sky, one vehicle.
pub(crate) const OPEN_SKY: &str = include_str!("../../missions/worlds/open_sky.toml");

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum ScenarioKind {
    /// §5.2: cylinders around the origin, three vehicles crossing over 16 m.
    Crossing,
    /// §5.3.2: three r = 1.5 m cylinders trapping three vehicles near the origin.
    Trap,
    /// §5.3.4 / Table 6: one vehicle, twelve r = 0.4 m cylinders.
    Single,
    /// Beyond the paper: one vehicle through a 16 m wall across its way with --doors doors.
    Wall,
    /// Beyond the paper: one vehicle at a U- or L-shaped pocket open towards it (--pocket).
    Pocket,
    /// Beyond the paper: three vehicles cross --n box and L-shaped buildings (default 8,
    /// --dmin 0.7 m apart).
    Buildings,
    /// Beyond the paper: one vehicle follows an L-shaped corridor round its bend.
    Corridor,
    /// Beyond the paper: three vehicles cross --n cylinders of radii 0.15-1 m (default 24,
    /// --dmin 0.5 m apart).
    Mixed,
    /// Beyond the paper: --agents vehicles (default 8) cross the paper's (0.9, 9) forest.
    Swarm,
}

/// `--pocket`: the pocket family's shape.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum PocketArg {
    /// Back wall and both side walls.
    U,
    /// Back wall and one side wall.
    L,
}

/// One of the paper's seeded worlds.
#[derive(Args, Debug, Clone)]
pub(crate) struct ScenarioArgs {
    /// Which of the paper's scenarios.
    #[arg(long, value_enum)]
    pub(crate) scenario: Option<ScenarioKind>,
    /// Minimum surface gap between cylinders, d_min (m). Crossing default 0.7; trap default
    /// 0.7 (fieldpilot's choice, the paper gives none); single is fixed at 0.6.
    #[arg(long, allow_negative_numbers = true)]
    pub(crate) dmin: Option<f64>,
    /// Number of cylinders N (crossing: the paper uses 9, 12 and 15; default 12), of
    /// buildings (default 8) or of mixed cylinders (default 24).
    #[arg(long)]
    pub(crate) n: Option<usize>,
    /// `--scenario wall`: the number of doors (1-4).
    #[arg(long, default_value_t = 1)]
    pub(crate) doors: usize,
    /// `--scenario pocket`: its shape.
    #[arg(long, value_enum, default_value_t = PocketArg::U)]
    pub(crate) pocket: PocketArg,
    /// Master seed of the world: the same seed gives the same world on any machine, and it is
    /// the `world_seed` column of eval's CSV. Default 0 (`fly`: 2, a (0.7, 12) forest all
    /// three vehicles cross).
    #[arg(long)]
    pub(crate) seed: Option<u64>,
}

impl ScenarioArgs {
    /// The seed, or `default`.
    pub(crate) fn seed_or(&self, default: u64) -> u64 {
        self.seed.unwrap_or(default)
    }

    /// The family of a beyond-the-paper scenario kind, with this command line's settings
    /// (`None` for the paper's three); `agents` for the swarm (default 8).
    pub(crate) fn family(&self, kind: ScenarioKind, agents: Option<usize>) -> Option<Family> {
        Some(match kind {
            ScenarioKind::Crossing | ScenarioKind::Trap | ScenarioKind::Single => return None,
            ScenarioKind::Wall => Family::Wall { doors: self.doors },
            ScenarioKind::Pocket => {
                Family::Pocket { shape: if self.pocket == PocketArg::U { PocketShape::U } else { PocketShape::L } }
            }
            ScenarioKind::Buildings => Family::Buildings { n: self.n.unwrap_or(8), d_min_m: self.dmin.unwrap_or(0.7) },
            ScenarioKind::Corridor => Family::Corridor,
            ScenarioKind::Mixed => Family::Mixed { n: self.n.unwrap_or(24), d_min_m: self.dmin.unwrap_or(0.5) },
            ScenarioKind::Swarm => Family::Swarm { agents: agents.unwrap_or(8) },
        })
    }

    /// The scenario as the experiment runner names it (for scoring), `default` when none was
    /// given.
    pub(crate) fn eval_scenario(&self, default: ScenarioKind) -> Scenario {
        let kind = self.scenario.unwrap_or(default);
        if let Some(f) = self.family(kind, None) {
            return Scenario::Family(f);
        }
        match kind {
            ScenarioKind::Trap => Scenario::Trap,
            ScenarioKind::Single => Scenario::Single,
            _ => Scenario::Crossing { d_min_m: self.dmin.unwrap_or(0.7), n: self.n.unwrap_or(12) },
        }
    }

    /// The generated world (`default` scenario and seed when none was given), with `agents`
    /// crossing vehicles (`None`: the scenario's own number).
    pub(crate) fn generate(&self, default: ScenarioKind, default_seed: u64, agents: Option<usize>) -> Result<World> {
        let seed = self.seed_or(default_seed);
        let kind = self.scenario.unwrap_or(default);
        if let Some(f) = self.family(kind, agents) {
            return Ok(f.world(seed)?);
        }
        Ok(match kind {
            ScenarioKind::Crossing => {
                let agents = agents.unwrap_or(3);
                if agents == 0 {
                    bail!("--agents must be at least 1");
                }
                let mut p = scenario::CrossingParams::paper(self.dmin.unwrap_or(0.7), self.n.unwrap_or(12));
                p.vehicles = agents;
                scenario::crossing(&p, seed)?
            }
            ScenarioKind::Trap => scenario::trap(self.dmin.unwrap_or(0.7), seed)?,
            ScenarioKind::Single => {
                if self.dmin.is_some_and(|d| d != 0.6) {
                    bail!("--scenario single uses the paper's fixed d_min = 0.6 m");
                }
                scenario::single_agent(seed)?
            }
            _ => unreachable!("the families returned above"),
        })
    }
}

/// What the controllers see and the air they fly in (issue #28); the world file's
/// `[environment]` when none of these is given, the truth in still air when neither is.
#[derive(Args, Debug, Clone, Default)]
pub(crate) struct RealismArgs {
    /// The state estimate the controllers see: `truth` (the paper's), `mocap`, `uwb` or
    /// `px4-sih`, each number overridable, e.g. `uwb:noise_m=0.2,delay_s=0.05` (the presets and
    /// their keys: docs/model.md).
    #[arg(long, value_name = "PRESET[:KEY=V,...]")]
    pub(crate) estimate: Option<String>,
    /// Wind: mean speed (m/s) and where it blows from, clockwise from north (deg; default 0),
    /// as PX4 SIH's SIH_WIND_N/E name it, with MIL-HDBK-1797 Dryden gusts (σ ≈ 0.2 × the speed
    /// at 2.5 m) unless --gusts; it acts through the vehicle's drag (the Crazyflie's rotor drag
    /// when its file sets none).
    #[arg(long, value_name = "M/S[,FROM_DEG]")]
    pub(crate) wind: Option<String>,
    /// The gusts' rms along the wind, σ_u (m/s; 0 = a steady wind). Needs --wind.
    #[arg(long, value_name = "M/S", requires = "wind")]
    pub(crate) gusts: Option<f64>,
}

impl RealismArgs {
    /// True when the command line says nothing of realism.
    pub(crate) fn is_empty(&self) -> bool {
        self.estimate.is_none() && self.wind.is_none()
    }

    /// The realism asked for, or `world`'s environment when nothing was asked.
    pub(crate) fn realism(&self, world: Option<&World>) -> Result<Realism> {
        if self.is_empty() {
            return match world.and_then(|w| w.environment.as_ref()) {
                Some(e) => Realism::of_environment(e).with_context(|| "the world file's [environment]".to_string()),
                None => Ok(Realism::OFF),
            };
        }
        let estimate = match &self.estimate {
            Some(s) => EstimateParams::parse(s).map_err(|e| anyhow::anyhow!("--estimate {s}: {e}"))?,
            None => EstimateParams::TRUTH,
        };
        let wind = match &self.wind {
            None => None,
            Some(w) => {
                let mut parts = w.split(',').map(str::trim);
                let num = |x: Option<&str>, what: &str| -> Result<Option<f64>> {
                    x.map(|t| t.parse::<f64>().map_err(|_| anyhow::anyhow!("--wind {w}: {what} {t:?} is not a number")))
                        .transpose()
                };
                let speed = num(parts.next(), "speed")?.unwrap_or(0.0);
                let from = num(parts.next(), "direction")?.unwrap_or(0.0);
                if parts.next().is_some() {
                    bail!("--wind {w}: expected M/S[,FROM_DEG]");
                }
                let p = WindParams { gust_mps: self.gusts, ..WindParams::new(speed, from) };
                p.validate().map_err(|e| anyhow::anyhow!("--wind {w}: {e}"))?;
                Some(p)
            }
        };
        Ok(Realism { estimate, wind })
    }
}

/// The world files of `patterns` (files, directories — their `*.toml` — or a `*`/`?` pattern in
/// the last part of a path), read and validated, as one set for `eval --worlds`.
pub(crate) fn read_world_files(patterns: &[String]) -> Result<fieldpilot::eval::experiment::WorldFiles> {
    let mut paths: Vec<PathBuf> = Vec::new();
    for pat in patterns {
        let p = Path::new(pat);
        if p.is_dir() {
            paths.extend(matching(p, "*.toml")?);
        } else if p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.contains(['*', '?'])) {
            let dir = p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
            let found = matching(dir, p.file_name().and_then(|n| n.to_str()).unwrap_or(""))?;
            if found.is_empty() {
                bail!("--worlds {pat}: no file matches");
            }
            paths.extend(found);
        } else {
            paths.push(p.to_path_buf());
        }
    }
    paths.sort();
    paths.dedup();
    if paths.is_empty() {
        bail!("--worlds: no world files found");
    }
    let mut worlds = Vec::new();
    for p in &paths {
        let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
        let w = World::from_toml_str(&text, &p.display().to_string())?;
        if w.vehicles.is_empty() {
            bail!("{}: a world to fly needs at least one vehicle", p.display());
        }
        if let Some(env) = &w.environment {
            Realism::of_environment(env).with_context(|| format!("{}: [environment]", p.display()))?;
        }
        worlds.push((p.display().to_string(), text, w));
    }
    Ok(fieldpilot::eval::experiment::WorldFiles::new(&patterns.join(" "), worlds))
}

/// The files in `dir` whose names match `pattern` (`*` any run, `?` one character).
fn matching(dir: &Path, pattern: &str) -> Result<Vec<PathBuf>> {
    fn wild(p: &[char], s: &[char]) -> bool {
        match (p.first(), s.first()) {
            (None, None) => true,
            (Some('*'), _) => wild(&p[1..], s) || (!s.is_empty() && wild(p, &s[1..])),
            (Some('?'), Some(_)) => wild(&p[1..], &s[1..]),
            (Some(a), Some(b)) if a == b => wild(&p[1..], &s[1..]),
            _ => false,
        }
    }
    let pat: Vec<char> = pattern.chars().collect();
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("cannot read {}", dir.display()))? {
        let e = e?;
        let name: Vec<char> = e.file_name().to_string_lossy().chars().collect();
        if e.file_type()?.is_file() && wild(&pat, &name) {
            out.push(e.path());
        }
    }
    Ok(out)
}

/// A world file, with the file's path in every error.
pub(crate) fn read_world(p: &Path) -> Result<World> {
    Ok(World::from_file(p)?)
}

#[derive(Args, Debug)]
pub(crate) struct RateArgs {
    /// Control rate (Hz); commands and output rows are on this grid.
    #[arg(long, default_value_t = 50)]
    pub(crate) control_hz: u32,
    /// Physics rate (Hz); an integer multiple of the control rate.
    #[arg(long, default_value_t = 500)]
    pub(crate) physics_hz: u32,
}

impl RateArgs {
    pub(crate) fn config(&self) -> Result<SimConfig> {
        Ok(SimConfig::try_new(self.control_hz, self.physics_hz)?)
    }
}

#[derive(Args, Debug, Clone)]
pub(crate) struct VehicleOpt {
    /// Vehicle file (TOML); default the bundled Crazyflie 2.0 (missions/vehicles/cf2x.toml).
    #[arg(long)]
    pub(crate) vehicle: Option<PathBuf>,
    /// Override the motor time constant T_m of Eq. (4) (s); 0 = instantaneous motors.
    #[arg(long, allow_negative_numbers = true)]
    pub(crate) motor_time_constant: Option<f64>,
}

impl VehicleOpt {
    pub(crate) fn load(&self) -> Result<Quadrotor> {
        let mut p = match &self.vehicle {
            Some(path) => VehicleParams::from_file(path)?,
            None => VehicleParams::cf2x(),
        };
        if let Some(tm) = self.motor_time_constant {
            p.motor.time_constant_s = tm;
            p.validate().map_err(|e| anyhow::anyhow!("--motor-time-constant: {e}"))?;
        }
        Ok(Quadrotor::new(p))
    }
}

/// APF parameters for the paper's controllers (defaults: the paper's §5.2).
#[derive(Args, Debug)]
pub(crate) struct ApfArgs {
    /// λ of Eq. (23).
    #[arg(long, default_value_t = 0.18)]
    pub(crate) lambda: f64,
    /// Sensing range d (m).
    #[arg(long, default_value_t = 2.0)]
    pub(crate) sensing_range: f64,
    /// Clipping bound d_c (m).
    #[arg(long, default_value_t = 0.5)]
    pub(crate) clip: f64,
    /// v̄, the test-time velocity bound (m/s).
    #[arg(long, default_value_t = 2.0)]
    pub(crate) v_bar: f64,
    /// ṽ of Eq. (18) (m/s): the paper's 1.5. `--v-tilde measured` uses the shipped network's
    /// own natural velocity at e_rad = d_c (0.59 m/s; see the README for both).
    #[arg(long, default_value = "1.5")]
    pub(crate) v_tilde: String,
    /// Target velocity (Eq. 22) by the analytic Hessian instead of the paper's time difference.
    #[arg(long)]
    pub(crate) hessian: bool,
    /// Beyond the paper: damp the repulsion within this distance of the target (m; 0 = off).
    #[arg(long, default_value_t = 0.0)]
    pub(crate) gnron_radius: f64,
    /// Beyond the paper: vortex gain (0 = off).
    #[arg(long, default_value_t = 0.0)]
    pub(crate) vortex: f64,
    #[command(flatten)]
    pub(crate) fp: FieldpilotArgs,
}

/// fieldpilot's method (`--controller fieldpilot`): its rules and their settings, for the
/// ablation (defaults: `fieldpilot::control::shaping::ShapingParams::default()`).
#[derive(Args, Debug)]
pub(crate) struct FieldpilotArgs {
    /// Corridor half-width (m): collision radius plus margin.
    #[arg(long)]
    pub(crate) fp_half_width: Option<f64>,
    /// Turn rule 1 (push-back only from obstacles in the corridor) off.
    #[arg(long)]
    pub(crate) fp_no_corridor: bool,
    /// Rule 2's sideways gain on blocking obstacles (0 = off).
    #[arg(long)]
    pub(crate) fp_side: Option<f64>,
    /// Rule 3: seconds without progress before an escape (0 = off); FP_STALL_T in the bridge.
    #[arg(long)]
    pub(crate) fp_stall_t: Option<f64>,
    /// Rule 3: how far the escape pushes the target sideways (m).
    #[arg(long)]
    pub(crate) fp_escape_push: Option<f64>,
    /// Rule 3: how long an escape lasts (s).
    #[arg(long)]
    pub(crate) fp_escape_t: Option<f64>,
    /// Rule 5: the braking deceleration assumed (m/s²; 0 = off).
    #[arg(long)]
    pub(crate) fp_brake: Option<f64>,
    /// Rule 5: the push-back per m/s of closing speed over the stoppable one (s).
    #[arg(long)]
    pub(crate) fp_brake_gain: Option<f64>,
    /// Rule 5: the brake's push at most this share of d_c.
    #[arg(long)]
    pub(crate) fp_brake_max: Option<f64>,
    /// Rule 6: the shaped force at most this share of d_c long (0 = unbounded, the paper's).
    #[arg(long)]
    pub(crate) fp_bound: Option<f64>,
    /// Rule 6: the target velocity (Eq. 22) at most this fast (m/s; 0 = unbounded).
    #[arg(long)]
    pub(crate) fp_vtar_max: Option<f64>,
    /// Rule 7: where the lane to the target is free, Eq. (21)'s radial error clips at up to
    /// this (m) instead of d_c, so the cascade flies faster (0 = off, the default; FP_CRUISE).
    #[arg(long)]
    pub(crate) fp_cruise: Option<f64>,
    /// Turn rule 8 off: a late estimate is not flown forward to now through the vehicle's
    /// model (FP_PREDICT 0).
    #[arg(long)]
    pub(crate) fp_no_predict: bool,
    /// Rule 9: the disturbance observer's time constant (s; 0 = off; FP_OBSERVE).
    #[arg(long)]
    pub(crate) fp_observe: Option<f64>,
    /// The planning layer above the method (issue #29, not yet the default): a local map of
    /// what proximity showed and a detour over it to the goal.
    #[arg(long)]
    pub(crate) fp_plan: bool,
    /// The planner's clearance from mapped cells (m).
    #[arg(long, requires = "fp_plan")]
    pub(crate) fp_plan_inflate: Option<f64>,
    /// The planner's search cell (m).
    #[arg(long, requires = "fp_plan")]
    pub(crate) fp_plan_cell: Option<f64>,
    /// The planner takes over when the distance to the goal has not shrunk for this long (s).
    #[arg(long, requires = "fp_plan")]
    pub(crate) fp_plan_stall: Option<f64>,
    /// How far along the path the subgoal may be (m).
    #[arg(long, requires = "fp_plan")]
    pub(crate) fp_plan_lookahead: Option<f64>,
    /// A flat reading's segment either side of its closest point (m).
    #[arg(long, requires = "fp_plan")]
    pub(crate) fp_plan_flat: Option<f64>,
}

impl FieldpilotArgs {
    /// The options given, as they would be typed (for the command a table records it was made
    /// by).
    pub(crate) fn flags(&self) -> String {
        let num = |list: &[(&str, Option<f64>)]| -> String {
            list.iter().filter_map(|(name, v)| v.map(|v| format!(" --{name} {v}"))).collect()
        };
        let mut out = num(&[
            ("fp-half-width", self.fp_half_width),
            ("fp-side", self.fp_side),
            ("fp-stall-t", self.fp_stall_t),
            ("fp-escape-push", self.fp_escape_push),
            ("fp-escape-t", self.fp_escape_t),
            ("fp-brake", self.fp_brake),
            ("fp-brake-gain", self.fp_brake_gain),
            ("fp-brake-max", self.fp_brake_max),
            ("fp-bound", self.fp_bound),
            ("fp-vtar-max", self.fp_vtar_max),
            ("fp-cruise", self.fp_cruise),
            ("fp-observe", self.fp_observe),
        ]);
        if self.fp_no_corridor {
            out.push_str(" --fp-no-corridor");
        }
        if self.fp_no_predict {
            out.push_str(" --fp-no-predict");
        }
        if self.fp_plan {
            out.push_str(" --fp-plan");
            out.push_str(&num(&[
                ("fp-plan-inflate", self.fp_plan_inflate),
                ("fp-plan-cell", self.fp_plan_cell),
                ("fp-plan-stall", self.fp_plan_stall),
                ("fp-plan-lookahead", self.fp_plan_lookahead),
                ("fp-plan-flat", self.fp_plan_flat),
            ]));
        }
        out
    }

    /// The planning layer's settings, with `--fp-plan`.
    pub(crate) fn plan_params(&self) -> Option<fieldpilot::control::planner::PlanParams> {
        let d = fieldpilot::control::planner::PlanParams::default();
        self.fp_plan.then(|| fieldpilot::control::planner::PlanParams {
            inflate_m: self.fp_plan_inflate.unwrap_or(d.inflate_m),
            cell_m: self.fp_plan_cell.unwrap_or(d.cell_m),
            stall_s: self.fp_plan_stall.unwrap_or(d.stall_s),
            lookahead_m: self.fp_plan_lookahead.unwrap_or(d.lookahead_m),
            map: fieldpilot::control::local_map::MapParams {
                flat_half_m: self.fp_plan_flat.unwrap_or(d.map.flat_half_m),
                ..d.map
            },
            ..d
        })
    }

    /// The parameters: the method's defaults with the options given. Only
    /// `--controller fieldpilot` flies with them (`Avoider::params` drops them for the
    /// paper's controllers).
    pub(crate) fn params(&self) -> fieldpilot::control::shaping::ShapingParams {
        let d = fieldpilot::control::shaping::ShapingParams::default();
        fieldpilot::control::shaping::ShapingParams {
            half_width_m: self.fp_half_width.unwrap_or(d.half_width_m),
            corridor: !self.fp_no_corridor,
            side_gain: self.fp_side.unwrap_or(d.side_gain),
            stall_time_s: self.fp_stall_t.unwrap_or(d.stall_time_s),
            escape_push_m: self.fp_escape_push.unwrap_or(d.escape_push_m),
            escape_time_s: self.fp_escape_t.unwrap_or(d.escape_time_s),
            brake_accel_mps2: self.fp_brake.unwrap_or(d.brake_accel_mps2),
            brake_gain_s: self.fp_brake_gain.unwrap_or(d.brake_gain_s),
            brake_max_share: self.fp_brake_max.unwrap_or(d.brake_max_share),
            bound_share: self.fp_bound.unwrap_or(d.bound_share),
            target_speed_max_mps: self.fp_vtar_max.unwrap_or(d.target_speed_max_mps),
            cruise_clip_m: self.fp_cruise.unwrap_or(d.cruise_clip_m),
            predict: !self.fp_no_predict,
            observe_s: self.fp_observe.unwrap_or(d.observe_s),
            ..d
        }
    }
}

impl ApfArgs {
    /// The parameters, checked (`--v-tilde measured` is measured on `cascade`).
    pub(crate) fn params(&self, cascade: &DrlCascade) -> Result<AvoidParams> {
        let v_tilde_mps = if self.v_tilde == "measured" {
            fieldpilot::control::natural_velocity(cascade, self.clip).ok_or_else(|| {
                anyhow::anyhow!("--v-tilde measured: the network never decelerates at d_c = {}", self.clip)
            })?
        } else {
            self.v_tilde
                .parse::<f64>()
                .with_context(|| format!("--v-tilde {}: expected m/s or `measured`", self.v_tilde))?
        };
        let p = ApfParams {
            lambda: self.lambda,
            sensing_range_m: self.sensing_range,
            clip_m: self.clip,
            v_bar_mps: self.v_bar,
            v_tilde_mps,
            target_velocity: if self.hessian {
                TargetVelocityMethod::Hessian
            } else {
                TargetVelocityMethod::TimeDifference
            },
            gnron_radius_m: self.gnron_radius,
            vortex_gain: self.vortex,
            ..ApfParams::default()
        };
        // Only `--controller fieldpilot` flies with the shaping (the paper's controllers drop it).
        let plan = self.fp.plan_params();
        let p = AvoidParams { apf: p, shaping: Some(self.fp.params()), plan };
        p.validate()?;
        Ok(p)
    }
}

/// Writes `text` to `path`, or to standard output.
pub(crate) fn write_out(path: Option<&Path>, text: &str) -> Result<()> {
    match path {
        Some(p) => std::fs::write(p, text).with_context(|| format!("cannot write {}", p.display())),
        None => {
            std::io::stdout().write_all(text.as_bytes())?;
            Ok(())
        }
    }
}

/// A single-threaded tokio runtime for the socket shells.
pub(crate) fn runtime() -> Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_current_thread().enable_all().build()?)
}

/// A stop flag set by Ctrl-C (SIGINT) or, on Unix, SIGTERM (what `kill`, systemd and
/// container runtimes send), for the shells' clean stops.
pub(crate) fn stop_on_ctrl_c() -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = stop.clone();
    tokio::spawn(async move {
        if tokio::signal::ctrl_c().await.is_ok() {
            flag.store(true, std::sync::atomic::Ordering::Relaxed);
        }
    });
    #[cfg(unix)]
    {
        let flag = stop.clone();
        tokio::spawn(async move {
            if let Ok(mut term) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
                && term.recv().await.is_some()
            {
                flag.store(true, std::sync::atomic::Ordering::Relaxed);
            }
        });
    }
    stop
}

/// `--home LAT,LON,ALT`: a geodetic position (degrees, degrees, m AMSL).
pub(crate) fn parse_home(h: &str) -> Result<fieldpilot::mission::Geo> {
    let v: Vec<f64> = h
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| anyhow::anyhow!("--home {h}: expected LAT,LON,ALT"))?;
    if v.len() != 3 || !(-90.0..=90.0).contains(&v[0]) || !(-180.0..=180.0).contains(&v[1]) || !v[2].is_finite() {
        bail!("--home {h}: expected LAT,LON,ALT with |LAT| <= 90, |LON| <= 180");
    }
    Ok(fieldpilot::mission::Geo { lat_deg: v[0], lon_deg: v[1], alt_m: v[2] })
}

/// Every command's `--controller`: one value set, each command taking the ones it can fly
/// (an avoiding controller for `bridge`, `fly` and `eval`; `run` also flies the bare
/// trackers; `plot` also A*; `sim`'s own modes fly `drl` or `se3`).
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum ControllerArg {
    /// fieldpilot's method: the paper's controller 1 with its force shaped (docs/fieldpilot.md).
    #[value(name = "fieldpilot", alias = "fp")]
    Fieldpilot,
    /// The paper's controller 1: APF + DRL, the full method.
    #[value(name = "1", alias = "apf1")]
    Paper1,
    /// The paper's controller 2: no radial cancellation (Eq. 24 off).
    #[value(name = "2", alias = "apf2")]
    Paper2,
    /// The paper's controller 3: no velocity terms.
    #[value(name = "3", alias = "apf3")]
    Paper3,
    /// SE(3) geometric tracking control (Lee et al.), no avoidance.
    Se3,
    /// The paper's DRL cascade with the shipped policies, no avoidance.
    Drl,
    /// A* on the known map, flown by SE(3) (Table 6's baseline).
    Astar,
}

impl ControllerArg {
    /// Its spelling on the command line.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Self::Fieldpilot => "fieldpilot",
            Self::Paper1 => "1",
            Self::Paper2 => "2",
            Self::Paper3 => "3",
            Self::Se3 => "se3",
            Self::Drl => "drl",
            Self::Astar => "astar",
        }
    }

    /// The avoiding controller it names, or an error for one that does not avoid.
    pub(crate) fn avoider(self) -> Result<fieldpilot::control::Avoider> {
        use fieldpilot::control::Avoider;
        use fieldpilot::control::apf::ApfVariant;
        Ok(match self {
            Self::Fieldpilot => Avoider::Fieldpilot,
            Self::Paper1 => Avoider::Paper(ApfVariant::Full),
            Self::Paper2 => Avoider::Paper(ApfVariant::NoRadialCancellation),
            Self::Paper3 => Avoider::Paper(ApfVariant::NoVelocity),
            Self::Se3 | Self::Drl | Self::Astar => {
                bail!("--controller {}: this command flies fieldpilot or the paper's 1, 2, 3", self.name())
            }
        })
    }
}

/// This process's arguments after `subcommand`, without the options that only slice, place,
/// continue or speed up a run (`drop`, each followed by its value unless written `--x=v`, and
/// `--resume`): what a shard's manifest records of its run.
pub(crate) fn run_args(subcommand: &str, drop: &[&str]) -> Vec<String> {
    let all: Vec<String> = std::env::args().collect();
    let Some(i) = all.iter().position(|a| a == subcommand) else { return Vec::new() };
    let mut out = Vec::new();
    let mut it = all[i + 1..].iter();
    while let Some(a) = it.next() {
        let (flag, inline) = match a.split_once('=') {
            Some((f, _)) if f.starts_with("--") => (f, true),
            _ => (a.as_str(), false),
        };
        if flag == "--resume" {
            continue;
        }
        if drop.contains(&flag) {
            if !inline {
                it.next();
            }
            continue;
        }
        out.push(a.clone());
    }
    out
}
