//! The command line: one file per subcommand, shared argument groups in [`common`], logging
//! set up here once. Everything a subcommand does is a library call; these files parse,
//! print and choose exit codes.

mod bridge;
mod common;
mod eval;
mod eval_shards;
mod eval_tables;
mod fly;
mod mission;
mod offline;
mod sim;
mod train;
mod train_rollout;
mod train_seeds;

use clap::{Parser, Subcommand, ValueEnum};
use std::process::ExitCode;

/// fieldpilot: APF + DRL obstacle avoidance for quadrotors over MAVLink.
///
/// Frames: world ENU (x east, y north, z up), body FLU, SI units, unless an option says
/// otherwise.
#[derive(Parser, Debug)]
#[command(name = "fieldpilot", version, about, long_about)]
pub(crate) struct Cli {
    /// Log level of the diagnostics on standard error (error, warn, info, debug, trace);
    /// `RUST_LOG` (tracing's filter syntax, e.g. `fieldpilot::bridge=debug`) overrides it.
    #[arg(long, global = true, default_value = "warn")]
    log_level: String,
    /// Log format: `text` for people, `json` (one object per line) for machines.
    #[arg(long, global = true, value_enum, default_value_t = LogFormat::Text)]
    log_format: LogFormat,
    #[command(subcommand)]
    command: Command,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum LogFormat {
    /// Human-readable lines.
    Text,
    /// JSON lines.
    Json,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Bundled quadrotor simulator that looks like PX4 SITL over MAVLink/UDP (real time or lockstep).
    Sim(sim::SimArgs),
    /// Companion-computer bridge: proximity in, APF + DRL, setpoints out, to a goal.
    Bridge(bridge::BridgeArgs),
    /// Train the three TD3 motion controllers (paper §4.1, Table 1) and write policy files.
    Train(train::TrainCmd),
    /// The paper's experiments (Tables 2-7, `--table K`) and `eval controllers`.
    Eval(eval::EvalArgs),
    /// Top view SVG of one trial (cylinders, paths, targets, collisions), like the paper's Figs. 7, 10, 11.
    Plot(eval::PlotArgs),
    /// Simulator and one bridge per vehicle on loopback UDP in lockstep: the paper's crossing, one command.
    Fly(fly::FlyArgs),
    /// Write a world file: a seeded scenario generator from the paper.
    World(offline::WorldArgs),
    /// Read a mission file (QGC .plan, WPL) and say what PX4 would say of it; `--json` for tools.
    Mission(mission::MissionArgs),
    /// Fly an open-loop motor schedule and write the trajectory (model checking).
    ReplayMotors(offline::ReplayArgs),
    /// Fly a world in-process with a controller and print each vehicle's outcome.
    Run(offline::RunArgs),
    /// Print a vehicle file's derived numbers (hover rpm, ranges, Eq. 5 mixer).
    Vehicle(offline::VehicleArgs),
}

/// Installs the tracing subscriber (standard error) for `level` / `RUST_LOG` and `format`.
fn init_logging(level: &str, format: LogFormat) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().or_else(|_| EnvFilter::try_new(level)).unwrap_or_else(|e| {
        eprintln!("fieldpilot: --log-level {level}: {e}; using warn");
        EnvFilter::new("warn")
    });
    let builder = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_target(true);
    let installed = match format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().flatten_event(true).try_init(),
    };
    if let Err(e) = installed {
        eprintln!("fieldpilot: logging not set up: {e}");
    }
}

/// Parses the command line, sets up logging and runs the subcommand.
pub(crate) fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging(&cli.log_level, cli.log_format);
    let result = match cli.command {
        Command::Sim(a) => sim::sim(a),
        Command::Bridge(a) => bridge::bridge(a),
        Command::Train(a) => train::train(a),
        Command::Eval(a) => eval::eval(a),
        Command::Plot(a) => eval::plot(a),
        Command::Fly(a) => fly::fly(a),
        Command::World(a) => offline::world(a),
        Command::Mission(a) => mission::mission(a),
        Command::ReplayMotors(a) => offline::replay_motors(a),
        Command::Run(a) => offline::run(a),
        Command::Vehicle(a) => offline::vehicle(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("fieldpilot: error: {e:#}");
            ExitCode::from(1)
        }
    }
}
