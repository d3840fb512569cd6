//! `fieldpilot sim`'s autopilot: N simulated quadrotors that behave on MAVLink like PX4
//! SITL vehicles (modes, arming, commands with COMMAND_ACK, offboard setpoints with the
//! proof-of-life timeout, the mission and parameter protocols, PX4's telemetry streams).
//!
//! Pure: no sockets, no clock. The shell (`link::sim_server`) feeds it decoded frames with
//! the link they came from and calls [`Sitl::step`] once per control period; everything
//! it wants sent comes back as [`Outgoing`] messages. Simulated time is the only time, so
//! a run is deterministic given the order of the frames it is fed (lockstep guarantees
//! that order over UDP).
//!
//! Links: vehicle i has link `2i` (onboard/API, PX4's 14580+i → 14540+i) and link `2i+1`
//! (GCS, PX4's 18570+i → 14550).

mod arming;
mod autopilot;
mod commands;
mod failsafe;
mod flight;
mod messages;
mod mission_exec;
mod mission_server;
mod nav;
pub mod pacing;
pub mod params;
mod progress;
mod rtl;
mod setpoints;
mod stats;
mod telemetry;

use crate::error::ConfigError;
use crate::estimate::{Estimate, Estimator};
use crate::math::Vec3;
use crate::mission::{Geo, PX4_SITL_HOME};
use crate::rng::{ComponentRng, component_rng};
use crate::sensors::ScanConfig;
use crate::sim::{Realism, Sim, SimConfig, VehicleStatus};
use crate::vehicle::{MotorCommand, Quadrotor};
use crate::wind::WindParams;
use crate::wire::Msg;
use crate::wire::frame::Frame;
use crate::world::World;
use autopilot::Autopilot;
pub use autopilot::InnerLoop;
use mavlink::Message as _;
use messages::Event;
pub use setpoints::SetpointRejection;
pub use stats::SitlStats;

use crate::wire::Px4Mode;
use crate::wire::ids::{PROXIMITY_MESSAGES, STATE_MESSAGES};

/// A lockstep re-send repeats the state messages (a tick that sent one of them owes a
/// setpoint) and the proximity ones.
fn lockstep_message(id: u32) -> bool {
    STATE_MESSAGES.contains(&id) || PROXIMITY_MESSAGES.contains(&id)
}

/// The message of `e` when it goes out on `link` and `pick` takes its id.
fn onboard_msg(e: &Event, link: usize, pick: impl Fn(u32) -> bool) -> Option<&Msg> {
    match e {
        Event::Send { link: l, msg } if *l == link && pick(msg.message_id()) => Some(msg),
        _ => None,
    }
}

/// MAV_COMP_ID_AUTOPILOT1.
pub const AUTOPILOT_COMPID: u8 = 1;

/// Simulator settings.
#[derive(Debug, Clone)]
pub struct SitlConfig {
    /// The world: cylinders and one vehicle per entry (its start x, y is where it stands).
    pub world: World,
    /// The vehicle model (every vehicle flies it).
    pub model: Quadrotor,
    /// Geodetic position of the world origin (x = y = 0 on the floor).
    pub origin: Geo,
    /// Master seed (sensor noise).
    pub seed: u64,
    /// Wall-clock UNIX time at boot (µs), for SYSTEM_TIME only; the shell injects it.
    pub unix_boot_us: u64,
    /// Controller for the autopilot's own modes (takeoff, hold, mission, land, RTL).
    pub inner_loop: InnerLoop,
    /// Start vehicles on the floor (PX4 SITL) rather than at their world start height.
    pub start_on_ground: bool,
    /// The estimate each autopilot flies on and reports, and the wind (issue #28); the truth
    /// in still air by default. The noise of vehicle i is drawn from `(seed, "estimate/vehicle/i")`,
    /// its gusts from `(seed, "wind/vehicle/i")`.
    pub realism: Realism,
}

impl SitlConfig {
    /// The world with the CF2X model, PX4's SITL home, vehicles on the ground.
    pub fn new(world: World, model: Quadrotor) -> Self {
        Self {
            world,
            model,
            origin: PX4_SITL_HOME,
            seed: 0,
            unix_boot_us: 0,
            inner_loop: InnerLoop::Drl,
            start_on_ground: true,
            realism: Realism::OFF,
        }
    }
}

/// A message to send.
#[derive(Debug, Clone, PartialEq)]
pub struct Outgoing {
    /// Link index (see the module docs).
    pub link: usize,
    /// Sender system id.
    pub system_id: u8,
    /// Sender component id.
    pub component_id: u8,
    /// For forwarded frames, the sender's sequence number; `None` = the link's own counter.
    pub sequence: Option<u8>,
    /// The message.
    pub msg: Msg,
}

/// The simulator: physics of every vehicle plus one autopilot each.
#[derive(Debug)]
pub struct Sitl {
    sim: Sim,
    pilots: Vec<Autopilot>,
    scan_rngs: Vec<ComponentRng>,
    origin: Geo,
    unix_boot_us: u64,
    stats: SitlStats,
    scan: ScanConfig,
    /// Per vehicle: the state and proximity messages of the last tick that sent a state
    /// message, exactly as sent, for lockstep re-sends (a copy, so a re-send never draws
    /// sensor noise and never changes the run).
    lockstep_msgs: Vec<Vec<Msg>>,
    /// Per vehicle: time_boot_ms of those messages.
    lockstep_ms: Vec<u32>,
    /// Per vehicle: the estimator (none for the truth).
    estimators: Vec<Estimator>,
    /// Per vehicle: the wind its parameters last asked for (SIH_WIND_N, SIH_WIND_E, SIM_GUST).
    wind_params: Vec<[f32; 3]>,
    seed: u64,
}

impl Sitl {
    /// Builds the simulator.
    ///
    /// # Errors
    /// [`ConfigError`] for a world without vehicles or more than 254 of them.
    pub fn try_new(cfg: SitlConfig) -> Result<Self, ConfigError> {
        let n = cfg.world.vehicles.len();
        if n == 0 || n > 254 {
            return Err(ConfigError(format!("the sim needs 1 to 254 vehicles (got {n})")));
        }
        let mut sim = Sim::new(cfg.world.clone(), &cfg.model, SimConfig::default());
        sim.set_ground_contact(Some(1.0));
        sim.set_wind(cfg.realism.wind.as_ref(), cfg.seed);
        if cfg.start_on_ground {
            for i in 0..n {
                sim.land(i);
            }
        }
        let wind = cfg.realism.wind.map_or([0.0, 0.0, -1.0], |w| {
            let b = w.from_deg.to_radians();
            [(w.speed_mps * b.cos()) as f32, (w.speed_mps * b.sin()) as f32, w.gust_mps.map_or(-1.0, |g| g as f32)]
        });
        let pilots = (0..n)
            .map(|i| {
                let home = sim.vehicles()[i].state().position_m;
                let home = Vec3::new(home.x, home.y, cfg.world.room.floor_m);
                let mut a =
                    Autopilot::new(i, &cfg.model, cfg.inner_loop, home, cfg.world.room.ceiling_m, !cfg.start_on_ground);
                a.unix_boot_us = cfg.unix_boot_us;
                a.est = Estimate::truth(sim.vehicles()[i].state());
                for (name, v) in ["SIH_WIND_N", "SIH_WIND_E", "SIM_GUST"].into_iter().zip(wind) {
                    let _ = a.params.set(name, v);
                }
                a
            })
            .collect();
        let est = cfg.realism.estimate;
        let estimators = if est.is_truth() {
            Vec::new()
        } else {
            (0..n).map(|i| Estimator::new(est, component_rng(cfg.seed, &format!("estimate/vehicle/{i}")))).collect()
        };
        let scan_rngs = (0..n).map(|i| component_rng(cfg.seed, &format!("sitl/scan/{i}"))).collect();
        Ok(Self {
            sim,
            pilots,
            scan_rngs,
            origin: cfg.origin,
            unix_boot_us: cfg.unix_boot_us,
            stats: SitlStats::default(),
            scan: ScanConfig::default(),
            lockstep_msgs: vec![Vec::new(); n],
            lockstep_ms: vec![0; n],
            estimators,
            wind_params: vec![wind; n],
            seed: cfg.seed,
        })
    }

    /// Number of vehicles.
    pub fn vehicle_count(&self) -> usize {
        self.pilots.len()
    }

    /// Number of links (two per vehicle).
    pub fn link_count(&self) -> usize {
        2 * self.pilots.len()
    }

    /// Simulated time since boot (ms).
    pub fn time_boot_ms(&self) -> u32 {
        (self.sim.time_s() * 1000.0).round() as u32
    }

    /// UNIX time of the simulated present (µs): boot time plus simulated time, so tlogs of
    /// the same seeded run are identical.
    pub fn unix_time_us(&self) -> u64 {
        self.unix_boot_us + (self.sim.time_s() * 1e6).round() as u64
    }

    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        self.sim.time_s()
    }

    /// The physics (read-only: positions, statuses, the world).
    pub fn sim(&self) -> &Sim {
        &self.sim
    }

    /// Counters.
    pub fn stats(&self) -> SitlStats {
        self.stats
    }

    /// Flight mode of vehicle `i`.
    pub fn mode(&self, i: usize) -> Px4Mode {
        self.pilots[i].mode()
    }

    /// True when vehicle `i` is armed.
    pub fn armed(&self, i: usize) -> bool {
        self.pilots[i].armed()
    }

    /// Vehicle `i` is in OFFBOARD, armed, was sent its state this tick and has not answered
    /// it with a setpoint stamped with the current time (its `time_boot_ms` ≥ the sim's).
    fn owes_setpoint(&self, i: usize, now_ms: u32) -> bool {
        let p = &self.pilots[i];
        p.mode() == Px4Mode::Offboard && p.armed() && self.lockstep_ms[i] == now_ms && p.setpoint_stamp_ms() < now_ms
    }

    /// Lockstep: true while some vehicle owes its setpoint for this tick (and lockstep has
    /// not given up on it), i.e. the next tick would use a setpoint computed from an older
    /// state. A tick that streamed no state message at all owes nothing.
    pub fn waiting_for_setpoints(&self) -> bool {
        let now = self.time_boot_ms();
        (0..self.pilots.len()).any(|i| !self.pilots[i].offboard.lockstep_paused && self.owes_setpoint(i, now))
    }

    /// Lockstep timed out: stop waiting for the vehicles that did not answer until they
    /// answer in time again (so a dead companion cannot slow the sim to one tick per timeout,
    /// and its vehicle reaches the offboard-loss failsafe in simulated time).
    /// Each vehicle given up on says so on both links (STATUSTEXT warning).
    pub fn lockstep_timed_out(&mut self, out: &mut Vec<Outgoing>) {
        let now = self.time_boot_ms();
        for i in 0..self.pilots.len() {
            if self.owes_setpoint(i, now) && !self.pilots[i].offboard.lockstep_paused {
                self.pilots[i].offboard.lockstep_paused = true;
                let _in = self.pilots[i].span.clone().entered();
                tracing::warn!(target: "fieldpilot::sim", time_boot_ms = now, "lockstep timeout");
                let text = format!("Lockstep: no setpoint at {now} ms, not waiting");
                let mut ev = Vec::new();
                messages::say(&mut ev, crate::wire::dialect::std_msgs::MavSeverity::MAV_SEVERITY_WARNING, &text);
                self.apply(i, ev, out);
            }
        }
    }

    /// Lockstep's answer to a lost datagram: sends the last tick's state and proximity
    /// messages again (the same copies) to every vehicle that still owes its setpoint for
    /// this tick. A companion computer that already answered repeats its setpoint; one that
    /// missed the state answers now. Returns how many vehicles were re-sent to.
    pub fn resend_lockstep_state(&mut self, out: &mut Vec<Outgoing>) -> usize {
        let now = self.time_boot_ms();
        let mut n = 0;
        for i in 0..self.pilots.len() {
            if self.pilots[i].offboard.lockstep_paused || !self.owes_setpoint(i, now) {
                continue;
            }
            n += 1;
            self.stats.lockstep_resends += 1;
            let ev = self.lockstep_msgs[i].iter().map(|m| Event::Send { link: 2 * i, msg: m.clone() }).collect();
            self.apply(i, ev, out);
        }
        n
    }

    /// True when every vehicle is armed and in OFFBOARD.
    pub fn all_offboard(&self) -> bool {
        self.pilots.iter().all(|p| p.armed() && p.mode() == Px4Mode::Offboard)
    }

    /// Publishes the present state without advancing time: HEARTBEAT, OBSTACLE_DISTANCE,
    /// OBSTACLE_DISTANCE_3D and ODOMETRY on every onboard link (what a companion computer
    /// needs to answer).
    pub fn publish_state(&mut self, out: &mut Vec<Outgoing>) {
        let t = self.sim.time_s();
        for i in 0..self.pilots.len() {
            let mut ev = Vec::new();
            let ctx =
                telemetry::Ctx { origin: self.origin, unix_boot_us: self.unix_boot_us, time_s: t, scan: &self.scan };
            let noise = f64::from(self.pilots[i].params.get("SIM_PRX_NOISE"));
            let scan = telemetry::obstacle_distance(i, &self.sim, &ctx, noise, &mut self.scan_rngs[i]);
            ev.push(Event::Send { link: 2 * i, msg: scan });
            use crate::wire::ids;
            for id in [ids::HEARTBEAT, ids::OBSTACLE_DISTANCE_3D, ids::ODOMETRY] {
                if let Some(msgs) = self.pilots[i].build(id, &self.sim, self.origin, self.unix_boot_us, t) {
                    for msg in msgs {
                        ev.push(Event::Send { link: 2 * i, msg });
                    }
                }
            }
            self.apply(i, ev, out);
        }
    }

    /// A command whose id the dialect cannot name arrived on `link` (see
    /// [`UnknownCommand`](crate::wire::frame::UnknownCommand)): true when it is for this link's autopilot, which then
    /// answers MAV_RESULT_UNSUPPORTED as PX4 does (the shell builds that ACK from the raw id).
    pub fn unknown_command(&mut self, link: usize, uc: &crate::wire::frame::UnknownCommand) -> bool {
        let own_sys = (link / 2 + 1) as u8;
        let ours = link / 2 < self.pilots.len()
            && (uc.target_system == own_sys || uc.target_system == 0)
            && (uc.target_component == AUTOPILOT_COMPID || uc.target_component == 0);
        if ours {
            self.stats.unknown_commands += 1;
        }
        ours
    }

    /// Handles one frame received on `link`.
    pub fn handle(&mut self, link: usize, frame: &Frame, out: &mut Vec<Outgoing>) {
        let i = link / 2;
        if i >= self.pilots.len() {
            return;
        }
        self.stats.handled += 1;
        let own_sys = (i + 1) as u8;
        let target_sys = crate::wire::frame::target_system(&frame.msg);
        let target_comp = crate::wire::frame::target_component(&frame.msg);
        // PX4 with forwarding on: anything not addressed to the autopilot alone goes to the
        // vehicle's other link, unchanged.
        let for_us_only = target_sys == Some(own_sys) && target_comp == Some(AUTOPILOT_COMPID);
        let from_self = frame.header.system_id == u32::from(own_sys) && frame.header.component_id == AUTOPILOT_COMPID;
        if !for_us_only && !from_self {
            self.stats.forwarded += 1;
            out.push(Outgoing {
                link: link ^ 1,
                system_id: frame.header.system_id as u8,
                component_id: frame.header.component_id,
                sequence: Some(frame.header.sequence),
                msg: frame.msg.clone(),
            });
        }
        let addressed = match (target_sys, target_comp) {
            (None, _) => true,
            (Some(s), c) => (s == 0 || s == own_sys) && c.is_none_or(|c| c == 0 || c == AUTOPILOT_COMPID),
        };
        if !addressed {
            if target_sys.is_some_and(|s| s != 0 && s != own_sys) {
                self.stats.other_system += 1;
            }
            return;
        }
        let ctx = autopilot::Ctx {
            link,
            peer_sys: frame.header.system_id as u8,
            peer_comp: frame.header.component_id,
            time_s: self.sim.time_s(),
            origin: self.origin,
            unix_boot_us: self.unix_boot_us,
        };
        let mut events = Vec::new();
        let _in = self.pilots[i].span.clone().entered();
        self.pilots[i].handle(&ctx, &frame.msg, &self.sim, &mut events, &mut self.stats);
        self.apply(i, events, out);
    }

    fn apply(&mut self, i: usize, events: Vec<Event>, out: &mut Vec<Outgoing>) {
        for e in events {
            match e {
                Event::Send { link, msg } => {
                    out.push(Outgoing {
                        link,
                        system_id: (i + 1) as u8,
                        component_id: AUTOPILOT_COMPID,
                        sequence: None,
                        msg,
                    });
                }
                Event::Both(msg) => {
                    for link in [2 * i, 2 * i + 1] {
                        out.push(Outgoing {
                            link,
                            system_id: (i + 1) as u8,
                            component_id: AUTOPILOT_COMPID,
                            sequence: None,
                            msg: msg.clone(),
                        });
                    }
                }
            }
        }
    }

    /// A vehicle whose SIH_WIND_N, SIH_WIND_E or SIM_GUST changed gets that wind from now on.
    fn follow_wind_params(&mut self) {
        for i in 0..self.pilots.len() {
            let p = &self.pilots[i].params;
            let now = [p.get("SIH_WIND_N"), p.get("SIH_WIND_E"), p.get("SIM_GUST")];
            if now != self.wind_params[i] {
                self.wind_params[i] = now;
                let (n, e) = (f64::from(now[0]), f64::from(now[1]));
                let w = WindParams {
                    gust_mps: (now[2] >= 0.0).then_some(f64::from(now[2])),
                    ..WindParams::new(n.hypot(e), e.atan2(n).to_degrees().rem_euclid(360.0))
                };
                self.sim.set_vehicle_wind(i, &w, self.seed);
            }
        }
    }

    /// Advances one control period (20 ms): every autopilot computes its motor command from
    /// the state now, the physics steps, collisions are reported, then telemetry that is due
    /// goes out.
    pub fn step(&mut self, out: &mut Vec<Outgoing>) {
        let n = self.pilots.len();
        let t = self.sim.time_s();
        let dt = self.sim.config().control_dt();
        let mut commands: Vec<MotorCommand> = Vec::with_capacity(n);
        let mut events: Vec<Vec<Event>> = vec![Vec::new(); n];
        self.follow_wind_params();
        for (i, ev) in events.iter_mut().enumerate() {
            let v = &self.sim.vehicles()[i];
            let landed = v.status() == VehicleStatus::Landed;
            let believed = self.pilots[i].est.state;
            let tick = flight::Tick { state: &believed, landed, time_s: t, dt_s: dt, origin: self.origin };
            let _in = self.pilots[i].span.clone().entered();
            commands.push(self.pilots[i].control(&tick, ev));
        }
        let hits = self.sim.step(&commands);
        for i in 0..n {
            let truth = self.sim.vehicles()[i].state();
            self.pilots[i].est = match self.estimators.get_mut(i) {
                Some(e) => e.step(truth, dt),
                None => Estimate::truth(truth),
            };
        }
        for h in hits {
            let _in = self.pilots[h.vehicle].span.clone().entered();
            self.pilots[h.vehicle].crashed(&h, &self.sim, &mut events[h.vehicle]);
        }
        let t = self.sim.time_s();
        for (i, ev) in events.iter_mut().enumerate() {
            let landed = self.sim.vehicles()[i].status() == VehicleStatus::Landed;
            let _in = self.pilots[i].span.clone().entered();
            self.pilots[i].after_step(landed, t, ev);
        }
        let ctx = telemetry::Ctx { origin: self.origin, unix_boot_us: self.unix_boot_us, time_s: t, scan: &self.scan };
        let now_ms = self.time_boot_ms();
        for (i, ev) in events.iter_mut().enumerate() {
            self.pilots[i].telemetry_due(&self.sim, &ctx, &mut self.scan_rngs[i], ev);
            if ev.iter().any(|e| onboard_msg(e, 2 * i, |id| STATE_MESSAGES.contains(&id)).is_some()) {
                // Refilled in place: no allocation per tick once the buffer has grown.
                let cache = &mut self.lockstep_msgs[i];
                cache.clear();
                cache.extend(ev.iter().filter_map(|e| onboard_msg(e, 2 * i, lockstep_message)).cloned());
                self.lockstep_ms[i] = now_ms;
            }
        }
        for (i, ev) in events.into_iter().enumerate() {
            self.apply(i, ev, out);
        }
    }
}
