//! `fieldpilot fly`: the simulator and one bridge per vehicle on loopback UDP in lockstep,
//! one command ([`fieldpilot::link::fly`]); this file turns the report into the table, the
//! top view and the exit code.

use super::bridge::{BridgeOpts, apply_params, bridge_config};
use super::common::{RealismArgs, ScenarioArgs, ScenarioKind, read_world, runtime};
use anyhow::{Context, Result, bail};
use clap::Args;
use fieldpilot::bridge::{BRIDGE_COMPID, BridgeConfig};
use fieldpilot::eval::plot::{Track, top_view};
use fieldpilot::link::fly::{FlyConfig, FlyEvent, FlyReport, fly as run_fly};
use fieldpilot::math::Vec3;
use fieldpilot::sim::metrics::{SHARP_TURN_CURVATURE, curvatures, sharp_turns};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use std::path::PathBuf;
use std::process::ExitCode;

/// `fieldpilot fly`: the whole system in one process.
#[derive(Args, Debug)]
pub(crate) struct FlyArgs {
    /// World file (default: the paper's crossing, generated with --dmin/--n/--seed).
    #[arg(long)]
    world: Option<PathBuf>,
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Give up after this much simulated time (s; the paper: 60).
    #[arg(long, default_value_t = 60.0)]
    max_time: f64,
    /// Output directory for fly.svg and fly.tlog (the bridges' onboard links).
    #[arg(long, default_value = "fly-out")]
    out: PathBuf,
    /// Soak: every vehicle flies back and forth between its start and its target (a new goal
    /// sent to its bridge over MAVLink at each end) until --max-time, with no tlog and no
    /// track kept, and the process's memory (VmRSS) is printed every 10 simulated minutes.
    #[arg(long)]
    patrol: bool,
    #[command(flatten)]
    realism: RealismArgs,
    #[command(flatten)]
    opts: BridgeOpts,
}

/// The seed of the default world: a (0.7, 12) forest all three vehicles cross.
const DEFAULT_SEED: u64 = 2;

pub(crate) fn fly(a: FlyArgs) -> Result<ExitCode> {
    let world = match &a.world {
        Some(p) => read_world(p)?,
        None => a.scenario.generate(ScenarioKind::Crossing, DEFAULT_SEED, None)?,
    };
    if !(a.max_time.is_finite() && a.max_time > 0.0) {
        bail!("--max-time must be a positive number of seconds");
    }
    let n = world.vehicles.len();
    let realism = a.realism.realism(Some(&world))?;
    // The bridges know how late the simulated autopilots' estimate is, as a user knows their
    // own pipeline's (rule 8); `--param FP_EST_DELAY=…` says otherwise.
    let bridges = (0..n)
        .map(|i| {
            bridge_config(&a.opts, (i + 1) as u8, BRIDGE_COMPID)
                .map(|c| BridgeConfig { estimate_delay_s: realism.estimate.delay_s, ..c })
                .and_then(|c| apply_params(c, &a.opts.params))
        })
        .collect::<Result<Vec<_>>>()?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let tlog = a.out.join("fly.tlog");
    let cfg = FlyConfig {
        world: world.clone(),
        model: Quadrotor::new(VehicleParams::cf2x()),
        bridges,
        seed: a.scenario.seed_or(DEFAULT_SEED),
        max_time_s: a.max_time,
        patrol: a.patrol,
        tlog: Some(tlog.clone()),
        realism,
    };
    let conditions = if cfg.realism.is_off() { String::new() } else { format!("; {}", cfg.realism.describe()) };
    let report = runtime()?.block_on(run_fly(cfg, |e| match e {
        // A soak reports what went wrong, when, and its memory.
        FlyEvent::Warning { time_s, from, text } => {
            println!("fieldpilot fly: {time_s:.2} s [{from}] {text}");
        }
        FlyEvent::Memory { time_s, wall_s, legs, rss_kib } => {
            println!(
                "fieldpilot fly: patrol {time_s:.0} s simulated, {wall_s:.0} s wall, legs {legs:?}, RSS {rss_kib} KiB"
            );
        }
    }))?;
    let collided = report.vehicles.iter().any(|v| v.collided.is_some());
    if a.patrol {
        print_patrol(&report);
        return Ok(if collided { ExitCode::from(1) } else { ExitCode::SUCCESS });
    }
    println!(
        "fieldpilot fly: world {}, {n} vehicles, controller {} ({:?} output, {:?} obstacles), lockstep over loopback UDP{conditions}",
        world.name,
        a.opts.controller.name(),
        a.opts.output,
        a.opts.sensor
    );
    println!("{:<8} {:<32} {:>14} {:>12}", "vehicle", "outcome", "min clearance", "sharp turns");
    let dt = 0.02;
    let mut tracks = Vec::new();
    for (v, spec) in report.vehicles.iter().zip(&world.vehicles) {
        let pts: Vec<Vec3> = v.path.iter().map(|(_, p)| *p).collect();
        let upto =
            v.reached_s.map_or(pts.len(), |t| v.path.iter().position(|(tt, _)| *tt >= t).map_or(pts.len(), |k| k + 1));
        let turns = sharp_turns(&curvatures(&pts[..upto], dt), SHARP_TURN_CURVATURE);
        let outcome = match (&v.reached_s, &v.collided) {
            (Some(t), _) => format!("reached at {t:.2} s"),
            (None, Some((t, what))) => format!("collided with {what} at {t:.2} s"),
            _ => "timed out".to_string(),
        };
        println!("{:<8} {:<32} {:>12.3} m {:>12}", spec.name, outcome, v.min_clearance_m, turns);
        tracks.push(Track {
            name: format!("{}: {outcome}", spec.name),
            points: pts.iter().map(|p| (p.x, p.y)).collect(),
            target: (spec.target_m[0], spec.target_m[1]),
            collision: v.collided.as_ref().and_then(|_| pts.last().map(|p| (p.x, p.y))),
        });
    }
    let svg = a.out.join("fly.svg");
    std::fs::write(&svg, top_view(&format!("fieldpilot fly — {}", world.name), &world, &tracks))?;
    let reached = report.vehicles.iter().filter(|v| v.reached_s.is_some()).count();
    println!(
        "{reached}/{n} reached; {:.1} s simulated in {:.1} s wall; {} lockstep timeouts; wrote {} and {}",
        report.server.sim_s,
        report.wall_s,
        report.server.lockstep_timeouts,
        svg.display(),
        tlog.display()
    );
    Ok(if collided {
        ExitCode::from(1)
    } else if reached == n {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}

fn print_patrol(r: &FlyReport) {
    let s = &r.server;
    let legs: Vec<u32> = r.vehicles.iter().map(|v| v.legs).collect();
    // The memory is sampled every 10 simulated minutes; a shorter patrol has no sample.
    let rss = match (r.rss.first(), r.rss.last()) {
        (Some(first), Some(last)) => format!(
            "RSS {} KiB at {:.0} s, {} KiB at {:.0} s, min {} KiB, max {} KiB",
            first.1,
            first.0,
            last.1,
            last.0,
            r.rss.iter().map(|x| x.1).min().unwrap_or(0),
            r.rss.iter().map(|x| x.1).max().unwrap_or(0)
        ),
        _ => "RSS not sampled (it is every 600 s simulated)".to_string(),
    };
    println!(
        "fieldpilot fly: patrol of {:.0} s simulated ({:.2} h) in {:.0} s wall ({:.0}x): legs {legs:?}, {} collided; \
         {rss}; {} lockstep timeouts, {} re-sends; rx {} frames, {} rejected",
        s.sim_s,
        s.sim_s / 3600.0,
        r.wall_s,
        s.sim_s / r.wall_s.max(1e-9),
        r.vehicles.iter().filter(|v| v.collided.is_some()).count(),
        s.lockstep_timeouts,
        s.sitl.lockstep_resends,
        s.rx.frames,
        s.rx.rejected()
    );
}
