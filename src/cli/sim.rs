//! `fieldpilot sim`: the bundled simulator as PX4-like SITL vehicles over MAVLink/UDP.

use super::common::{
    ControllerArg, OPEN_SKY, RealismArgs, ScenarioArgs, ScenarioKind, parse_home, read_world, runtime, stop_on_ctrl_c,
};
use anyhow::{Context, Result, bail};
use clap::Args;
use fieldpilot::link::sim_server::{ServerConfig, run};
use fieldpilot::sitl::{InnerLoop, Sitl, SitlConfig};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use fieldpilot::world::World;
use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

/// `fieldpilot sim`: N vehicles as PX4-like MAVLink systems over UDP.
#[derive(Args, Debug)]
pub(crate) struct SimArgs {
    /// World file (default: the bundled open_sky world, as PX4 SITL: open sky over a ground
    /// plane, one vehicle at the origin; `--vehicles N` adds more).
    #[arg(long)]
    world: Option<PathBuf>,
    /// Generate the world instead: one of the paper's scenarios (`--scenario`, `--dmin`,
    /// `--n`; `--seed` also seeds the sensor noise).
    #[command(flatten)]
    scenario: ScenarioArgs,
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
    #[arg(long, value_enum, default_value_t = ControllerArg::Drl)]
    controller: ControllerArg,
    /// Start the vehicles in the air at their world start poses, armed, in Hold (the
    /// paper's experiments), instead of landed and disarmed.
    #[arg(long)]
    start_in_air: bool,
    /// Record the GCS links to this tlog (what QGroundControl or MAVProxy on 14550 sees, as
    /// their own tlogs hold it; readable by pymavlink's mavlogdump and MAVExplorer).
    #[arg(long)]
    tlog: Option<PathBuf>,
    /// Record the onboard links (the companion computer's, 14580 → 14540) to this tlog.
    #[arg(long, value_name = "FILE")]
    tlog_onboard: Option<PathBuf>,
    /// MAVLink 2 signing on the GCS links with the key in this file (64 hex digits, or a
    /// passphrase whose SHA-256 is the key, as MAVProxy's `signing setup`): everything sent
    /// there is signed, and unsigned or badly signed frames from the ground are dropped.
    #[arg(long, value_name = "FILE")]
    signing_key: Option<PathBuf>,
    /// The estimate the vehicles fly on and send (LOCAL_POSITION_NED, ODOMETRY with its
    /// covariance, ATTITUDE_QUATERNION, GLOBAL_POSITION_INT) and the wind, which the
    /// parameters SIH_WIND_N, SIH_WIND_E (PX4 SIH's) and SIM_GUST change in flight; noise and
    /// gusts are seeded by --seed.
    #[command(flatten)]
    realism: RealismArgs,
}

fn sim_world(a: &SimArgs) -> Result<World> {
    let mut w = match (&a.world, a.scenario.scenario) {
        (Some(_), Some(_)) => bail!("--world and --scenario are exclusive"),
        (Some(p), None) => read_world(p)?,
        (None, Some(_)) => a.scenario.generate(ScenarioKind::Crossing, 0, None)?,
        (None, None) => World::from_toml_str(OPEN_SKY, "bundled open_sky.toml")?,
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

pub(crate) fn sim(a: SimArgs) -> Result<ExitCode> {
    if !(a.speed.is_finite() && a.speed >= 0.0) {
        bail!("--speed must be >= 0 (0 = as fast as possible)");
    }
    if a.speed == 0.0 && !a.lockstep {
        bail!("--speed 0 (as fast as possible) needs --lockstep");
    }
    let world = sim_world(&a)?;
    let realism = a.realism.realism(Some(&world))?;
    let mut cfg = SitlConfig::new(world, Quadrotor::new(VehicleParams::cf2x()));
    cfg.seed = a.scenario.seed_or(0);
    cfg.realism = realism;
    cfg.start_on_ground = !a.start_in_air;
    cfg.inner_loop = match a.controller {
        ControllerArg::Drl => InnerLoop::Drl,
        ControllerArg::Se3 => InnerLoop::Se3,
        c => bail!("--controller {}: the sim's own modes fly drl or se3 (avoidance is the bridge's)", c.name()),
    };
    if let Some(h) = &a.home {
        cfg.origin = parse_home(h)?;
    }
    cfg.unix_boot_us =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_micros() as u64);
    let n = cfg.world.vehicles.len();
    let name = match cfg.world.room.has_ceiling() {
        true => format!("{} (ceiling {} m)", cfg.world.name, cfg.world.room.ceiling_m),
        false => format!("{} (open sky)", cfg.world.name),
    };
    let sitl = Sitl::try_new(cfg)?;
    let server = server_config(&a)?;
    let summary = runtime()?.block_on(async {
        let stop = stop_on_ctrl_c();
        run(
            sitl,
            server,
            |links| {
                println!(
                    "fieldpilot sim: world {name}, {n} vehicle(s), {}, speed {}{}",
                    if a.lockstep { "lockstep" } else { "real time" },
                    if a.speed == 0.0 { "max".to_string() } else { format!("{}x", a.speed) },
                    if realism.is_off() { String::new() } else { format!(", {}", realism.describe()) }
                );
                for l in links {
                    println!("fieldpilot sim: {l}");
                }
                println!("fieldpilot sim: ready");
                let _ = std::io::stdout().flush();
            },
            stop,
        )
        .await
    })?;
    print_summary(&summary);
    Ok(ExitCode::SUCCESS)
}

/// The server's ports, pacing, logs and signing from the arguments.
fn server_config(a: &SimArgs) -> Result<ServerConfig> {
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
    Ok(ServerConfig {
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
        tlog_onboard: a.tlog_onboard.clone(),
        wait_for_takeover: None,
        gcs_signing_key,
    })
}

/// The run's last line: time, frames in and out, refusals, lockstep.
fn print_summary(summary: &fieldpilot::link::sim_server::RunSummary) {
    println!(
        "fieldpilot sim: {:.1} s simulated in {:.1} s wall ({:.1}x); rx {} frames ({} rejected: {} crc, {} unknown, {} bad payload, {} truncated, {} unsigned, {} bad signature); tx {} frames in {} datagrams ({} datagrams failed); {} setpoints rejected, {} commands refused, {} unknown commands answered, {} lockstep timeouts, {} lockstep re-sends",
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
        summary.tx_datagrams,
        summary.tx_errors,
        summary.sitl.rejected_setpoints,
        summary.sitl.refused_commands,
        summary.sitl.unknown_commands,
        summary.lockstep_timeouts,
        summary.sitl.lockstep_resends
    );
}
