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
use crate::wire::MavId;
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
const MONITOR: MavId = MavId::new(254, 190);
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
        from: MavId,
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
    let wall = Instant::now();
    let monitor = tokio::net::UdpSocket::bind("127.0.0.1:0").await?;
    let stop = Arc::new(AtomicBool::new(false));
    let (sim, bound) = start_sim(&cfg, monitor.local_addr()?.port(), stop.clone()).await?;
    let mut watch = Monitor::new(world, cfg.patrol);
    let bridges = start_bridges(&cfg, &watch, &bound, &stop)?;
    let gcs: Vec<SocketAddr> =
        (0..n).map(|i| link_of(&bound, (i + 1) as u8, LinkKind::Gcs)).collect::<Result<_, _>>()?;
    let header = MavHeader { system_id: u32::from(MONITOR.system), component_id: MONITOR.component, sequence: 0 };
    quiet_gcs_streams(&monitor, header, &gcs).await?;
    let mut buf = vec![0u8; 65536];
    let mut frames: Vec<Frame> = Vec::new();
    let mut rss: Vec<(f64, u64)> = Vec::new();
    let mut gotos: Vec<(usize, Vec3)> = Vec::new();
    let wall_limit = if cfg.patrol { cfg.max_time_s } else { 120.0 };
    let deadline = Instant::now() + Duration::from_secs_f64(wall_limit);
    while watch.sim_time_s() < cfg.max_time_s && Instant::now() < deadline && !watch.done() {
        let Ok(Ok((len, _))) = tokio::time::timeout(Duration::from_secs(2), monitor.recv_from(&mut buf)).await else {
            continue;
        };
        frames.clear();
        decode(&buf[..len], &mut frames);
        for f in &frames {
            if let Some(e) = watch.on_frame(f, &mut gotos) {
                on_event(e);
            }
        }
        for (i, goal) in gotos.drain(..) {
            // A new goal for vehicle i's bridge, through the sim's GCS link (forwarded to the
            // onboard link as PX4 forwards what is not for the autopilot).
            let ned = enu_to_ned(&(goal - watch.homes[i]));
            let goto = position_target_local_ned(
                MavId::new((i + 1) as u8, BRIDGE_COMPID),
                [ned.x as f32, ned.y as f32, ned.z as f32],
                f32::NAN,
            );
            monitor.send_to(&encode_v2(header, &goto), gcs[i]).await?;
        }
        let sim_t = watch.sim_time_s();
        if cfg.patrol
            && sim_t >= 600.0 * (rss.len() + 1) as f64
            && let Some(kib) = rss_kib()
        {
            rss.push((sim_t, kib));
            let legs = watch.runs.iter().map(|r| r.legs).collect();
            on_event(FlyEvent::Memory { time_s: sim_t, wall_s: wall.elapsed().as_secs_f64(), legs, rss_kib: kib });
        }
    }
    stop.store(true, Ordering::Relaxed);
    let server = sim.await.map_err(|e| FlyError::Task(format!("simulator task: {e}")))??;
    for b in bridges {
        let _ = b.await;
    }
    Ok(FlyReport { vehicles: watch.runs, server, rss, wall_s: wall.elapsed().as_secs_f64() })
}

/// The simulator task, in lockstep, its GCS links sent to the monitor's port; with the links
/// it bound once it is ready.
async fn start_sim(
    cfg: &FlyConfig,
    monitor_port: u16,
    stop: Arc<AtomicBool>,
) -> Result<(SimTask, Vec<BoundLink>), FlyError> {
    let mut sc = SitlConfig::new(cfg.world.clone(), cfg.model.clone());
    sc.start_on_ground = false;
    sc.seed = cfg.seed;
    sc.realism = cfg.realism;
    let sitl = Sitl::try_new(sc)?;
    let server = ServerConfig {
        onboard_port: 0,
        gcs_port: 0,
        gcs_remote: monitor_port,
        lockstep: true,
        speed: 0.0,
        lockstep_timeout: Duration::from_millis(500),
        duration_s: Some(cfg.max_time_s + 5.0),
        tlog_onboard: if cfg.patrol { None } else { cfg.tlog.clone() },
        wait_for_takeover: Some(Duration::from_secs(10)),
        ..ServerConfig::default()
    };
    let (tx, rx) = tokio::sync::oneshot::channel();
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
            stop,
        )
        .await
    });
    let bound = rx.await.map_err(|_| FlyError::Task("the simulator did not start".into()))?;
    Ok((sim, bound))
}

/// The simulator task's handle.
type SimTask = tokio::task::JoinHandle<Result<RunSummary, std::io::Error>>;

/// One bridge task per vehicle on its onboard link, each with its goal set.
fn start_bridges(
    cfg: &FlyConfig,
    watch: &Monitor,
    bound: &[BoundLink],
    stop: &Arc<AtomicBool>,
) -> Result<Vec<tokio::task::JoinHandle<std::io::Result<super::bridge_server::BridgeSummary>>>, FlyError> {
    let mut bridges = Vec::new();
    for (i, c) in cfg.bridges.iter().enumerate() {
        // Each bridge sends as its own system, so the sim's COMMAND_ACKs to it are its own.
        let c = BridgeConfig { source_system: 255 - i as u8, ..c.clone() };
        let mut b = Bridge::try_new(c, cfg.model.clone())?;
        b.set_goal(watch.targets[i] - watch.homes[i], cfg.world.vehicles[i].target_yaw_rad, &mut Vec::new());
        let ep = Endpoint::Out(link_of(bound, (i + 1) as u8, LinkKind::Onboard)?);
        let options = LinkOptions::new(ep, 255 - i as u8, BRIDGE_COMPID);
        bridges.push(tokio::spawn(run_bridge(b, options, stop.clone(), |_| {})));
    }
    Ok(bridges)
}

/// Ground truth at 50 Hz on every GCS link, and none of the GCS streams the monitor does not
/// read (the sim built, checksummed and sent them 50 times a second per vehicle for nothing:
/// issue #16). The onboard links, the bridges' own, keep PX4's defaults.
async fn quiet_gcs_streams(
    monitor: &tokio::net::UdpSocket,
    header: MavHeader,
    gcs: &[SocketAddr],
) -> Result<(), FlyError> {
    for (i, addr) in gcs.iter().enumerate() {
        let target = MavId::new((i + 1) as u8, 1);
        let mut reqs = vec![set_message_interval(target, ids::FIELDPILOT_GROUND_TRUTH, 20_000.0)];
        reqs.extend(UNREAD_GCS_STREAMS.iter().map(|id| set_message_interval(target, *id, -1.0)));
        for req in &reqs {
            monitor.send_to(&encode_v2(header, req), addr).await?;
        }
    }
    Ok(())
}

/// The ground-station monitor of `fly`, pure: fed the frames of the GCS links, it keeps each
/// vehicle's run (track, clearance, reached, collided, patrol legs), assembles the warnings,
/// and on patrol says which goal each vehicle's bridge is to be sent next.
#[derive(Debug)]
pub struct Monitor {
    patrol: bool,
    homes: Vec<Vec3>,
    targets: Vec<Vec3>,
    starts: Vec<Vec3>,
    runs: Vec<VehicleRun>,
    /// Patrol: the current goal of each vehicle (true = its target).
    to_target: Vec<bool>,
    texts: crate::wire::messages::TextAssembler,
    sim_t: f64,
}

impl Monitor {
    /// A monitor of `world`'s vehicles (system ids 1..=N), flying to their targets or, with
    /// `patrol`, back and forth.
    pub fn new(world: &World, patrol: bool) -> Self {
        let n = world.vehicles.len();
        let floor = world.room.floor_m;
        Self {
            patrol,
            homes: world.vehicles.iter().map(|v| Vec3::new(v.start_m[0], v.start_m[1], floor)).collect(),
            targets: world.vehicles.iter().map(|v| Vec3::from(v.target_m)).collect(),
            starts: world.vehicles.iter().map(|v| Vec3::from(v.start_m)).collect(),
            runs: vec![VehicleRun { min_clearance_m: f64::INFINITY, ..VehicleRun::default() }; n],
            to_target: vec![true; n],
            texts: crate::wire::messages::TextAssembler::default(),
            sim_t: 0.0,
        }
    }

    /// The latest simulated time seen (s).
    pub fn sim_time_s(&self) -> f64 {
        self.sim_t
    }

    /// Every vehicle reached its target or collided (never on patrol).
    pub fn done(&self) -> bool {
        !self.patrol && self.runs.iter().all(|r| r.reached_s.is_some() || r.collided.is_some())
    }

    /// The runs so far, in world order.
    pub fn runs(&self) -> &[VehicleRun] {
        &self.runs
    }

    /// One frame of a GCS link: a patrol's next goals are appended to `gotos` as (vehicle
    /// index, world ENU position); a warning on patrol is returned.
    pub fn on_frame(&mut self, f: &Frame, gotos: &mut Vec<(usize, Vec3)>) -> Option<FlyEvent> {
        let i = (f.header.system_id as usize).wrapping_sub(1);
        if i >= self.runs.len() {
            return None;
        }
        match &f.msg {
            Msg::Own(own::MavMessage::FIELDPILOT_GROUND_TRUTH(g)) => self.on_truth(i, g, gotos),
            Msg::Std(m::MavMessage::STATUSTEXT(t))
                if self.patrol
                    && matches!(
                        t.severity,
                        m::MavSeverity::MAV_SEVERITY_WARNING
                            | m::MavSeverity::MAV_SEVERITY_ERROR
                            | m::MavSeverity::MAV_SEVERITY_CRITICAL
                    ) =>
            {
                let from = MavId::new(f.header.system_id as u8, f.header.component_id);
                let text = self.texts.push(from, t)?;
                return Some(FlyEvent::Warning { time_s: self.sim_t, from, text });
            }
            Msg::Own(own::MavMessage::FIELDPILOT_COLLISION(c)) => {
                let r = &mut self.runs[i];
                if r.collided.is_none() && r.reached_s.is_none() {
                    r.collided = Some((f64::from(c.time_boot_ms) / 1000.0, format!("{:?} {}", c.hit, c.index)));
                }
            }
            _ => {}
        }
        None
    }

    fn patrol_end(&self, i: usize) -> Vec3 {
        if self.to_target[i] { self.targets[i] } else { self.starts[i] }
    }

    fn on_truth(&mut self, i: usize, g: &own::FIELDPILOT_GROUND_TRUTH_DATA, gotos: &mut Vec<(usize, Vec3)>) {
        let t = f64::from(g.time_boot_ms) / 1000.0;
        self.sim_t = f64::max(self.sim_t, t);
        let ned = Vec3::new(f64::from(g.position[0]), f64::from(g.position[1]), f64::from(g.position[2]));
        let p = self.homes[i] + ned_to_enu(&ned);
        let end = self.patrol_end(i);
        let (patrol, target) = (self.patrol, self.targets[i]);
        let r = &mut self.runs[i];
        if !patrol && r.path.last().is_none_or(|(t0, _)| t > *t0) {
            r.path.push((t, p));
        }
        r.min_clearance_m = r.min_clearance_m.min(f64::from(g.min_clearance));
        if patrol && r.collided.is_none() && (p - end).norm() <= REACH_M {
            r.legs += 1;
            self.to_target[i] = !self.to_target[i];
            gotos.push((i, self.patrol_end(i)));
        } else if !patrol && r.reached_s.is_none() && r.collided.is_none() && (p - target).norm() <= REACH_M {
            r.reached_s = Some(t);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::messages::statustext;
    use mavlink::MavlinkVersion;

    fn frame(system: u8, msg: Msg) -> Frame {
        let header = MavHeader { system_id: u32::from(system), component_id: 1, sequence: 0 };
        Frame { header, version: MavlinkVersion::V2, msg, signed: false }
    }

    /// Ground truth of vehicle `system` at `t` s, at world position `p` (ENU) over its home.
    fn truth(m: &Monitor, system: u8, t: f64, p: Vec3, clearance: f32) -> Frame {
        let ned = enu_to_ned(&(p - m.homes[usize::from(system) - 1]));
        frame(
            system,
            Msg::Own(own::MavMessage::FIELDPILOT_GROUND_TRUTH(own::FIELDPILOT_GROUND_TRUTH_DATA {
                time_boot_ms: (t * 1000.0) as u32,
                position: [ned.x as f32, ned.y as f32, ned.z as f32],
                min_clearance: clearance,
                ..Default::default()
            })),
        )
    }

    fn collision(system: u8, t: f64) -> Frame {
        frame(
            system,
            Msg::Own(own::MavMessage::FIELDPILOT_COLLISION(own::FIELDPILOT_COLLISION_DATA {
                time_boot_ms: (t * 1000.0) as u32,
                index: 3,
                hit: own::FieldpilotHit::FIELDPILOT_HIT_CYLINDER,
                ..Default::default()
            })),
        )
    }

    fn two_vehicles() -> World {
        let mut w = crate::world::scenario::single_agent(1).unwrap();
        let mut other = w.vehicles[0].clone();
        other.start_m[1] += 2.0;
        other.target_m[1] += 2.0;
        w.vehicles.push(other);
        w
    }

    #[test]
    fn the_monitor_records_tracks_reaches_and_collisions() {
        let w = two_vehicles();
        let mut m = Monitor::new(&w, false);
        let mut gotos = Vec::new();
        let (start, target) = (Vec3::from(w.vehicles[0].start_m), m.targets[0]);
        // (frame) in → (sim time, done) out.
        let feed = [
            (truth(&m, 1, 0.02, start, 2.0), 0.02, false),
            (truth(&m, 1, 0.02, start, 2.0), 0.02, false), // a duplicate: not a second sample
            (truth(&m, 2, 0.04, Vec3::from(w.vehicles[1].start_m), 1.5), 0.04, false),
            (truth(&m, 1, 5.0, target + Vec3::new(0.05, 0.0, 0.0), 0.7), 5.0, false),
            (collision(2, 6.0), 5.0, true),
            (
                Frame { header: MavHeader { system_id: 9, ..Default::default() }, ..truth(&m, 1, 7.0, start, 0.0) },
                5.0,
                true,
            ), // not one of ours
            (collision(1, 8.0), 5.0, true), // after reaching: not a collision
        ];
        for (k, (f, t, done)) in feed.into_iter().enumerate() {
            assert!(m.on_frame(&f, &mut gotos).is_none());
            assert_eq!((m.sim_time_s(), m.done()), (t, done), "after frame {k}");
        }
        let r = m.runs();
        assert_eq!((r[0].path.len(), r[0].reached_s, r[0].collided.as_ref()), (2, Some(5.0), None));
        assert!((r[0].min_clearance_m - 0.7).abs() < 1e-6);
        assert_eq!(r[1].collided.as_ref().map(|c| c.0), Some(6.0));
        assert!(r[1].reached_s.is_none() && gotos.is_empty());
    }

    #[test]
    fn on_patrol_each_end_sends_the_next_goal_and_warnings_are_said() {
        let w = two_vehicles();
        let mut m = Monitor::new(&w, true);
        let mut gotos = Vec::new();
        let (start, target) = (Vec3::from(w.vehicles[0].start_m), m.targets[0]);
        for (t, p) in [(1.0, target), (1.1, target), (2.0, start), (3.0, target)] {
            let f = truth(&m, 1, t, p, 1.0);
            m.on_frame(&f, &mut gotos);
        }
        // Target → back to start → target again → start: a goal per end reached, none twice.
        assert_eq!(gotos, [(0, start), (0, target), (0, start)]);
        assert_eq!(m.runs()[0].legs, 3);
        assert!(m.runs()[0].path.is_empty() && !m.done(), "a patrol keeps no track and never ends");
        let warn = statustext(m::MavSeverity::MAV_SEVERITY_WARNING, "fieldpilot: holding, stale data");
        let info = statustext(m::MavSeverity::MAV_SEVERITY_INFO, "fieldpilot: flying with avoidance");
        assert!(m.on_frame(&frame(2, info[0].clone()), &mut gotos).is_none());
        let said = m.on_frame(&frame(2, warn[0].clone()), &mut gotos);
        assert_eq!(
            said,
            Some(FlyEvent::Warning {
                time_s: 3.0,
                from: MavId::new(2, 1),
                text: "fieldpilot: holding, stale data".into()
            })
        );
    }
}
