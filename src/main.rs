//! `fieldpilot`: the command-line front end. Thin: parse arguments, call the library,
//! print. All behaviour lives in the `fieldpilot` library crate.

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand, ValueEnum};
use fieldpilot::control::{Controller, Se3Controller};
use fieldpilot::replay::{InitialState, OutputFrame, Schedule, replay, to_csv};
use fieldpilot::sim::{SimConfig, TrialLimits, TrialResult, run_trial};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use fieldpilot::world::{World, scenario};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The bundled default world of `fieldpilot run`.
const OPEN_CROSSING: &str = include_str!("../missions/worlds/open_crossing.toml");

/// fieldpilot: APF + DRL obstacle avoidance for quadrotors over MAVLink.
///
/// Frames: world ENU (x east, y north, z up), body FLU, SI units, unless an option says
/// otherwise. Subcommands marked "not built yet" exit with status 2.
#[derive(Parser, Debug)]
#[command(name = "fieldpilot", version, about, long_about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Bundled quadrotor simulator that looks like PX4 SITL over MAVLink/UDP (not built yet).
    Sim(NotBuilt),
    /// Companion-computer bridge: proximity in, APF + DRL, setpoints out (not built yet).
    Bridge(NotBuilt),
    /// Train the three TD3 motion controllers (not built yet).
    Train(NotBuilt),
    /// Reproduce the paper's experiments, Tables 2-7 (not built yet).
    Eval(NotBuilt),
    /// Simulator and bridges together on loopback, one command (not built yet).
    Fly(NotBuilt),
    /// Write a world file: a seeded scenario generator from the paper.
    World(WorldArgs),
    /// Fly an open-loop motor schedule and write the trajectory (model checking).
    ReplayMotors(ReplayArgs),
    /// Fly a world in-process with a controller and print each vehicle's outcome.
    Run(RunArgs),
    /// Print a vehicle file's derived numbers (hover rpm, ranges, Eq. 5 mixer).
    Vehicle(VehicleArgs),
}

/// Arguments of a subcommand that is not built yet (accepted and ignored).
#[derive(Args, Debug)]
struct NotBuilt {
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
    rest: Vec<String>,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum ScenarioKind {
    /// §5.2: cylinders around the origin, three vehicles crossing over 16 m.
    Crossing,
    /// §5.3.2: three r = 1.5 m cylinders trapping three vehicles near the origin.
    Trap,
    /// §5.3.4 / Table 6: one vehicle, twelve r = 0.4 m cylinders.
    Single,
}

#[derive(Args, Debug)]
struct WorldArgs {
    /// Which of the paper's scenarios.
    #[arg(long, value_enum, default_value_t = ScenarioKind::Crossing)]
    scenario: ScenarioKind,
    /// Minimum surface gap between cylinders, d_min (m). Crossing default 0.7; trap
    /// default 0.7 (fieldpilot's choice, the paper gives none); single is fixed at 0.6.
    #[arg(long, allow_negative_numbers = true)]
    dmin: Option<f64>,
    /// Number of cylinders N (crossing only; the paper uses 9, 12 and 15).
    #[arg(long, default_value_t = 12)]
    n: usize,
    /// Number of crossing vehicles K (the paper: 3; its Fig. 8 uses 5 and 6).
    #[arg(long, default_value_t = 3)]
    agents: usize,
    /// Master seed: the same seed gives the same world on any machine.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Write here instead of standard output.
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum FrameArg {
    /// World ENU, body FLU (the paper's, z up).
    Enu,
    /// LOCAL_NED, BODY_FRD (MAVLink's and PX4's, z down).
    Ned,
}

#[derive(Args, Debug)]
struct RateArgs {
    /// Control rate (Hz); commands and output rows are on this grid.
    #[arg(long, default_value_t = 50)]
    control_hz: u32,
    /// Physics rate (Hz); an integer multiple of the control rate.
    #[arg(long, default_value_t = 500)]
    physics_hz: u32,
}

#[derive(Args, Debug)]
struct VehicleOpt {
    /// Vehicle file (TOML); default the bundled Crazyflie 2.0 (missions/vehicles/cf2x.toml).
    #[arg(long)]
    vehicle: Option<PathBuf>,
    /// Override the motor time constant T_m of Eq. (4) (s); 0 = instantaneous motors.
    #[arg(long, allow_negative_numbers = true)]
    motor_time_constant: Option<f64>,
}

#[derive(Args, Debug)]
struct ReplayArgs {
    /// Schedule CSV: header `t_s,rpm1,rpm2,rpm3,rpm4` or `t_s,pwm1,...,pwm4`; each row
    /// holds until the next; the run ends at the last row's time.
    #[arg(long)]
    schedule: PathBuf,
    #[command(flatten)]
    vehicle: VehicleOpt,
    /// Initial state item, repeatable: position=x,y,z  velocity=vx,vy,vz
    /// euler=roll,pitch,yaw (rad, z-y-x)  rates=p,q,r (rad/s)  rpm=r1,r2,r3,r4.
    /// In the frame of --frame. Default: at rest at the origin, level, rotors at the
    /// first command's steady state.
    #[arg(long = "init", value_name = "KEY=V,...")]
    init: Vec<String>,
    /// Frame of --init and of the output columns.
    #[arg(long, value_enum, default_value_t = FrameArg::Enu)]
    frame: FrameArg,
    #[command(flatten)]
    rates: RateArgs,
    /// Output trajectory CSV (time, position, quaternion, Euler z-y-x, velocity, body
    /// rates, rotor rpm), one row per control step.
    #[arg(long)]
    out: PathBuf,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum ControllerKind {
    /// SE(3) geometric tracking control (Lee et al.), no avoidance.
    Se3,
}

#[derive(Args, Debug)]
struct RunArgs {
    /// World file; default the bundled open_crossing world (three vehicles, no cylinders).
    #[arg(long)]
    world: Option<PathBuf>,
    /// Controller for every vehicle.
    #[arg(long, value_enum, default_value_t = ControllerKind::Se3)]
    controller: ControllerKind,
    #[command(flatten)]
    vehicle: VehicleOpt,
    /// Remove the world's cylinders before flying.
    #[arg(long)]
    without_cylinders: bool,
    /// Fly each vehicle alone (one trial per vehicle) instead of all together.
    #[arg(long)]
    one_at_a_time: bool,
    /// Control steps before a trial is cut off (the paper: 3000 = 60 s).
    #[arg(long, default_value_t = 3000)]
    max_steps: u64,
    /// Distance to the target that counts as reached (m; the paper: 0.1).
    #[arg(long, default_value_t = 0.1)]
    reach_radius: f64,
    /// Seconds to keep flying after every vehicle has an outcome, so that the final
    /// error shows where the vehicles settle (0 = stop at once, as the paper scores).
    #[arg(long, default_value_t = 2.0)]
    settle: f64,
    #[command(flatten)]
    rates: RateArgs,
    /// Write every vehicle's path (t, vehicle, x, y, z) to this CSV.
    #[arg(long)]
    path_csv: Option<PathBuf>,
}

#[derive(Args, Debug)]
struct VehicleArgs {
    #[command(flatten)]
    vehicle: VehicleOpt,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match dispatch(cli.command) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("fieldpilot: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn dispatch(cmd: Command) -> Result<ExitCode> {
    match cmd {
        Command::Sim(_) => not_built("sim", 5),
        Command::Bridge(_) => not_built("bridge", 6),
        Command::Train(_) => not_built("train", 3),
        Command::Eval(_) => not_built("eval", 4),
        Command::Fly(_) => not_built("fly", 6),
        Command::World(a) => world(a),
        Command::ReplayMotors(a) => replay_motors(a),
        Command::Run(a) => run(a),
        Command::Vehicle(a) => vehicle(a),
    }
}

fn not_built(name: &str, issue: u32) -> Result<ExitCode> {
    eprintln!("fieldpilot {name}: not built yet (tracked in issue #{issue})");
    Ok(ExitCode::from(2))
}

fn load_vehicle(v: &VehicleOpt) -> Result<Quadrotor> {
    let mut p = match &v.vehicle {
        Some(path) => VehicleParams::from_file(path)?,
        None => VehicleParams::cf2x(),
    };
    if let Some(tm) = v.motor_time_constant {
        p.motor.time_constant_s = tm;
        p.validate().map_err(|e| anyhow::anyhow!("--motor-time-constant: {e}"))?;
    }
    Ok(Quadrotor::new(p))
}

fn sim_config(r: &RateArgs) -> Result<SimConfig> {
    Ok(SimConfig::try_new(r.control_hz, r.physics_hz)?)
}

fn write_out(path: Option<&Path>, text: &str) -> Result<()> {
    match path {
        Some(p) => std::fs::write(p, text).with_context(|| format!("cannot write {}", p.display())),
        None => {
            std::io::stdout().write_all(text.as_bytes())?;
            Ok(())
        }
    }
}

fn world(a: WorldArgs) -> Result<ExitCode> {
    let w = match a.scenario {
        ScenarioKind::Crossing => {
            let mut p = scenario::CrossingParams::paper(a.dmin.unwrap_or(0.7), a.n);
            if a.agents == 0 {
                bail!("--agents must be at least 1");
            }
            p.vehicles = a.agents;
            scenario::crossing(&p, a.seed)?
        }
        ScenarioKind::Trap => scenario::trap(a.dmin.unwrap_or(0.7), a.seed)?,
        ScenarioKind::Single => {
            if a.dmin.is_some_and(|d| d != 0.6) {
                bail!("--scenario single uses the paper's fixed d_min = 0.6 m");
            }
            scenario::single_agent(a.seed)?
        }
    };
    write_out(a.out.as_deref(), &w.to_toml_string())?;
    Ok(ExitCode::SUCCESS)
}

fn replay_motors(a: ReplayArgs) -> Result<ExitCode> {
    let model = load_vehicle(&a.vehicle)?;
    let text = std::fs::read_to_string(&a.schedule).with_context(|| format!("cannot read {}", a.schedule.display()))?;
    let schedule = Schedule::parse(&text).with_context(|| format!("in {}", a.schedule.display()))?;
    let mut init = InitialState::default();
    for item in &a.init {
        init.set(item).map_err(|e| anyhow::anyhow!("--init {e}"))?;
    }
    let frame = match a.frame {
        FrameArg::Enu => OutputFrame::EnuFlu,
        FrameArg::Ned => OutputFrame::NedFrd,
    };
    let rows = replay(&model, sim_config(&a.rates)?, &schedule, init, frame).map_err(anyhow::Error::msg)?;
    write_out(Some(&a.out), &to_csv(&rows, frame))?;
    eprintln!(
        "fieldpilot replay-motors: {} rows ({:.3} s) written to {}",
        rows.len(),
        schedule.end_s(),
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

fn run(a: RunArgs) -> Result<ExitCode> {
    let model = load_vehicle(&a.vehicle)?;
    let config = sim_config(&a.rates)?;
    let mut w = match &a.world {
        Some(p) => World::from_file(p)?,
        None => World::from_toml_str(OPEN_CROSSING, "bundled open_crossing.toml")?,
    };
    if a.without_cylinders {
        w = w.without_cylinders();
    }
    if w.vehicles.is_empty() {
        bail!("the world has no vehicles");
    }
    if !(a.reach_radius.is_finite() && a.reach_radius > 0.0) {
        bail!("--reach-radius must be a positive number of metres");
    }
    if !(a.settle.is_finite() && a.settle >= 0.0) {
        bail!("--settle must be a non-negative number of seconds");
    }
    let settle_steps = (a.settle * f64::from(config.control_hz())).round() as u64;
    let limits = TrialLimits { max_steps: a.max_steps, reach_radius_m: a.reach_radius, settle_steps };
    let make = |n: usize| -> Vec<Box<dyn Controller>> {
        (0..n)
            .map(|_| match a.controller {
                ControllerKind::Se3 => Box::new(Se3Controller::new(model.clone())) as Box<dyn Controller>,
            })
            .collect()
    };
    let trials: Vec<(String, TrialResult)> = if a.one_at_a_time {
        (0..w.vehicles.len())
            .map(|i| {
                let solo = w.only_vehicle(i);
                (format!("{} alone", solo.vehicles[0].name), run_trial(&solo, &model, &mut make(1), config, limits))
            })
            .collect()
    } else {
        vec![("all together".to_string(), run_trial(&w, &model, &mut make(w.vehicles.len()), config, limits))]
    };
    println!(
        "world {}: {} vehicle(s), {} cylinder(s), controller {:?}, {} Hz control / {} Hz physics, limit {} steps",
        w.name,
        w.vehicles.len(),
        w.cylinders.len(),
        a.controller,
        config.control_hz(),
        config.physics_hz(),
        a.max_steps
    );
    println!(
        "{:<18} {:<8} {:<34} {:>13} {:>15} {:>11}",
        "trial", "vehicle", "outcome", "final error", "min clearance", "sharp turns"
    );
    let mut collided = false;
    let mut csv = String::from("trial,vehicle,t_s,x_m,y_m,z_m\n");
    for (label, t) in &trials {
        collided |= t.any_collision();
        for v in &t.vehicles {
            let clear = if v.min_clearance_m.is_finite() { format!("{:.3} m", v.min_clearance_m) } else { "-".into() };
            println!(
                "{:<18} {:<8} {:<34} {:>11.4} m {:>15} {:>11}",
                label,
                v.name,
                v.outcome.to_string(),
                v.final_error_m,
                clear,
                v.sharp_turns
            );
            for (k, p) in v.path_m.iter().enumerate() {
                csv.push_str(&format!(
                    "{label},{},{},{},{},{}\n",
                    v.name,
                    k as f64 * config.control_dt(),
                    p.x,
                    p.y,
                    p.z
                ));
            }
        }
    }
    if let Some(p) = &a.path_csv {
        write_out(Some(p), &csv)?;
    }
    let reached: usize = trials.iter().map(|(_, t)| t.vehicles.iter().filter(|v| v.outcome.is_success()).count()).sum();
    let total: usize = trials.iter().map(|(_, t)| t.vehicles.len()).sum();
    println!("{reached}/{total} reached{}", if collided { "; a vehicle collided" } else { "" });
    Ok(if collided { ExitCode::from(1) } else { ExitCode::SUCCESS })
}

fn vehicle(a: VehicleArgs) -> Result<ExitCode> {
    let q = load_vehicle(&a.vehicle)?;
    let p = q.params();
    let (lo, hi) = p.pwm_rpm_range();
    println!("vehicle {} — {}", p.name, p.description);
    println!(
        "mass {} kg, weight {:.6} N, arm {} m, J = {:?} kg m^2",
        p.body.mass_kg,
        p.weight_n(),
        p.body.arm_length_m,
        p.body.inertia_kg_m2
    );
    println!("hover rpm sqrt(m g / 4 C_T) = {:.1}", p.hover_rpm());
    println!("max rpm (thrust-to-weight {}) = {:.1}", p.rotor.thrust_to_weight, p.max_rpm());
    println!(
        "PWM [{}, {}] -> rpm [{:.1}, {:.1}] (rpm = {} pwm + {})",
        p.motor.pwm_min, p.motor.pwm_max, lo, hi, p.motor.rpm_per_pwm, p.motor.rpm_at_zero_pwm
    );
    println!("hover PWM = {:.1}", p.rpm_to_pwm(p.hover_rpm()));
    println!("motor time constant T_m = {} s", p.motor.time_constant_s);
    println!("mixer, Eq. (5): rows f, tau_roll, tau_pitch, tau_yaw; columns Omega_1^2..Omega_4^2 (rpm^2)");
    let m = q.mixer().matrix();
    for r in 0..4 {
        println!("  [{:>12.4e} {:>12.4e} {:>12.4e} {:>12.4e}]", m[(r, 0)], m[(r, 1)], m[(r, 2)], m[(r, 3)]);
    }
    Ok(ExitCode::SUCCESS)
}
