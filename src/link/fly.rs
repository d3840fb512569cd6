//! `fieldpilot fly`'s orchestration: the simulator and one bridge per vehicle on loopback UDP
//! in lockstep, and a small ground station on the simulator's GCS links that asks for ground
//! truth, records each vehicle's track, outcome and clearance, and (on patrol) sends each
//! bridge a new goal at each end of its leg. Returns a typed report; printing is the CLI's.

use super::bridge_server::{Endpoint, LinkOptions, run_bridge};
use super::sim_server::{BoundLink, LinkKind, RunSummary, ServerConfig, run};
use crate::bridge::{BRIDGE_COMPID, Bridge, BridgeConfig};
use crate::error::ConfigError;
use crate::frames::{enu_to_ned, ned_to_enu};
use crate::math::Vec3;
use crate::sitl::{Sitl, SitlConfig};
use crate::vehicle::Quadrotor;
use crate::wire::dialect::{own, std_msgs as m};
use crate::wire::frame::{Frame, decode, encode_v2};
use crate::wire::messages::{position_target_local_ned, set_message_interval};
use crate::wire::{Msg, ids};
use crate::world::World;
use mavlink::MavHeader;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The ground station's system and component (a QGC-like GCS).
const MONITOR: (u8, u8) = (254, 190);
/// The GCS-link streams the monitor stops: every one faster than 1 Hz by default.
const UNREAD_GCS_STREAMS: [u32; 6] = [
    ids::ATTITUDE,
    ids::ATTITUDE_QUATERNION,
    ids::LOCAL_POSITION_NED,
    ids::GLOBAL_POSITION_INT,
    ids::GPS_RAW_INT,
    ids::VFR_HUD,
];
/// Distance to a goal that counts as reached (m; the paper's 0.1).
const REACH_M: f64 = 0.1;

/// What to fly.
#[derive(Debug, Clone)]
pub struct FlyConfig {
    /// The world (one bridge per vehicle, each flying to its target).
    pub world: World,
    /// The vehicle model.
    pub model: Quadrotor,
    /// One bridge configuration per vehicle, in order.
    pub bridges: Vec<BridgeConfig>,
    /// Master seed of the simulator (sensor noise).
    pub seed: u64,
    /// Simulated time limit (s).
    pub max_time_s: f64,
    /// Fly back and forth between start and target until `max_time_s` (a soak).
    pub patrol: bool,
    /// Record the onboard links (every bridge's exchange with the simulator) here.
    pub tlog: Option<PathBuf>,
    /// The estimate the simulated autopilots fly on and send, and the wind (issue #28).
    pub realism: crate::sim::Realism,
}

/// What happened to one vehicle.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VehicleRun {
    /// Ground-truth track, (simulated time s, world ENU position m), at 50 Hz (not kept on
    /// patrol).
    pub path: Vec<(f64, Vec3)>,
    /// When it came within 0.1 m of its target.
    pub reached_s: Option<f64>,
    /// When and with what it collided.
    pub collided: Option<(f64, String)>,
    /// Smallest clearance to a cylinder surface (m).
    pub min_clearance_m: f64,
    /// Patrol legs flown.
    pub legs: u32,
}

/// Something worth saying while a patrol runs.
#[derive(Debug, Clone, PartialEq)]
pub enum FlyEvent {
    /// A STATUSTEXT of warning severity or worse.
    Warning {
        /// Simulated time (s).
        time_s: f64,
        /// Sender system and component.
        from: (u8, u8),
        /// The text.
        text: String,
    },
    /// A memory sample (every 10 simulated minutes).
    Memory {
        /// Simulated time (s).
        time_s: f64,
        /// Wall time since the start (s).
        wall_s: f64,
        /// Legs flown so far per vehicle.
        legs: Vec<u32>,
        /// Resident memory (KiB).
        rss_kib: u64,
    },
}

/// What a `fly` run did.
#[derive(Debug, Clone)]
pub struct FlyReport {
    /// Per vehicle, in world order.
    pub vehicles: Vec<VehicleRun>,
    /// The simulator's summary.
    pub server: RunSummary,
    /// Memory samples (simulated s, KiB), on patrol.
    pub rss: Vec<(f64, u64)>,
    /// Wall time of the run (s).
    pub wall_s: f64,
}

/// Why a `fly` run could not run.
#[derive(Debug, thiserror::Error)]
pub enum FlyError {
    /// A socket or file.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// A configuration.
    #[error("{0}")]
    Config(#[from] ConfigError),
    /// The simulator ended before it was ready, or a task failed.
    #[error("{0}")]
    Task(String),
}

/// This process's resident memory (KiB), from /proc/self/status (Linux; None elsewhere).
pub fn rss_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn link_of(bound: &[BoundLink], system_id: u8, kind: LinkKind) -> Result<SocketAddr, FlyError> {
    bound
        .iter()
        .find(|l| l.system_id == system_id && l.kind == kind)
        .map(|l| l.local)
        .ok_or_else(|| FlyError::Task(format!("the simulator has no {kind:?} link for system {system_id}")))
}

/// Runs the world: the simulator (lockstep, as fast as possible, time held at 0 until every
/// bridge has taken over) and the bridges, until every vehicle reached or collided, the
/// simulated time limit, or (not on patrol) 120 s of wall time. `on_event` hears patrol
/// warnings and memory samples.
///
/// # Errors
/// [`FlyError`] for sockets, configurations and tasks.
pub async fn fly(cfg: FlyConfig, mut on_event: impl FnMut(FlyEvent)) -> Result<FlyReport, FlyError> {
    let world = &cfg.world;
    let n = world.vehicles.len();
    if cfg.bridges.len() != n {
        return Err(FlyError::Config(ConfigError(format!("{n} vehicles but {} bridges", cfg.bridges.len()))));
    }
    let mut sc = SitlConfig::new(world.clone(), cfg.model.clone());
    sc.start_on_ground = false;
    sc.seed = cfg.seed;
    sc.realism = cfg.realism;
    let sitl = Sitl::try_new(sc)?;
    let floor = world.room.floor_m;
    let homes: Vec<Vec3> = world.vehicles.iter().map(|v| Vec3::new(v.start_m[0], v.start_m[1], floor)).collect();
    let targets: Vec<Vec3> = world.vehicles.iter().map(|v| Vec3::from(v.target_m)).collect();
    let wall = Instant::now();
    let monitor = tokio::net::UdpSocket::bind("127.0.0.1:0").await?;
    let stop = Arc::new(AtomicBool::new(false));
    let server = ServerConfig {
        onboard_port: 0,
        gcs_port: 0,
        gcs_remote: monitor.local_addr()?.port(),
        lockstep: true,
        speed: 0.0,
        lockstep_timeout: Duration::from_millis(500),
        duration_s: Some(cfg.max_time_s + 5.0),
        tlog_onboard: if cfg.patrol { None } else { cfg.tlog.clone() },
        wait_for_takeover: Some(Duration::from_secs(10)),
        ..ServerConfig::default()
    };
    let (tx, rx) = tokio::sync::oneshot::channel();
    let sim_stop = stop.clone();
    let sim = tokio::spawn(async move {
        let mut tx = Some(tx);
        run(
            sitl,
            server,
            |bound| {
                if let Some(t) = tx.take() {
                    let _ = t.send(bound.to_vec());
                }
            },
            sim_stop,
        )
        .await
    });
    let bound = rx.await.map_err(|_| FlyError::Task("the simulator did not start".into()))?;
    let mut bridges = Vec::new();
    for (i, c) in cfg.bridges.iter().enumerate() {
        // Each bridge sends as its own system, so the sim's COMMAND_ACKs to it are its own.
        let c = BridgeConfig { source_system: 255 - i as u8, ..c.clone() };
        let mut b = Bridge::try_new(c, cfg.model.clone())?;
        b.set_goal(targets[i] - homes[i], world.vehicles[i].target_yaw_rad, &mut Vec::new());
        let ep = Endpoint::Out(link_of(&bound, (i + 1) as u8, LinkKind::Onboard)?);
        bridges.push(tokio::spawn(run_bridge(
            b,
            LinkOptions::new(ep, 255 - i as u8, BRIDGE_COMPID),
            stop.clone(),
            |_| {},
        )));
    }
    let gcs: Vec<SocketAddr> =
        (0..n).map(|i| link_of(&bound, (i + 1) as u8, LinkKind::Gcs)).collect::<Result<_, _>>()?;
    let header = MavHeader { system_id: u32::from(MONITOR.0), component_id: MONITOR.1, sequence: 0 };
    // Ground truth at 50 Hz on every GCS link, and none of the GCS streams the monitor does
    // not read (the sim built, checksummed and sent them 50 times a second per vehicle for
    // nothing: issue #16). The onboard links, the bridges' own, keep PX4's defaults.
    for (i, addr) in gcs.iter().enumerate() {
        let target = ((i + 1) as u8, 1);
        let mut reqs = vec![set_message_interval(target, ids::FIELDPILOT_GROUND_TRUTH, 20_000.0)];
        reqs.extend(UNREAD_GCS_STREAMS.iter().map(|id| set_message_interval(target, *id, -1.0)));
        for req in &reqs {
            monitor.send_to(&encode_v2(header, req), addr).await?;
        }
    }
    let mut runs = vec![VehicleRun { min_clearance_m: f64::INFINITY, ..VehicleRun::default() }; n];
    let mut texts = crate::wire::messages::TextAssembler::default();
    let mut buf = vec![0u8; 65536];
    let mut frames: Vec<Frame> = Vec::new();
    let mut sim_t = 0.0;
    // Patrol: the current goal of each vehicle (true = its target).
    let mut to_target = vec![true; n];
    let mut rss: Vec<(f64, u64)> = Vec::new();
    let mut gotos: Vec<(usize, Vec3)> = Vec::new();
    let patrol_end =
        |i: usize, to_target: bool| if to_target { targets[i] } else { Vec3::from(world.vehicles[i].start_m) };
    let wall_limit = if cfg.patrol { cfg.max_time_s } else { 120.0 };
    let deadline = Instant::now() + Duration::from_secs_f64(wall_limit);
    while sim_t < cfg.max_time_s && Instant::now() < deadline {
        if !cfg.patrol && runs.iter().all(|r| r.reached_s.is_some() || r.collided.is_some()) {
            break;
        }
        let Ok(Ok((len, _))) = tokio::time::timeout(Duration::from_secs(2), monitor.recv_from(&mut buf)).await else {
            continue;
        };
        frames.clear();
        decode(&buf[..len], &mut frames);
        for f in &frames {
            let i = (f.header.system_id as usize).wrapping_sub(1);
            if i >= n {
                continue;
            }
            let r = &mut runs[i];
            match &f.msg {
                Msg::Own(own::MavMessage::FIELDPILOT_GROUND_TRUTH(g)) => {
                    let t = f64::from(g.time_boot_ms) / 1000.0;
                    sim_t = f64::max(sim_t, t);
                    let ned = Vec3::new(f64::from(g.position[0]), f64::from(g.position[1]), f64::from(g.position[2]));
                    let p = homes[i] + ned_to_enu(&ned);
                    if !cfg.patrol && r.path.last().is_none_or(|(t0, _)| t > *t0) {
                        r.path.push((t, p));
                    }
                    r.min_clearance_m = r.min_clearance_m.min(f64::from(g.min_clearance));
                    if cfg.patrol && r.collided.is_none() && (p - patrol_end(i, to_target[i])).norm() <= REACH_M {
                        r.legs += 1;
                        to_target[i] = !to_target[i];
                        gotos.push((i, patrol_end(i, to_target[i])));
                    } else if !cfg.patrol
                        && r.reached_s.is_none()
                        && r.collided.is_none()
                        && (p - targets[i]).norm() <= REACH_M
                    {
                        r.reached_s = Some(t);
                    }
                }
                Msg::Std(m::MavMessage::STATUSTEXT(t))
                    if cfg.patrol
                        && matches!(
                            t.severity,
                            m::MavSeverity::MAV_SEVERITY_WARNING
                                | m::MavSeverity::MAV_SEVERITY_ERROR
                                | m::MavSeverity::MAV_SEVERITY_CRITICAL
                        ) =>
                {
                    let from = (f.header.system_id as u8, f.header.component_id);
                    if let Some(text) = texts.push(from, t) {
                        on_event(FlyEvent::Warning { time_s: sim_t, from, text });
                    }
                }
                Msg::Own(own::MavMessage::FIELDPILOT_COLLISION(c)) if r.collided.is_none() && r.reached_s.is_none() => {
                    r.collided = Some((f64::from(c.time_boot_ms) / 1000.0, format!("{:?} {}", c.hit, c.index)));
                }
                _ => {}
            }
        }
        for (i, goal) in gotos.drain(..) {
            // A new goal for vehicle i's bridge, through the sim's GCS link (forwarded to the
            // onboard link as PX4 forwards what is not for the autopilot).
            let ned = enu_to_ned(&(goal - homes[i]));
            let goto = position_target_local_ned(
                ((i + 1) as u8, BRIDGE_COMPID),
                [ned.x as f32, ned.y as f32, ned.z as f32],
                f32::NAN,
            );
            monitor.send_to(&encode_v2(header, &goto), gcs[i]).await?;
        }
        if cfg.patrol
            && sim_t >= 600.0 * (rss.len() + 1) as f64
            && let Some(kib) = rss_kib()
        {
            rss.push((sim_t, kib));
            on_event(FlyEvent::Memory {
                time_s: sim_t,
                wall_s: wall.elapsed().as_secs_f64(),
                legs: runs.iter().map(|r| r.legs).collect(),
                rss_kib: kib,
            });
        }
    }
    stop.store(true, Ordering::Relaxed);
    let server = sim.await.map_err(|e| FlyError::Task(format!("simulator task: {e}")))??;
    for b in bridges {
        let _ = b.await;
    }
    Ok(FlyReport { vehicles: runs, server, rss, wall_s: wall.elapsed().as_secs_f64() })
}
