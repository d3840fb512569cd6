//! `fieldpilot bridge`: one vehicle's companion computer, and the options `fly` shares.

use super::common::{ApfArgs, ControllerArg, runtime, stop_on_ctrl_c};
use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use fieldpilot::bridge::profile::Profile;
use fieldpilot::bridge::{Bridge, BridgeConfig, ObstacleSource, Output, params};
use fieldpilot::link::bridge_server::{LinkOptions, ShellEvent, parse_endpoint, run_bridge};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum OutputArg {
    /// By the autopilot found (AUTOPILOT_VERSION): position on PX4 and ArduPilot, attitude on
    /// `fieldpilot sim`; said at start-up with the reason.
    Auto,
    /// SET_ATTITUDE_TARGET (attitude + normalised thrust): PX4 OFFBOARD, ArduPilot GUIDED.
    Attitude,
    /// FIELDPILOT_MOTOR_SETPOINT: per-motor commands, the whole cascade in the bridge.
    Actuators,
    /// SET_POSITION_TARGET_LOCAL_NED: the cascade flies a CF2X model, the autopilot's
    /// position controller tracks it — for airframes other than the CF2X.
    Position,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum AutopilotArg {
    /// From the autopilot's HEARTBEAT (`autopilot` field).
    Auto,
    /// PX4 (and `fieldpilot sim`).
    Px4,
    /// ArduPilot's ArduCopter.
    Ardupilot,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum SensorArg {
    /// OBSTACLE_DISTANCE_3D closest points (the paper's ideal sensor).
    Closest,
    /// The OBSTACLE_DISTANCE 72-sector scan, clustered.
    Scan,
}

/// Options shared by `bridge` and `fly`.
#[derive(Args, Debug)]
pub(crate) struct BridgeOpts {
    /// The controller: `fieldpilot` (fieldpilot's method, the default: the paper's controller 1
    /// with its force shaped so that it neither stalls in front of gaps nor rebounds into
    /// cylinders; docs/fieldpilot.md), or the paper's variants 1, 2, 3.
    #[arg(long, alias = "variant", value_enum, default_value_t = ControllerArg::Fieldpilot)]
    pub(crate) controller: ControllerArg,
    /// What to send.
    #[arg(long, value_enum, default_value_t = OutputArg::Auto)]
    pub(crate) output: OutputArg,
    /// Where obstacles come from.
    #[arg(long, value_enum, default_value_t = SensorArg::Closest)]
    pub(crate) sensor: SensorArg,
    #[command(flatten)]
    pub(crate) apf: ApfArgs,
    /// Set a bridge parameter, NAME=VALUE (repeatable; after every other option and the
    /// config file): the names and values of `fieldpilot bridge --list-params`.
    #[arg(long = "param", value_name = "NAME=VALUE")]
    pub(crate) params: Vec<String>,
}

/// `fieldpilot bridge`: one vehicle's companion computer.
#[derive(Args, Debug)]
pub(crate) struct BridgeArgs {
    /// The autopilot: udpin://IP:PORT (PX4 SITL's onboard link sends to 14540) or udpout://IP:PORT.
    #[arg(long, default_value = "udpin://127.0.0.1:14540")]
    autopilot: String,
    /// System id of the vehicle (PX4 SITL instance N is system N+1; ArduPilot's SYSID_THISMAV).
    #[arg(long, default_value_t = 1)]
    sysid: u8,
    /// The autopilot's conventions (modes, streams, mission numbering, thrust, clean stop).
    #[arg(long, value_enum, default_value_t = AutopilotArg::Auto)]
    autopilot_type: AutopilotArg,
    /// The component of the vehicle's system whose proximity messages are read (a sensor
    /// companion's id; the autopilot relaying one is 1); 0 = any.
    #[arg(long, default_value_t = 0)]
    proximity_compid: u8,
    /// Fly with no proximity messages at all (nothing is avoided). Without it a goal waits
    /// for proximity and says why in a STATUSTEXT.
    #[arg(long)]
    no_proximity_ok: bool,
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
    /// Record the autopilot link (every frame in and out) to this .tlog (MAVProxy's and
    /// QGroundControl's format; pymavlink reads it).
    #[arg(long)]
    tlog: Option<PathBuf>,
    /// Print every bridge parameter (MAVLink name, TOML key, value, unit, meaning) and exit.
    #[arg(long)]
    list_params: bool,
    /// Where the bridge records the autopilot parameters it changed and has not set back yet
    /// (so that the next bridge undoes what a killed one left; `none` = no record). Default
    /// $XDG_STATE_HOME/fieldpilot, or ~/.local/state/fieldpilot.
    #[arg(long, value_name = "DIR")]
    state_dir: Option<String>,
    #[command(flatten)]
    opts: BridgeOpts,
}

/// The bridge configuration the options give, for vehicle `sysid` on component `compid`.
pub(crate) fn bridge_config(o: &BridgeOpts, sysid: u8, compid: u8) -> Result<BridgeConfig> {
    let model = Quadrotor::new(VehicleParams::cf2x());
    let base = o.apf.params(&fieldpilot::control::DrlCascade::shipped(model))?;
    let controller = o.controller.avoider()?;
    let mut c = BridgeConfig::new(sysid);
    c.component_id = compid;
    let avoid = controller.params(&base);
    (c.apf, c.shaping, c.plan) = (avoid.apf, avoid.shaping, avoid.plan);
    if let Some(fp) = c.shaping {
        c.stall_t_s = fp.stall_time_s;
    }
    c.output = match o.output {
        OutputArg::Attitude | OutputArg::Auto => Output::Attitude,
        OutputArg::Actuators => Output::Actuators,
        OutputArg::Position => Output::Position,
    };
    c.by_profile = o.output == OutputArg::Auto;
    c.obstacles = match o.sensor {
        SensorArg::Closest => ObstacleSource::Closest3d,
        SensorArg::Scan => ObstacleSource::Scan,
    };
    c.validate()?;
    Ok(c)
}

/// `c` with the `--param` assignments applied.
pub(crate) fn apply_params(mut c: BridgeConfig, assignments: &[String]) -> Result<BridgeConfig> {
    for a in assignments {
        c = params::assign(&c, a).map_err(|e| anyhow::anyhow!("--param {a}: {e}"))?;
    }
    Ok(c)
}

pub(crate) fn bridge(a: BridgeArgs) -> Result<ExitCode> {
    let mut cfg = bridge_config(&a.opts, a.sysid, a.compid)?;
    cfg.take_over_missions = a.take_over_missions;
    cfg.peer_radius_m = a.peers;
    cfg.autopilot = match a.autopilot_type {
        AutopilotArg::Auto => None,
        AutopilotArg::Px4 => Some(Profile::Px4),
        AutopilotArg::Ardupilot => Some(Profile::ArduPilot),
    };
    cfg.proximity_component = a.proximity_compid;
    cfg.no_proximity_ok = a.no_proximity_ok;
    cfg.validate()?;
    if let Some(p) = &a.config {
        let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
        cfg = params::from_toml(&cfg, &text).map_err(|e| anyhow::anyhow!("bad config file {}: {e}", p.display()))?;
    }
    cfg = apply_params(cfg, &a.opts.params)?;
    if a.list_params {
        print!("{}", params::describe(&cfg));
        return Ok(ExitCode::SUCCESS);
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
        // What setting the goal says goes out once the link is up.
        let mut said = Vec::new();
        b.set_goal(enu, 0.0, &mut said);
        b.queue(said);
    }
    let summary = runtime()?
        .block_on(async {
            let stop = stop_on_ctrl_c();
            if let Some(d) = a.duration {
                let flag = stop.clone();
                tokio::spawn(async move {
                    tokio::time::sleep(std::time::Duration::from_secs_f64(d.max(0.0))).await;
                    flag.store(true, std::sync::atomic::Ordering::Relaxed);
                });
            }
            let state_file = state_file(a.state_dir.as_deref(), a.sysid);
            let link =
                LinkOptions { tlog: a.tlog.clone(), state_file, ..LinkOptions::new(endpoint, a.sysid, a.compid) };
            run_bridge(b, link, stop.clone(), |event| {
                match event {
                    ShellEvent::Link(link) => println!(
                        "fieldpilot bridge: vehicle {} via {} ({link}), component {}",
                        a.sysid, a.autopilot, a.compid
                    ),
                    ShellEvent::Note(note) => println!("fieldpilot bridge: {note}"),
                }
                let _ = std::io::stdout().flush();
            })
            .await
        })
        .with_context(|| format!("cannot open the autopilot link {}", a.autopilot))?;
    let resyncs = if a.opts.output == OutputArg::Position || summary.bridge.reference_resyncs > 0 {
        format!(", {} model restarts", summary.bridge.reference_resyncs)
    } else {
        String::new()
    };
    println!(
        "fieldpilot bridge: {:?}; {} setpoints sent ({} withheld), {} holds{resyncs}; rx {} frames ({} rejected), tx {}",
        summary.state.unwrap_or(fieldpilot::bridge::State::Idle),
        summary.bridge.setpoints,
        summary.bridge.withheld,
        summary.bridge.holds,
        summary.rx.frames,
        summary.rx.rejected(),
        summary.tx
    );
    if let Some(r) = &summary.stop {
        println!("fieldpilot bridge: clean stop: {r}");
    }
    Ok(ExitCode::SUCCESS)
}

/// The record of changed parameters for vehicle `sysid` (`--state-dir`).
fn state_file(dir: Option<&str>, sysid: u8) -> Option<PathBuf> {
    let dir = match dir {
        Some("none") => return None,
        Some(d) => PathBuf::from(d),
        None => match (std::env::var_os("XDG_STATE_HOME"), std::env::var_os("HOME")) {
            (Some(x), _) if !x.is_empty() => PathBuf::from(x).join("fieldpilot"),
            (_, Some(h)) => PathBuf::from(h).join(".local/state/fieldpilot"),
            _ => return None,
        },
    };
    Some(dir.join(format!("bridge-sys{sysid}-changed-params")))
}
