//! `fieldpilot`: the command-line front end. Thin: parse arguments, call the library,
//! print. All behaviour lives in the `fieldpilot` library crate.

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand, ValueEnum};
use fieldpilot::control::{Controller, Se3Controller};
use fieldpilot::sim::replay::{InitialState, OutputFrame, Schedule, replay, to_csv};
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
/// otherwise.
#[derive(Parser, Debug)]
#[command(name = "fieldpilot", version, about, long_about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Bundled quadrotor simulator that looks like PX4 SITL over MAVLink/UDP (real time or lockstep).
    Sim(SimArgs),
    /// Companion-computer bridge: proximity in, APF + DRL, setpoints out, to a goal.
    Bridge(BridgeArgs),
    /// Train the three TD3 motion controllers (paper §4.1, Table 1) and write policy files.
    Train(TrainArgs),
    /// The paper's experiments (Tables 2-7, `--table K`) and `eval controllers`.
    Eval(EvalArgs),
    /// Top view SVG of one trial (cylinders, paths, targets, collisions), like the paper's Figs. 7, 10, 11.
    Plot(PlotArgs),
    /// Simulator and one bridge per vehicle on loopback UDP in lockstep: the paper's crossing, one command.
    Fly(FlyArgs),
    /// Write a world file: a seeded scenario generator from the paper.
    World(WorldArgs),
    /// Fly an open-loop motor schedule and write the trajectory (model checking).
    ReplayMotors(ReplayArgs),
    /// Fly a world in-process with a controller and print each vehicle's outcome.
    Run(RunArgs),
    /// Print a vehicle file's derived numbers (hover rpm, ranges, Eq. 5 mixer).
    Vehicle(VehicleArgs),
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
    /// The paper's DRL cascade with the shipped policies (isotropic frame), no avoidance.
    Drl,
    /// APF + DRL, the paper's controller 1 (full method).
    Apf1,
    /// APF + DRL, controller 2 (no radial cancellation, Eq. 24 off).
    Apf2,
    /// APF + DRL, controller 3 (no velocity terms).
    Apf3,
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
    #[command(flatten)]
    apf: ApfArgs,
}

/// APF parameters for the apf1/apf2/apf3 controllers (defaults: the paper's §5.2).
#[derive(Args, Debug)]
struct ApfArgs {
    /// λ of Eq. (23).
    #[arg(long, default_value_t = 0.18)]
    lambda: f64,
    /// Sensing range d (m).
    #[arg(long, default_value_t = 2.0)]
    sensing_range: f64,
    /// Clipping bound d_c (m).
    #[arg(long, default_value_t = 0.5)]
    clip: f64,
    /// v̄, the test-time velocity bound (m/s).
    #[arg(long, default_value_t = 2.0)]
    v_bar: f64,
    /// ṽ of Eq. (18) (m/s): the paper's 1.5. `--v-tilde measured` uses the shipped network's
    /// own natural velocity at e_rad = d_c (0.59 m/s; see the README for both).
    #[arg(long, default_value = "1.5")]
    v_tilde: String,
    /// Target velocity (Eq. 22) by the analytic Hessian instead of the paper's time difference.
    #[arg(long)]
    hessian: bool,
    /// Beyond the paper: damp the repulsion within this distance of the target (m; 0 = off).
    #[arg(long, default_value_t = 0.0)]
    gnron_radius: f64,
    /// Beyond the paper: vortex gain (0 = off).
    #[arg(long, default_value_t = 0.0)]
    vortex: f64,
}

#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
struct EvalArgs {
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
    /// Table to run: 2 (also gives 3 and 7), 4, 5, 6, or `extras` (beyond the paper);
    /// repeatable; default 2, 4, 5 and 6.
    #[arg(long = "table")]
    tables: Vec<String>,
    /// Trials per cell; the paper's protocol is 1000.
    #[arg(long, default_value_t = 100)]
    trials: usize,
    /// Master seed of the worlds (trial k of every cell flies the same world).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Table 2 only: this environment, as D_MIN,N (repeatable); default the paper's four.
    #[arg(long = "env", value_name = "D_MIN,N")]
    envs: Vec<String>,
    /// Tables 2 and 4 only: these controllers (1, 2, 3; repeatable); default all three.
    #[arg(long = "controller")]
    controllers: Vec<usize>,
    /// Write <table>.md, <table>_trials.csv, <table>_trials.jsonl and <table>_scr.svg here;
    /// the JSON lines grow trial by trial while the run goes.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue an interrupted run: keep the trials already in <out>/<table>_trials.jsonl and
    /// run only the missing ones (same options and seed required).
    #[arg(long, requires = "out")]
    resume: bool,
    #[command(flatten)]
    apf: ApfArgs,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum InnerLoopArg {
    /// The paper's DRL cascade.
    Drl,
    /// SE(3) geometric control.
    Se3,
}

/// `fieldpilot sim`: N vehicles as PX4-like MAVLink systems over UDP.
#[derive(Args, Debug)]
struct SimArgs {
    /// World file (default: the bundled open_crossing world, three vehicles, no cylinders).
    #[arg(long)]
    world: Option<PathBuf>,
    /// Generate the world instead: one of the paper's scenarios (with --dmin/--n/--seed).
    #[arg(long, value_enum)]
    scenario: Option<ScenarioKind>,
    /// Scenario d_min (m).
    #[arg(long, default_value_t = 0.7)]
    dmin: f64,
    /// Scenario cylinder count.
    #[arg(long, default_value_t = 12)]
    n: usize,
    /// Master seed (generated world, sensor noise).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Number of vehicles: the world's first N, or extra ones 2 m apart east of the last.
    #[arg(long)]
    vehicles: Option<usize>,
    /// Lockstep: a tick waits until every vehicle in OFFBOARD has sent a setpoint stamped
    /// with the current time_boot_ms (or the lockstep timeout passes).
    #[arg(long)]
    lockstep: bool,
    /// Simulated seconds per wall second (0 = as fast as possible).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Lockstep timeout (ms).
    #[arg(long, default_value_t = 500)]
    lockstep_timeout_ms: u64,
    /// Lockstep: while a setpoint is owed, re-send the tick's state every this many ms of
    /// wall time (a lost datagram then costs this, not the timeout; 0 = never).
    #[arg(long, default_value_t = 20)]
    lockstep_resend_ms: u64,
    /// Stop after this many simulated seconds.
    #[arg(long)]
    duration: Option<f64>,
    /// Address to bind (loopback unless told otherwise).
    #[arg(long, default_value = "127.0.0.1")]
    bind: std::net::IpAddr,
    /// Address of the default partners.
    #[arg(long, default_value = "127.0.0.1")]
    remote_ip: std::net::IpAddr,
    /// Onboard link local port of vehicle 1 (+i for vehicle i+1; 0 = ephemeral).
    #[arg(long, default_value_t = 14580)]
    onboard_port: u16,
    /// Onboard link remote port of vehicle 1 (+i), where MAVSDK/the bridge listen.
    #[arg(long, default_value_t = 14540)]
    onboard_remote: u16,
    /// GCS link local port of vehicle 1 (+i; 0 = ephemeral).
    #[arg(long, default_value_t = 18570)]
    gcs_port: u16,
    /// GCS link remote port (every vehicle), where QGroundControl listens.
    #[arg(long, default_value_t = 14550)]
    gcs_remote: u16,
    /// Geodetic position of the world origin, LAT,LON,ALT_AMSL (default PX4 SITL's home).
    #[arg(long, value_name = "LAT,LON,ALT")]
    home: Option<String>,
    /// Controller of the sim's own modes (takeoff, hold, mission, land, RTL).
    #[arg(long, value_enum, default_value_t = InnerLoopArg::Drl)]
    controller: InnerLoopArg,
    /// Start the vehicles in the air at their world start poses, armed, in Hold (the
    /// paper's experiments), instead of landed and disarmed.
    #[arg(long)]
    start_in_air: bool,
    /// Record every link to this tlog (readable by pymavlink's mavlogdump).
    #[arg(long)]
    tlog: Option<PathBuf>,
    /// MAVLink 2 signing on the GCS links with the key in this file (64 hex digits, or a
    /// passphrase whose SHA-256 is the key, as MAVProxy's `signing setup`): everything sent
    /// there is signed, and unsigned or badly signed frames from the ground are dropped.
    #[arg(long, value_name = "FILE")]
    signing_key: Option<PathBuf>,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum OutputArg {
    /// SET_ATTITUDE_TARGET (attitude + normalised thrust): PX4 OFFBOARD, ArduPilot GUIDED.
    Attitude,
    /// FIELDPILOT_MOTOR_SETPOINT: per-motor commands, the whole cascade in the bridge.
    Actuators,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum SensorArg {
    /// OBSTACLE_DISTANCE_3D closest points (the paper's ideal sensor).
    Closest,
    /// The OBSTACLE_DISTANCE 72-sector scan, clustered.
    Scan,
}

/// Options shared by `bridge` and `fly`.
#[derive(Args, Debug)]
struct BridgeOpts {
    /// The paper's controller variant 1, 2 or 3.
    #[arg(long, default_value_t = 1)]
    variant: usize,
    /// What to send.
    #[arg(long, value_enum, default_value_t = OutputArg::Attitude)]
    output: OutputArg,
    /// Where obstacles come from.
    #[arg(long, value_enum, default_value_t = SensorArg::Closest)]
    sensor: SensorArg,
    #[command(flatten)]
    apf: ApfArgs,
}

/// `fieldpilot bridge`: one vehicle's companion computer.
#[derive(Args, Debug)]
struct BridgeArgs {
    /// The autopilot: udpin://IP:PORT (PX4 SITL's onboard link sends to 14540) or udpout://IP:PORT.
    #[arg(long, default_value = "udpin://127.0.0.1:14540")]
    autopilot: String,
    /// System id of the vehicle.
    #[arg(long, default_value_t = 1)]
    sysid: u8,
    /// The bridge's component id (MAV_COMP_ID_OBSTACLE_AVOIDANCE = 196, ONBOARD_COMPUTER = 191).
    #[arg(long, default_value_t = 196)]
    compid: u8,
    /// Fly to this point of the autopilot's local frame, NORTH,EAST,DOWN (m); without it the
    /// bridge waits for SET_POSITION_TARGET_LOCAL_NED addressed to its component.
    #[arg(long, value_name = "N,E,D", allow_hyphen_values = true)]
    goto: Option<String>,
    /// Stop after this many seconds (wall clock).
    #[arg(long)]
    duration: Option<f64>,
    /// Settings from a TOML file ([apf] and [bridge] tables; see the README); command-line
    /// APF options apply first, the file after.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Treat other vehicles seen in telemetry (GLOBAL_POSITION_INT of other system ids) as
    /// obstacles of this radius (m) when the proximity sensor does not see them; 0 = off.
    #[arg(long, default_value_t = 0.0)]
    peers: f64,
    /// Also take over (download and fly with avoidance) when the autopilot enters AUTO.MISSION;
    /// MAV_CMD_MISSION_START addressed to the bridge's component always does.
    #[arg(long)]
    take_over_missions: bool,
    #[command(flatten)]
    opts: BridgeOpts,
}

/// `fieldpilot fly`: the whole system in one process.
#[derive(Args, Debug)]
struct FlyArgs {
    /// World file (default: the paper's crossing, generated with --dmin/--n/--seed).
    #[arg(long)]
    world: Option<PathBuf>,
    /// Crossing d_min (m).
    #[arg(long, default_value_t = 0.7)]
    dmin: f64,
    /// Crossing cylinder count.
    #[arg(long, default_value_t = 12)]
    n: usize,
    /// World seed (2: a (0.7, 12) forest all three vehicles cross; see the README).
    #[arg(long, default_value_t = 2)]
    seed: u64,
    /// Give up after this much simulated time (s; the paper: 60).
    #[arg(long, default_value_t = 60.0)]
    max_time: f64,
    /// Output directory for fly.svg and fly.tlog.
    #[arg(long, default_value = "fly-out")]
    out: PathBuf,
    /// Soak: every vehicle flies back and forth between its start and its target (a new goal
    /// sent to its bridge over MAVLink at each end) until --max-time, with no tlog and no
    /// track kept, and the process's memory (VmRSS) is printed every 10 simulated minutes.
    #[arg(long)]
    patrol: bool,
    #[command(flatten)]
    opts: BridgeOpts,
}

/// This process's resident memory (KiB), from /proc/self/status (Linux; None elsewhere).
fn rss_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn bridge_config(o: &BridgeOpts, sysid: u8, compid: u8) -> Result<fieldpilot::bridge::BridgeConfig> {
    use fieldpilot::bridge::{BridgeConfig, ObstacleSource, Output};
    let model = Quadrotor::new(VehicleParams::cf2x());
    let base = apf_params(&o.apf, &fieldpilot::control::DrlCascade::shipped(model))?;
    let variant = fieldpilot::eval::tables::variant_of(o.variant)
        .ok_or_else(|| anyhow::anyhow!("--variant {}: the paper's controllers are 1, 2 and 3", o.variant))?;
    let mut c = BridgeConfig::new(sysid);
    c.component_id = compid;
    c.apf = fieldpilot::control::apf::ApfParams { variant, ..base };
    c.output = match o.output {
        OutputArg::Attitude => Output::Attitude,
        OutputArg::Actuators => Output::Actuators,
    };
    c.obstacles = match o.sensor {
        SensorArg::Closest => ObstacleSource::Closest3d,
        SensorArg::Scan => ObstacleSource::Scan,
    };
    c.validate()?;
    Ok(c)
}

/// `fieldpilot plot`: one trial, flown in-process, drawn from above.
#[derive(Args, Debug)]
struct PlotArgs {
    /// Which of the paper's scenarios (ignored with --world).
    #[arg(long, value_enum, default_value_t = ScenarioKind::Crossing)]
    scenario: ScenarioKind,
    /// Crossing: minimum surface gap d_min (m).
    #[arg(long, default_value_t = 0.7)]
    dmin: f64,
    /// Crossing: number of cylinders N.
    #[arg(long, default_value_t = 12)]
    n: usize,
    /// World seed, as `fieldpilot world --seed` and the `world_seed` column of eval's CSV.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Fly this world file instead of a generated one.
    #[arg(long)]
    world: Option<PathBuf>,
    /// Controller: 1, 2, 3 (the paper's APF + DRL variants) or `astar` (A* + SE(3)).
    #[arg(long, default_value = "1")]
    controller: String,
    /// Feed the controllers the clustered 72-sector scan instead of ideal proximity.
    #[arg(long)]
    scan: bool,
    /// Output SVG (default trial.svg).
    #[arg(long, default_value = "trial.svg")]
    out: PathBuf,
    #[command(flatten)]
    apf: ApfArgs,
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

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum TrainWhich {
    /// The angular network α_a (pitch prototype).
    Angular,
    /// The vertical network α_v.
    Vertical,
    /// The horizontal network α_h (flies through the angular and vertical networks of --policies).
    Horizontal,
}

#[derive(Args, Debug)]
struct TrainArgs {
    /// Master seed; the same seeds give bit-identical policy files on the same machine.
    /// The shipped policies come from `--seed 1 --angular-seed 3` (see README).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Seed of the angular network only (default: --seed).
    #[arg(long)]
    angular_seed: Option<u64>,
    /// Seed of the vertical network only (default: --seed).
    #[arg(long)]
    vertical_seed: Option<u64>,
    /// Seed of the horizontal network only (default: --seed).
    #[arg(long)]
    horizontal_seed: Option<u64>,
    /// Episodes per controller (the paper: 200).
    #[arg(long, default_value_t = 200)]
    episodes: usize,
    /// Output directory for the policy files, learning curve CSV and SVG.
    #[arg(long, default_value = "train-out")]
    out: PathBuf,
    /// Train only one controller.
    #[arg(long, value_enum)]
    only: Option<TrainWhich>,
    /// Directory with angular.toml and vertical.toml for `--only horizontal` (default: the shipped ones).
    #[arg(long)]
    policies: Option<PathBuf>,
    #[command(flatten)]
    vehicle: VehicleOpt,
    /// Print a line every N episodes (0 = only the summary).
    #[arg(long, default_value_t = 1)]
    print_every: usize,
    /// Uniformly random actions for this many steps before the actor acts (default: the Td3Config default).
    #[arg(long)]
    random_steps: Option<usize>,
    /// Exploration noise σ on the actor's action, for every network (default: 0.1, and 0.2 for the horizontal one).
    #[arg(long)]
    exploration_noise: Option<f32>,
    /// Adam learning rate (the paper: 1e-3).
    #[arg(long)]
    learning_rate: Option<f32>,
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
        Command::Sim(a) => sim(a),
        Command::Bridge(a) => bridge(a),
        Command::Train(a) => train(a),
        Command::Eval(a) => match a.what {
            Some(EvalWhat::Controllers(c)) => eval_controllers(c),
            None => eval_tables(a.tables),
        },
        Command::Plot(a) => plot(a),
        Command::Fly(a) => fly(a),
        Command::World(a) => world(a),
        Command::ReplayMotors(a) => replay_motors(a),
        Command::Run(a) => run(a),
        Command::Vehicle(a) => vehicle(a),
    }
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
    let apf_base = apf_params(&a.apf, &fieldpilot::control::DrlCascade::shipped(model.clone()))?;
    let make = |n: usize| -> Vec<Box<dyn Controller>> {
        (0..n)
            .map(|_| match a.controller {
                ControllerKind::Se3 => Box::new(Se3Controller::new(model.clone())) as Box<dyn Controller>,
                ControllerKind::Drl => {
                    Box::new(fieldpilot::control::DrlCascade::shipped(model.clone())) as Box<dyn Controller>
                }
                ControllerKind::Apf1 | ControllerKind::Apf2 | ControllerKind::Apf3 => {
                    use fieldpilot::control::apf::{ApfParams, ApfVariant};
                    let variant = match a.controller {
                        ControllerKind::Apf1 => ApfVariant::Full,
                        ControllerKind::Apf2 => ApfVariant::NoRadialCancellation,
                        _ => ApfVariant::NoVelocity,
                    };
                    let cascade = fieldpilot::control::DrlCascade::shipped(model.clone());
                    let params = ApfParams { variant, ..apf_base };
                    match fieldpilot::control::ApfDrlController::try_new(cascade, params) {
                        Ok(c) => Box::new(c) as Box<dyn Controller>,
                        Err(e) => {
                            eprintln!("fieldpilot run: {e}");
                            std::process::exit(1);
                        }
                    }
                }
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

fn train(a: TrainArgs) -> Result<ExitCode> {
    use fieldpilot::control::DrlPolicies;
    use fieldpilot::eval::plot::{Series, line_chart};
    use fieldpilot::train::{EpisodeLog, TrainConfig, Trained, train_angular, train_horizontal, train_vertical};
    use std::time::Instant;

    let model = load_vehicle(&a.vehicle)?;
    if a.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let mut cfg = TrainConfig {
        episodes: a.episodes,
        seed: a.seed,
        seed_overrides: [a.angular_seed, a.vertical_seed, a.horizontal_seed],
        ..TrainConfig::default()
    };
    if let Some(v) = a.random_steps {
        cfg.td3.random_steps = v;
    }
    if let Some(v) = a.exploration_noise {
        cfg.td3.exploration_noise = v;
        cfg.horizontal_exploration_noise = v;
    }
    if let Some(v) = a.learning_rate {
        cfg.td3.learning_rate = v;
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let start = Instant::now();
    let every = a.print_every;
    let print = move |l: &EpisodeLog| {
        if every > 0 && (l.episode.is_multiple_of(every) || l.episode == 1) {
            let secs = start.elapsed().as_secs_f64();
            eprintln!(
                "{:<10} episode {:>4}  return {:>8.4}  final |e| {:>8.4}  critic loss {:>10.3e}  {:>6} steps  {:>7.1} s",
                l.controller.name(),
                l.episode,
                l.episode_return,
                l.final_abs_error,
                l.critic_loss,
                l.total_steps,
                secs
            );
        }
    };
    let timed = |f: &dyn Fn() -> Trained| {
        let t = Instant::now();
        let r = f();
        (r, t.elapsed().as_secs_f64())
    };
    let mut results: Vec<(Trained, f64)> = Vec::new();
    let which = a.only;
    if which.is_none() || which == Some(TrainWhich::Angular) || which == Some(TrainWhich::Vertical) {
        let (ang, ver) = std::thread::scope(|sc| {
            let h = (which != Some(TrainWhich::Vertical))
                .then(|| sc.spawn(|| timed(&|| train_angular(&model, &cfg, &mut |l| print(l)))));
            let v = (which != Some(TrainWhich::Angular))
                .then(|| timed(&|| train_vertical(&model, &cfg, &mut |l| print(l))));
            (h.map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e))), v)
        });
        results.extend(ang);
        results.extend(ver);
    }
    if which.is_none() || which == Some(TrainWhich::Horizontal) {
        let (angular, vertical) = match (
            results.iter().find(|r| r.0.kind.name() == "angular"),
            results.iter().find(|r| r.0.kind.name() == "vertical"),
        ) {
            (Some(an), Some(ve)) => (an.0.actor.clone(), ve.0.actor.clone()),
            _ => match &a.policies {
                Some(d) => (
                    fieldpilot::control::drl::load_policy(d, "angular", 2)?,
                    fieldpilot::control::drl::load_policy(d, "vertical", 2)?,
                ),
                None => {
                    let p = DrlPolicies::shipped();
                    (p.angular, p.vertical)
                }
            },
        };
        results.push(timed(&|| train_horizontal(&model, &angular, &vertical, &cfg, &mut |l| print(l))));
    }
    let mut command = format!("fieldpilot train --seed {} --episodes {}", a.seed, a.episodes);
    for (flag, v) in [("angular", a.angular_seed), ("vertical", a.vertical_seed), ("horizontal", a.horizontal_seed)] {
        if let Some(v) = v {
            command.push_str(&format!(" --{flag}-seed {v}"));
        }
    }
    if let Some(w) = which {
        command.push_str(&format!(" --only {}", format!("{w:?}").to_lowercase()));
    }
    for (flag, v) in [
        ("random-steps", a.random_steps.map(|v| v.to_string())),
        ("exploration-noise", a.exploration_noise.map(|v| v.to_string())),
        ("learning-rate", a.learning_rate.map(|v| v.to_string())),
    ] {
        if let Some(v) = v {
            command.push_str(&format!(" --{flag} {v}"));
        }
    }
    let mut csv = String::from("controller,episode,return,final_abs_error,critic_loss,total_steps\n");
    let mut panels = Vec::new();
    println!(
        "{:<10} {:>9} {:>10} {:>10} {:>12} {:>13} {:>13}",
        "network", "episodes", "env steps", "updates", "wall time", "env steps/s", "updates/s"
    );
    for (t, secs) in &results {
        let steps = t.env_steps / t.log.len().max(1);
        let file = t.policy_file(&cfg, &model.params().name, steps, &command);
        let path = a.out.join(format!("{}.toml", t.kind.name()));
        std::fs::write(&path, file.to_toml_string()).with_context(|| format!("cannot write {}", path.display()))?;
        for l in &t.log {
            csv.push_str(&format!(
                "{},{},{},{},{},{}\n",
                t.kind.name(),
                l.episode,
                l.episode_return,
                l.final_abs_error,
                l.critic_loss,
                l.total_steps
            ));
        }
        panels.push((
            format!("{} network", t.kind.name()),
            vec![
                Series {
                    name: "return".into(),
                    points: t.log.iter().map(|l| (l.episode as f64, l.episode_return)).collect(),
                },
                Series {
                    name: "final |e|".into(),
                    points: t.log.iter().map(|l| (l.episode as f64, l.final_abs_error)).collect(),
                },
            ],
        ));
        println!(
            "{:<10} {:>9} {:>10} {:>10} {:>10.1} s {:>13.0} {:>13.0}",
            t.kind.name(),
            t.log.len(),
            t.env_steps,
            t.updates,
            secs,
            t.env_steps as f64 / secs,
            t.updates as f64 / secs
        );
    }
    std::fs::write(a.out.join("learning_curve.csv"), csv)?;
    std::fs::write(
        a.out.join("learning_curve.svg"),
        line_chart("fieldpilot train: learning curves", "episode", "return / final |e|", &panels),
    )?;
    println!(
        "total wall time {:.1} s; policies, learning_curve.csv and learning_curve.svg in {}",
        start.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

fn eval_controllers(a: ControllersArgs) -> Result<ExitCode> {
    use fieldpilot::control::{DrlCascade, DrlPolicies};
    let model = load_vehicle(&a.vehicle)?;
    let policies = match &a.policies {
        Some(d) => DrlPolicies::from_dir(d)?,
        None => DrlPolicies::shipped(),
    };
    let drl = DrlCascade::new(model.clone(), policies);
    let report = fieldpilot::eval::controllers::run(&model, &drl, a.seed, a.steps, a.flights);
    let md = report.to_markdown();
    print!("{md}");
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        std::fs::write(dir.join("controllers.md"), &md)?;
        std::fs::write(dir.join("controllers.json"), report.to_json())?;
    }
    Ok(ExitCode::SUCCESS)
}

/// APF parameters from the command line.
fn apf_params(ap: &ApfArgs, cascade: &fieldpilot::control::DrlCascade) -> Result<fieldpilot::control::apf::ApfParams> {
    use fieldpilot::control::apf::{ApfParams, TargetVelocityMethod};
    let v_tilde_mps = if ap.v_tilde == "measured" {
        fieldpilot::control::natural_velocity(cascade, ap.clip)
            .ok_or_else(|| anyhow::anyhow!("--v-tilde measured: the network never decelerates at d_c = {}", ap.clip))?
    } else {
        ap.v_tilde.parse::<f64>().with_context(|| format!("--v-tilde {}: expected m/s or `measured`", ap.v_tilde))?
    };
    let p = ApfParams {
        lambda: ap.lambda,
        sensing_range_m: ap.sensing_range,
        clip_m: ap.clip,
        v_bar_mps: ap.v_bar,
        v_tilde_mps,
        target_velocity: if ap.hessian { TargetVelocityMethod::Hessian } else { TargetVelocityMethod::TimeDifference },
        gnron_radius_m: ap.gnron_radius,
        vortex_gain: ap.vortex,
        ..ApfParams::default()
    };
    p.validate()?;
    Ok(p)
}

fn eval_tables(a: TablesArgs) -> Result<ExitCode> {
    use fieldpilot::eval::experiment::{Experiment, summarize, to_csv, to_jsonl};
    use fieldpilot::eval::tables::{Table, cells, markdown, variant_of};
    let model = Quadrotor::new(VehicleParams::cf2x());
    let cascade = fieldpilot::control::DrlCascade::shipped(model.clone());
    let base = apf_params(&a.apf, &cascade)?;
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
        .map(|&k| {
            variant_of(k).ok_or_else(|| anyhow::anyhow!("--controller {k}: the paper's controllers are 1, 2 and 3"))
        })
        .collect::<Result<Vec<_>>>()?;
    let names =
        if a.tables.is_empty() { vec!["2".into(), "4".into(), "5".into(), "6".into()] } else { a.tables.clone() };
    let mut tables: Vec<Table> = Vec::new();
    for t in &names {
        let t = Table::parse(t).ok_or_else(|| anyhow::anyhow!("--table {t}: expected 2, 3, 4, 5, 6, 7 or extras"))?;
        if !tables.contains(&t) {
            tables.push(t);
        }
    }
    let threads = a.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1);
    for table in tables {
        let e = Experiment { cells: cells(table, &base, &envs, &variants), trials: a.trials, seed: a.seed, threads };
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
                    let (done, bad) = fieldpilot::eval::experiment::read_jsonl(&e, &text);
                    eprintln!(
                        "fieldpilot eval {name}: resuming, {} trials done, {bad} unreadable line(s) skipped",
                        done.len()
                    );
                    done
                } else {
                    Vec::new()
                };
                // Rewrite what is kept (drops a torn last line), then append.
                let mut f = std::fs::File::create(&path).with_context(|| format!("cannot write {}", path.display()))?;
                for r in &done {
                    writeln!(f, "{}", fieldpilot::eval::experiment::to_jsonl_line(&e, r))?;
                }
                f.flush()?;
                (done, Some(std::sync::Mutex::new(f)))
            }
            None => (Vec::new(), None),
        };
        let write_err = std::sync::Mutex::new(None::<std::io::Error>);
        let on_record = |r: &fieldpilot::eval::experiment::TrialRecord| {
            if let Some(m) = &sink {
                let mut f = m.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                let line = fieldpilot::eval::experiment::to_jsonl_line(&e, r);
                if let Err(err) = writeln!(f, "{line}").and_then(|()| f.flush()) {
                    *write_err.lock().unwrap_or_else(std::sync::PoisonError::into_inner) = Some(err);
                }
            }
        };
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
        if let Some(err) = write_err.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner) {
            bail!("writing the trial records failed: {err}");
        }
        let failed = records.iter().filter(|r| r.error.is_some()).count();
        if failed > 0 {
            eprintln!(
                "fieldpilot eval {name}: {failed} trial(s) panicked; they are in the JSON lines with their message"
            );
        }
        let md = markdown(table, &e, &records);
        let elapsed = start.elapsed().as_secs_f64();
        print!("{md}");
        println!("\n{total} trials in {elapsed:.1} s on {threads} thread(s)\n");
        if let Some(dir) = &a.out {
            std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
            let cmd = format!(
                "fieldpilot eval --table {} --trials {} --seed {}{}",
                if table == Table::Extras { "extras" } else { &name[5..] },
                a.trials,
                a.seed,
                if a.envs.is_empty() && a.controllers.is_empty() {
                    ""
                } else {
                    " (restricted: see --env/--controller)"
                }
            );
            let doc =
                format!("<!-- made by `{cmd}`; {total} trials in {elapsed:.1} s on {threads} thread(s) -->\n{md}");
            std::fs::write(dir.join(format!("{name}.md")), doc)?;
            std::fs::write(dir.join(format!("{name}_trials.csv")), to_csv(&e, &records))?;
            // The complete, ordered file (written beside, then renamed over the incremental one).
            let tmp = dir.join(format!("{name}_trials.jsonl.tmp"));
            std::fs::write(&tmp, to_jsonl(&e, &records))?;
            std::fs::rename(&tmp, dir.join(format!("{name}_trials.jsonl")))?;
            let sums: Vec<_> = (0..e.cells.len()).map(|i| summarize(&records, i)).collect();
            let groups: Vec<String> = e.cells.iter().map(|c| c.label.clone()).collect();
            let svg = fieldpilot::eval::plot::bar_chart(
                &format!("{name}: success rate per vehicle ({} trials per cell)", e.trials),
                "SCR",
                &groups,
                &[("SCR".into(), sums.iter().map(|m| m.scr()).collect())],
            );
            std::fs::write(dir.join(format!("{name}_scr.svg")), svg)?;
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn plot(a: PlotArgs) -> Result<ExitCode> {
    use fieldpilot::eval::experiment::{Cell, Method, Scenario, SensorChoice, fly};
    use fieldpilot::eval::plot::{Track, top_view};
    use fieldpilot::eval::tables::variant_of;
    use fieldpilot::sim::Outcome;
    let model = Quadrotor::new(VehicleParams::cf2x());
    let cascade = fieldpilot::control::DrlCascade::shipped(model.clone());
    let base = apf_params(&a.apf, &cascade)?;
    let scenario = match a.scenario {
        ScenarioKind::Crossing => Scenario::Crossing { d_min_m: a.dmin, n: a.n },
        ScenarioKind::Trap => Scenario::Trap,
        ScenarioKind::Single => Scenario::Single,
    };
    let world = match &a.world {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
            World::from_toml_str(&text, &p.display().to_string())?
        }
        None => scenario.world(a.seed)?,
    };
    let method = if a.controller == "astar" {
        Method::AstarSe3(fieldpilot::eval::astar::PlannerParams::default())
    } else {
        let k: usize = a
            .controller
            .parse()
            .map_err(|_| anyhow::anyhow!("--controller {}: expected 1, 2, 3 or astar", a.controller))?;
        let variant = variant_of(k).ok_or_else(|| anyhow::anyhow!("--controller {k}: expected 1, 2, 3 or astar"))?;
        Method::Apf(fieldpilot::control::apf::ApfParams { variant, ..base })
    };
    let sensor = if a.scan { SensorChoice::Scan { noise_std_m: 0.0 } } else { SensorChoice::Ideal };
    let cell = Cell { label: a.controller.clone(), scenario, method, sensor, max_steps: 3000 };
    let Some(r) = fly(&model, &cascade, &cell, &world, a.seed) else {
        bail!("A* found no path in this world");
    };
    let dt = SimConfig::default().control_dt();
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
    let circles: Vec<(f64, f64, f64)> = world.cylinders.iter().map(|c| (c.x_m, c.y_m, c.radius_m)).collect();
    let title = format!("{} — controller {}{}", world.name, a.controller, if a.scan { ", scan" } else { "" });
    std::fs::write(&a.out, top_view(&title, &circles, &tracks))
        .with_context(|| format!("cannot write {}", a.out.display()))?;
    for v in &r.vehicles {
        println!("{}: {} (min clearance {:.3} m, {} sharp turns)", v.name, v.outcome, v.min_clearance_m, v.sharp_turns);
    }
    println!("wrote {}", a.out.display());
    Ok(if r.any_collision() { ExitCode::from(3) } else { ExitCode::SUCCESS })
}

fn sim_world(a: &SimArgs) -> Result<World> {
    let mut w = match (&a.world, a.scenario) {
        (Some(_), Some(_)) => bail!("--world and --scenario are exclusive"),
        (Some(p), None) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
            World::from_toml_str(&text, &p.display().to_string())?
        }
        (None, Some(k)) => {
            use fieldpilot::eval::experiment::Scenario;
            match k {
                ScenarioKind::Crossing => Scenario::Crossing { d_min_m: a.dmin, n: a.n },
                ScenarioKind::Trap => Scenario::Trap,
                ScenarioKind::Single => Scenario::Single,
            }
            .world(a.seed)?
        }
        (None, None) => World::from_toml_str(OPEN_CROSSING, "bundled open_crossing.toml")?,
    };
    if let Some(n) = a.vehicles {
        if n == 0 || n > 254 {
            bail!("--vehicles must be 1 to 254");
        }
        w.vehicles.truncate(n);
        while w.vehicles.len() < n {
            let k = w.vehicles.len();
            let last = w.vehicles.last().map_or([0.0, 0.0, 2.5], |v| v.start_m);
            w.vehicles.push(fieldpilot::world::VehicleSpec {
                name: format!("uav{k}"),
                start_m: [last[0] + 2.0, last[1], last[2]],
                start_yaw_rad: 0.0,
                target_m: [last[0] + 2.0, last[1], last[2]],
                target_yaw_rad: 0.0,
            });
        }
    }
    if w.vehicles.is_empty() {
        bail!("the world has no vehicles");
    }
    Ok(w)
}

fn sim(a: SimArgs) -> Result<ExitCode> {
    use fieldpilot::link::sim_server::{ServerConfig, run};
    use fieldpilot::mission::Geo;
    use fieldpilot::sitl::{InnerLoop, Sitl, SitlConfig};
    if !(a.speed.is_finite() && a.speed >= 0.0) {
        bail!("--speed must be >= 0 (0 = as fast as possible)");
    }
    if a.speed == 0.0 && !a.lockstep {
        bail!("--speed 0 (as fast as possible) needs --lockstep");
    }
    let world = sim_world(&a)?;
    let mut cfg = SitlConfig::new(world, Quadrotor::new(VehicleParams::cf2x()));
    cfg.seed = a.seed;
    cfg.start_on_ground = !a.start_in_air;
    cfg.inner_loop = match a.controller {
        InnerLoopArg::Drl => InnerLoop::Drl,
        InnerLoopArg::Se3 => InnerLoop::Se3,
    };
    if let Some(h) = &a.home {
        let v: Vec<f64> = h
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| anyhow::anyhow!("--home {h}: expected LAT,LON,ALT"))?;
        if v.len() != 3 || !(-90.0..=90.0).contains(&v[0]) || !(-180.0..=180.0).contains(&v[1]) || !v[2].is_finite() {
            bail!("--home {h}: expected LAT,LON,ALT with |LAT| <= 90, |LON| <= 180");
        }
        cfg.origin = Geo { lat_deg: v[0], lon_deg: v[1], alt_m: v[2] };
    }
    cfg.unix_boot_us =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_micros() as u64);
    let n = cfg.world.vehicles.len();
    let name = cfg.world.name.clone();
    let sitl = Sitl::try_new(cfg)?;
    let gcs_signing_key = match &a.signing_key {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("cannot read the signing key {}", p.display()))?;
            Some(
                fieldpilot::wire::frame::Signing::key_from_file_text(&text)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?,
            )
        }
        None => None,
    };
    let server = ServerConfig {
        bind_ip: a.bind,
        remote_ip: a.remote_ip,
        onboard_port: a.onboard_port,
        onboard_remote: a.onboard_remote,
        gcs_port: a.gcs_port,
        gcs_remote: a.gcs_remote,
        lockstep: a.lockstep,
        speed: a.speed,
        lockstep_timeout: std::time::Duration::from_millis(a.lockstep_timeout_ms),
        lockstep_resend: (a.lockstep_resend_ms > 0).then(|| std::time::Duration::from_millis(a.lockstep_resend_ms)),
        duration_s: a.duration,
        tlog: a.tlog.clone(),
        wait_for_takeover: None,
        gcs_signing_key,
    };
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let summary = rt.block_on(async {
        let flag = stop.clone();
        tokio::spawn(async move {
            if tokio::signal::ctrl_c().await.is_ok() {
                flag.store(true, std::sync::atomic::Ordering::Relaxed);
            }
        });
        run(
            sitl,
            server,
            |lines| {
                println!(
                    "fieldpilot sim: world {name}, {n} vehicle(s), {}, speed {}",
                    if a.lockstep { "lockstep" } else { "real time" },
                    if a.speed == 0.0 { "max".to_string() } else { format!("{}x", a.speed) }
                );
                for l in lines {
                    println!("fieldpilot sim: {l}");
                }
                println!("fieldpilot sim: ready");
                let _ = std::io::stdout().flush();
            },
            stop.clone(),
        )
        .await
    })?;
    println!(
        "fieldpilot sim: {:.1} s simulated in {:.1} s wall ({:.1}x); rx {} frames ({} rejected: {} crc, {} unknown, {} bad payload, {} truncated, {} unsigned, {} bad signature); tx {} ({} failed); {} setpoints rejected, {} commands refused, {} unknown commands answered, {} lockstep timeouts, {} lockstep re-sends",
        summary.sim_s,
        summary.wall_s,
        summary.sim_s / summary.wall_s.max(1e-9),
        summary.rx.frames,
        summary.rx.rejected(),
        summary.rx.crc_errors,
        summary.rx.unknown_ids,
        summary.rx.parse_errors,
        summary.rx.truncated,
        summary.rx.unsigned,
        summary.rx.bad_signatures,
        summary.tx_frames,
        summary.tx_errors,
        summary.sitl.rejected_setpoints,
        summary.sitl.refused_commands,
        summary.sitl.unknown_commands,
        summary.lockstep_timeouts,
        summary.sitl.lockstep_resends
    );
    Ok(ExitCode::SUCCESS)
}

fn bridge(a: BridgeArgs) -> Result<ExitCode> {
    use fieldpilot::bridge::Bridge;
    use fieldpilot::link::bridge_server::{parse_endpoint, run_bridge};
    let mut cfg = bridge_config(&a.opts, a.sysid, a.compid)?;
    cfg.take_over_missions = a.take_over_missions;
    cfg.peer_radius_m = a.peers;
    cfg.validate()?;
    if let Some(p) = &a.config {
        let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
        cfg = fieldpilot::bridge::params::from_toml(&cfg, &text)
            .map_err(|e| anyhow::anyhow!("bad config file {}: {e}", p.display()))?;
    }
    let endpoint = parse_endpoint(&a.autopilot).map_err(|e| anyhow::anyhow!(e))?;
    let mut b = Bridge::try_new(cfg, Quadrotor::new(VehicleParams::cf2x()))?;
    if let Some(g) = &a.goto {
        let v: Vec<f64> = g
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| anyhow::anyhow!("--goto {g}: expected N,E,D in metres"))?;
        if v.len() != 3 || !v.iter().all(|x| x.is_finite()) {
            bail!("--goto {g}: expected N,E,D in metres");
        }
        let enu = fieldpilot::frames::ned_to_enu(&fieldpilot::math::Vec3::new(v[0], v[1], v[2]));
        b.set_goal(enu, 0.0, &mut Vec::new());
    }
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let summary = rt
        .block_on(async {
            let flag = stop.clone();
            tokio::spawn(async move {
                if tokio::signal::ctrl_c().await.is_ok() {
                    flag.store(true, std::sync::atomic::Ordering::Relaxed);
                }
            });
            if let Some(d) = a.duration {
                let flag = stop.clone();
                tokio::spawn(async move {
                    tokio::time::sleep(std::time::Duration::from_secs_f64(d.max(0.0))).await;
                    flag.store(true, std::sync::atomic::Ordering::Relaxed);
                });
            }
            run_bridge(b, endpoint, a.sysid, a.compid, stop.clone(), |addr| {
                println!(
                    "fieldpilot bridge: vehicle {} via {} (local {addr}), component {}",
                    a.sysid, a.autopilot, a.compid
                );
                let _ = std::io::stdout().flush();
            })
            .await
        })
        .with_context(|| format!("cannot open the autopilot link {}", a.autopilot))?;
    println!(
        "fieldpilot bridge: {:?}; {} setpoints sent ({} withheld), {} holds; rx {} frames ({} rejected), tx {}",
        summary.state.unwrap_or(fieldpilot::bridge::State::Idle),
        summary.bridge.setpoints,
        summary.bridge.withheld,
        summary.bridge.holds,
        summary.rx.frames,
        summary.rx.rejected(),
        summary.tx
    );
    Ok(ExitCode::SUCCESS)
}

fn fly(a: FlyArgs) -> Result<ExitCode> {
    use fieldpilot::bridge::Bridge;
    use fieldpilot::link::bridge_server::{Endpoint, run_bridge};
    use fieldpilot::link::sim_server::{ServerConfig, run};
    use fieldpilot::math::Vec3;
    use fieldpilot::sitl::{Sitl, SitlConfig};
    use fieldpilot::wire::Msg;
    use fieldpilot::wire::dialect::{own, std_msgs as m};
    use fieldpilot::wire::frame::{decode, encode_v2};
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    let world = match &a.world {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
            World::from_toml_str(&text, &p.display().to_string())?
        }
        None => scenario::crossing(&scenario::CrossingParams::paper(a.dmin, a.n), a.seed)?,
    };
    if !(a.max_time.is_finite() && a.max_time > 0.0) {
        bail!("--max-time must be a positive number of seconds");
    }
    let n = world.vehicles.len();
    let configs: Vec<_> = (0..n).map(|i| bridge_config(&a.opts, (i + 1) as u8, 196)).collect::<Result<_>>()?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let model = Quadrotor::new(VehicleParams::cf2x());
    let mut cfg = SitlConfig::new(world.clone(), model.clone());
    cfg.start_on_ground = false;
    cfg.seed = a.seed;
    let sitl = Sitl::try_new(cfg)?;
    let floor = world.room.floor_m;
    let homes: Vec<Vec3> = world.vehicles.iter().map(|v| Vec3::new(v.start_m[0], v.start_m[1], floor)).collect();
    let targets: Vec<Vec3> = world.vehicles.iter().map(|v| Vec3::from(v.target_m)).collect();
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let wall = std::time::Instant::now();
    let tlog = a.out.join("fly.tlog");
    let result = rt.block_on(async {
        let monitor = tokio::net::UdpSocket::bind("127.0.0.1:0").await?;
        let stop = Arc::new(AtomicBool::new(false));
        let server = ServerConfig {
            onboard_port: 0,
            gcs_port: 0,
            gcs_remote: monitor.local_addr()?.port(),
            lockstep: true,
            speed: 0.0,
            lockstep_timeout: std::time::Duration::from_millis(500),
            duration_s: Some(a.max_time + 5.0),
            tlog: (!a.patrol).then(|| tlog.clone()),
            wait_for_takeover: Some(std::time::Duration::from_secs(10)),
            ..ServerConfig::default()
        };
        let (tx, rx) = tokio::sync::oneshot::channel();
        let sim_stop = stop.clone();
        let sim = tokio::spawn(async move {
            let mut tx = Some(tx);
            run(
                sitl,
                server,
                |lines| {
                    if let Some(t) = tx.take() {
                        let _ = t.send(lines.to_vec());
                    }
                },
                sim_stop,
            )
            .await
        });
        let lines = rx.await.map_err(|_| anyhow::anyhow!("the simulator did not start"))?;
        let addr_of = |k: usize| -> Result<std::net::SocketAddr> {
            let l = lines.get(k).ok_or_else(|| anyhow::anyhow!("no link {k}"))?;
            l.split_whitespace()
                .nth(3)
                .and_then(|x| x.parse().ok())
                .ok_or_else(|| anyhow::anyhow!("bad ready line {l}"))
        };
        let mut bridges = Vec::new();
        for (i, c) in configs.into_iter().enumerate() {
            let mut b = Bridge::try_new(c, model.clone())?;
            let yaw = world.vehicles[i].target_yaw_rad;
            b.set_goal(targets[i] - homes[i], yaw, &mut Vec::new());
            let ep = Endpoint::Out(addr_of(2 * i)?);
            bridges.push(tokio::spawn(run_bridge(b, ep, 255 - i as u8, 196, stop.clone(), |_| {})));
        }
        // Watch over the GCS links: ground truth at 50 Hz, collisions.
        for i in 0..n {
            let req = Msg::Std(m::MavMessage::COMMAND_LONG(m::COMMAND_LONG_DATA {
                param1: 52502.0,
                param2: 20000.0,
                param3: 0.0,
                param4: 0.0,
                param5: 0.0,
                param6: 0.0,
                param7: 0.0,
                command: m::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                target_system: (i + 1) as u8,
                target_component: 1,
                confirmation: 0,
            }));
            let h = mavlink::MavHeader { system_id: 254, component_id: 190, sequence: 0 };
            monitor.send_to(&encode_v2(h, &req), addr_of(2 * i + 1)?).await?;
        }
        let mut paths: Vec<Vec<(f64, Vec3)>> = vec![Vec::new(); n];
        let mut reached: Vec<Option<f64>> = vec![None; n];
        let mut collided: Vec<Option<(f64, String)>> = vec![None; n];
        let mut clearance = vec![f64::INFINITY; n];
        let mut buf = vec![0u8; 65536];
        let mut frames = Vec::new();
        let mut sim_t = 0.0;
        // Patrol: the current goal of each vehicle (true = its target), legs flown, memory.
        let mut to_target = vec![true; n];
        let mut legs = vec![0u32; n];
        let mut rss: Vec<(f64, u64)> = Vec::new();
        let mut gotos: Vec<(usize, Vec3)> = Vec::new();
        let patrol_end = |i: usize, to_target: bool| {
            if to_target { targets[i] } else { Vec3::from(world.vehicles[i].start_m) }
        };
        let wall_limit = if a.patrol { a.max_time } else { 120.0 };
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs_f64(wall_limit);
        while sim_t < a.max_time && std::time::Instant::now() < deadline {
            if !a.patrol && (0..n).all(|i| reached[i].is_some() || collided[i].is_some()) {
                break;
            }
            let Ok(Ok((len, _))) =
                tokio::time::timeout(std::time::Duration::from_secs(2), monitor.recv_from(&mut buf)).await
            else {
                continue;
            };
            frames.clear();
            decode(&buf[..len], &mut frames);
            for f in &frames {
                let i = (f.header.system_id as usize).wrapping_sub(1);
                if i >= n {
                    continue;
                }
                match &f.msg {
                    Msg::Own(own::MavMessage::FIELDPILOT_GROUND_TRUTH(g)) => {
                        let t = f64::from(g.time_boot_ms) / 1000.0;
                        sim_t = f64::max(sim_t, t);
                        let ned =
                            Vec3::new(f64::from(g.position[0]), f64::from(g.position[1]), f64::from(g.position[2]));
                        let p = homes[i] + fieldpilot::frames::ned_to_enu(&ned);
                        if !a.patrol && paths[i].last().is_none_or(|(t0, _)| t > *t0) {
                            paths[i].push((t, p));
                        }
                        clearance[i] = clearance[i].min(f64::from(g.min_clearance));
                        if a.patrol && collided[i].is_none() && (p - patrol_end(i, to_target[i])).norm() <= 0.1 {
                            legs[i] += 1;
                            to_target[i] = !to_target[i];
                            gotos.push((i, patrol_end(i, to_target[i])));
                        } else if !a.patrol
                            && reached[i].is_none()
                            && collided[i].is_none()
                            && (p - targets[i]).norm() <= 0.1
                        {
                            reached[i] = Some(t);
                        }
                    }
                    Msg::Std(m::MavMessage::STATUSTEXT(t))
                        if a.patrol
                            && matches!(
                                t.severity,
                                m::MavSeverity::MAV_SEVERITY_WARNING
                                    | m::MavSeverity::MAV_SEVERITY_ERROR
                                    | m::MavSeverity::MAV_SEVERITY_CRITICAL
                            ) =>
                    {
                        // A soak reports what went wrong, when.
                        println!(
                            "fieldpilot fly: {:.2} s [{}:{}] {}",
                            sim_t,
                            f.header.system_id,
                            f.header.component_id,
                            t.text.to_str().unwrap_or("?")
                        );
                    }
                    Msg::Own(own::MavMessage::FIELDPILOT_COLLISION(c))
                        if collided[i].is_none() && reached[i].is_none() =>
                    {
                        collided[i] = Some((f64::from(c.time_boot_ms) / 1000.0, format!("{:?} {}", c.hit, c.index)));
                    }
                    _ => {}
                }
            }
            for (i, goal) in gotos.drain(..) {
                // A new goal for vehicle i's bridge, through the sim's GCS link (forwarded to
                // the onboard link as PX4 forwards what is not for the autopilot).
                let ned = fieldpilot::frames::enu_to_ned(&(goal - homes[i]));
                let goto =
                    Msg::Std(m::MavMessage::SET_POSITION_TARGET_LOCAL_NED(m::SET_POSITION_TARGET_LOCAL_NED_DATA {
                        time_boot_ms: 0,
                        x: ned.x as f32,
                        y: ned.y as f32,
                        z: ned.z as f32,
                        vx: 0.0,
                        vy: 0.0,
                        vz: 0.0,
                        afx: 0.0,
                        afy: 0.0,
                        afz: 0.0,
                        yaw: f32::NAN,
                        yaw_rate: 0.0,
                        target_system: (i + 1) as u8,
                        target_component: 196,
                        coordinate_frame: m::MavFrame::MAV_FRAME_LOCAL_NED,
                        type_mask: m::PositionTargetTypemask::from_bits_truncate(0x09F8),
                    }));
                let h = mavlink::MavHeader { system_id: 254, component_id: 190, sequence: 0 };
                monitor.send_to(&encode_v2(h, &goto), addr_of(2 * i + 1)?).await?;
            }
            if a.patrol
                && sim_t >= 600.0 * (rss.len() + 1) as f64
                && let Some(kib) = rss_kib()
            {
                rss.push((sim_t, kib));
                println!(
                    "fieldpilot fly: patrol {:.0} s simulated, {:.0} s wall, legs {legs:?}, RSS {kib} KiB",
                    sim_t,
                    wall.elapsed().as_secs_f64(),
                );
            }
        }
        stop.store(true, Ordering::Relaxed);
        let summary = sim.await.map_err(|e| anyhow::anyhow!("simulator task: {e}"))??;
        for b in bridges {
            let _ = b.await;
        }
        Ok::<_, anyhow::Error>((paths, reached, collided, clearance, summary, legs, rss))
    })?;
    let (paths, reached, collided, clearance, summary, legs, rss) = result;
    let wall_s = wall.elapsed().as_secs_f64();
    if a.patrol {
        let first = rss.first().map_or(0, |r| r.1);
        let last = rss.last().map_or(0, |r| r.1);
        let max = rss.iter().map(|r| r.1).max().unwrap_or(0);
        println!(
            "fieldpilot fly: patrol of {:.0} s simulated ({:.2} h) in {:.0} s wall ({:.0}x): legs {legs:?}, {} collided; \
             RSS {} KiB at {:.0} s, {} KiB at {:.0} s, min {} KiB, max {} KiB; {} lockstep timeouts, {} re-sends; \
             rx {} frames, {} rejected",
            summary.sim_s,
            summary.sim_s / 3600.0,
            wall_s,
            summary.sim_s / wall_s.max(1e-9),
            collided.iter().filter(|c| c.is_some()).count(),
            first,
            rss.first().map_or(0.0, |r| r.0),
            last,
            rss.last().map_or(0.0, |r| r.0),
            rss.iter().map(|r| r.1).min().unwrap_or(0),
            max,
            summary.lockstep_timeouts,
            summary.sitl.lockstep_resends,
            summary.rx.frames,
            summary.rx.rejected()
        );
        return Ok(if collided.iter().any(Option::is_some) { ExitCode::from(1) } else { ExitCode::SUCCESS });
    }
    println!(
        "fieldpilot fly: world {}, {n} vehicles, controller {} ({:?} output, {:?} obstacles), lockstep over loopback UDP",
        world.name, a.opts.variant, a.opts.output, a.opts.sensor
    );
    println!("{:<8} {:<32} {:>14} {:>12}", "vehicle", "outcome", "min clearance", "sharp turns");
    let dt = 0.02;
    let mut tracks = Vec::new();
    for i in 0..n {
        let pts: Vec<Vec3> = paths[i].iter().map(|(_, p)| *p).collect();
        let upto =
            reached[i].map_or(pts.len(), |t| paths[i].iter().position(|(tt, _)| *tt >= t).map_or(pts.len(), |k| k + 1));
        let kappa = fieldpilot::sim::metrics::curvatures(&pts[..upto], dt);
        let turns = fieldpilot::sim::metrics::sharp_turns(&kappa, fieldpilot::sim::metrics::SHARP_TURN_CURVATURE);
        let outcome = match (&reached[i], &collided[i]) {
            (Some(t), _) => format!("reached at {t:.2} s"),
            (None, Some((t, what))) => format!("collided with {what} at {t:.2} s"),
            _ => "timed out".to_string(),
        };
        println!("{:<8} {:<32} {:>12.3} m {:>12}", world.vehicles[i].name, outcome, clearance[i], turns);
        tracks.push(fieldpilot::eval::plot::Track {
            name: format!("{}: {outcome}", world.vehicles[i].name),
            points: pts.iter().map(|p| (p.x, p.y)).collect(),
            target: (targets[i].x, targets[i].y),
            collision: collided[i].as_ref().and_then(|_| pts.last().map(|p| (p.x, p.y))),
        });
    }
    let circles: Vec<(f64, f64, f64)> = world.cylinders.iter().map(|c| (c.x_m, c.y_m, c.radius_m)).collect();
    let svg = a.out.join("fly.svg");
    std::fs::write(
        &svg,
        fieldpilot::eval::plot::top_view(&format!("fieldpilot fly — {}", world.name), &circles, &tracks),
    )?;
    let all = reached.iter().all(Option::is_some);
    println!(
        "{}/{n} reached; {:.1} s simulated in {:.1} s wall; {} lockstep timeouts; wrote {} and {}",
        reached.iter().filter(|r| r.is_some()).count(),
        summary.sim_s,
        wall_s,
        summary.lockstep_timeouts,
        svg.display(),
        tlog.display()
    );
    Ok(if collided.iter().any(Option::is_some) {
        ExitCode::from(1)
    } else if all {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}
