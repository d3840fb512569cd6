//! The offline subcommands: `world` (a seeded world file), `replay-motors` (an open-loop
//! motor schedule), `run` (a world flown in-process) and `vehicle` (a vehicle file's numbers).

use super::common::{
    ApfArgs, ControllerArg, OPEN_CROSSING, RateArgs, RealismArgs, ScenarioArgs, ScenarioKind, VehicleOpt, read_world,
    write_out,
};
use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use fieldpilot::control::{Controller, Se3Controller};
use fieldpilot::sim::replay::{InitialState, OutputFrame, Schedule, replay, to_csv};
use fieldpilot::sim::{TrialLimits, TrialResult, TrialSetup, run_trial_with};
use fieldpilot::world::World;
use std::path::PathBuf;
use std::process::ExitCode;

/// `fieldpilot world`: a seeded world of the paper's scenarios.
#[derive(Args, Debug)]
pub(crate) struct WorldArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Number of crossing vehicles K (the paper: 3; its Fig. 8 uses 5 and 6; the swarm: 8).
    #[arg(long)]
    agents: Option<usize>,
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
pub(crate) struct ReplayArgs {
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

#[derive(Args, Debug)]
pub(crate) struct RunArgs {
    /// World file; default the bundled open_crossing world (three vehicles, no cylinders).
    #[arg(long)]
    world: Option<PathBuf>,
    /// Controller for every vehicle.
    #[arg(long, value_enum, default_value_t = ControllerArg::Se3)]
    controller: ControllerArg,
    #[command(flatten)]
    vehicle: VehicleOpt,
    /// Remove the world's static obstacles (cylinders, boxes, prisms) before flying.
    #[arg(long, alias = "without-cylinders")]
    without_obstacles: bool,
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
    #[command(flatten)]
    realism: RealismArgs,
    /// Master seed of the estimate's noise and the gusts (with --estimate, --wind or a world
    /// file's [environment]).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    apf: ApfArgs,
}

#[derive(Args, Debug)]
pub(crate) struct VehicleArgs {
    #[command(flatten)]
    vehicle: VehicleOpt,
}

pub(crate) fn world(a: WorldArgs) -> Result<ExitCode> {
    let w = a.scenario.generate(ScenarioKind::Crossing, 0, a.agents)?;
    write_out(a.out.as_deref(), &w.to_toml_string())?;
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn replay_motors(a: ReplayArgs) -> Result<ExitCode> {
    let model = a.vehicle.load()?;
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
    let rows = replay(&model, a.rates.config()?, &schedule, init, frame).map_err(anyhow::Error::msg)?;
    write_out(Some(&a.out), &to_csv(&rows, frame))?;
    eprintln!(
        "fieldpilot replay-motors: {} rows ({:.3} s) written to {}",
        rows.len(),
        schedule.end_s(),
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn run(a: RunArgs) -> Result<ExitCode> {
    let model = a.vehicle.load()?;
    let config = a.rates.config()?;
    let mut w = match &a.world {
        Some(p) => read_world(p)?,
        None => World::from_toml_str(OPEN_CROSSING, "bundled open_crossing.toml")?,
    };
    if a.without_obstacles {
        w = w.without_obstacles();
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
    let apf_base = a.apf.params(&fieldpilot::control::DrlCascade::shipped(model.clone()))?;
    if a.controller == ControllerArg::Astar {
        bail!("--controller astar: `run` flies a controller on its own; A* is `fieldpilot plot --controller astar`");
    }
    let make = |n: usize| -> Result<Vec<Box<dyn Controller>>> {
        (0..n)
            .map(|_| -> Result<Box<dyn Controller>> {
                let cascade = fieldpilot::control::DrlCascade::shipped(model.clone());
                Ok(match a.controller {
                    ControllerArg::Se3 => Box::new(Se3Controller::new(model.clone())),
                    ControllerArg::Drl => Box::new(cascade),
                    c => Box::new(fieldpilot::control::ApfDrlController::try_new(
                        cascade,
                        c.avoider()?.params(&apf_base),
                    )?),
                })
            })
            .collect()
    };
    let setup =
        TrialSetup { realism: a.realism.realism(Some(&w))?, realism_seed: a.seed, ..TrialSetup::new(config, limits) };
    let trials: Vec<(String, TrialResult)> = if a.one_at_a_time {
        (0..w.vehicles.len())
            .map(|i| {
                let solo = w.only_vehicle(i);
                Ok((format!("{} alone", solo.vehicles[0].name), run_trial_with(&solo, &model, &mut make(1)?, &setup)))
            })
            .collect::<Result<_>>()?
    } else {
        vec![("all together".to_string(), run_trial_with(&w, &model, &mut make(w.vehicles.len())?, &setup))]
    };
    print_header(&w, &a, &config, &setup);
    let (csv, collided) = print_trials(&trials, config.control_dt());
    if let Some(p) = &a.path_csv {
        write_out(Some(p), &csv)?;
    }
    let reached: usize = trials.iter().map(|(_, t)| t.vehicles.iter().filter(|v| v.outcome.is_success()).count()).sum();
    let total: usize = trials.iter().map(|(_, t)| t.vehicles.len()).sum();
    println!("{reached}/{total} reached{}", if collided { "; a vehicle collided" } else { "" });
    Ok(if collided { ExitCode::from(1) } else { ExitCode::SUCCESS })
}

/// The run's first line: the world, the controller, the rates, the conditions.
fn print_header(w: &World, a: &RunArgs, config: &fieldpilot::sim::SimConfig, setup: &TrialSetup) {
    println!(
        "world {}: {} vehicle(s), {} cylinder(s), {} box(es), {} prism(s), controller {}, {} Hz control / {} Hz physics, limit {} steps{}",
        w.name,
        w.vehicles.len(),
        w.cylinders.len(),
        w.boxes.len(),
        w.prisms.len(),
        a.controller.name(),
        config.control_hz(),
        config.physics_hz(),
        a.max_steps,
        if setup.realism.is_off() {
            String::new()
        } else {
            format!("; {} (seed {})", setup.realism.describe(), a.seed)
        }
    );
}

/// One line per vehicle of every trial; the paths as CSV, and whether any collided.
fn print_trials(trials: &[(String, TrialResult)], dt: f64) -> (String, bool) {
    println!(
        "{:<18} {:<8} {:<34} {:>13} {:>15} {:>11}",
        "trial", "vehicle", "outcome", "final error", "min clearance", "sharp turns"
    );
    let mut collided = false;
    let mut csv = String::from("trial,vehicle,t_s,x_m,y_m,z_m\n");
    for (label, t) in trials {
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
                csv.push_str(&format!("{label},{},{},{},{},{}\n", v.name, k as f64 * dt, p.x, p.y, p.z));
            }
        }
    }
    (csv, collided)
}

pub(crate) fn vehicle(a: VehicleArgs) -> Result<ExitCode> {
    let q = a.vehicle.load()?;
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
