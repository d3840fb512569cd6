//! The multi-vehicle simulation core: fixed-step physics at `physics_hz`, commands and
//! collision checks on a 50 Hz control grid, no clocks. [`Sim::step`] advances exactly one
//! control period; whoever drives it (a trial runner, the MAVLink simulator, lockstep)
//! owns time.

pub mod metrics;
pub mod replay;
mod trial;

pub use trial::{
    Outcome, Realism, Sensing, Trial, TrialLimits, TrialResult, TrialSetup, VehicleResult, run_trial, run_trial_sensed,
    run_trial_with,
};

use crate::error::ConfigError;
use crate::math::Vec3;
use crate::rng::component_rng;
use crate::sensors::Vehicle2d;
use crate::vehicle::lanes::{LANES, LaneModel, step_lanes};
use crate::vehicle::{AeroParams, AirLoad, MotorCommand, Quadrotor, RigidBodyState};
use crate::wind::{Gusts, WindParams};
use crate::world::{Hit, World, collision_among, collision_of, near_cylinders};

/// Control and physics rates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SimConfig {
    control_hz: u32,
    physics_hz: u32,
}

impl Default for SimConfig {
    /// 50 Hz control (the paper's 0.02 s step), 500 Hz physics.
    fn default() -> Self {
        Self { control_hz: 50, physics_hz: 500 }
    }
}

impl SimConfig {
    /// Checks that both rates are positive and physics is an integer multiple of control.
    ///
    /// # Errors
    /// [`ConfigError`] naming the problem.
    pub fn try_new(control_hz: u32, physics_hz: u32) -> Result<Self, ConfigError> {
        if control_hz == 0 || physics_hz == 0 {
            return Err(ConfigError("control and physics rates must be > 0 Hz".into()));
        }
        if !physics_hz.is_multiple_of(control_hz) {
            return Err(ConfigError(format!(
                "physics rate {physics_hz} Hz must be an integer multiple of the control rate {control_hz} Hz"
            )));
        }
        Ok(Self { control_hz, physics_hz })
    }

    /// Control rate (Hz).
    pub fn control_hz(&self) -> u32 {
        self.control_hz
    }

    /// Physics rate (Hz).
    pub fn physics_hz(&self) -> u32 {
        self.physics_hz
    }

    /// Control period (s).
    pub fn control_dt(&self) -> f64 {
        1.0 / f64::from(self.control_hz)
    }

    /// Physics step (s).
    pub fn physics_dt(&self) -> f64 {
        1.0 / f64::from(self.physics_hz)
    }

    /// Physics steps per control step.
    pub fn substeps(&self) -> u32 {
        self.physics_hz / self.control_hz
    }
}

/// Whether a vehicle is still flying.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VehicleStatus {
    /// Flying.
    Flying,
    /// Hit something; frozen where it hit, still an obstacle for the others.
    Crashed {
        /// What it hit.
        hit: Hit,
        /// Simulated time of the hit (s).
        time_s: f64,
    },
    /// The state stopped being finite (never expected for finite commands); frozen.
    Diverged {
        /// Simulated time (s).
        time_s: f64,
    },
    /// Resting on the floor (only with ground contact on, see [`Sim::set_ground_contact`]):
    /// held level and still until the rotors lift it.
    Landed,
}

/// One simulated vehicle.
#[derive(Debug, Clone)]
pub struct SimVehicle {
    model: Quadrotor,
    state: RigidBodyState,
    rpm_target: [f64; 4],
    status: VehicleStatus,
    rejected_commands: u64,
}

impl SimVehicle {
    /// Current state.
    pub fn state(&self) -> &RigidBodyState {
        &self.state
    }

    /// Its model.
    pub fn model(&self) -> &Quadrotor {
        &self.model
    }

    /// Flying, crashed or diverged.
    pub fn status(&self) -> VehicleStatus {
        self.status
    }

    /// Number of commands refused because they were not finite.
    pub fn rejected_commands(&self) -> u64 {
        self.rejected_commands
    }

    /// Steady-state rotor targets currently applied (rpm).
    pub fn rpm_target(&self) -> [f64; 4] {
        self.rpm_target
    }
}

/// A collision that happened during a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CollisionEvent {
    /// Index of the vehicle that collided.
    pub vehicle: usize,
    /// What it hit.
    pub hit: Hit,
    /// Simulated time (s).
    pub time_s: f64,
}

/// The world plus its vehicles, stepped together.
#[derive(Debug, Clone)]
pub struct Sim {
    config: SimConfig,
    world: World,
    vehicles: Vec<SimVehicle>,
    physics_steps: u64,
    touchdown_mps: Option<f64>,
    /// Several flying vehicles per RK4 call (issue #16, bitwise the one-at-a-time steps):
    /// when every vehicle flies the same model and the CPU has AVX.
    lanes: Option<LaneModel>,
    /// Per vehicle, the cylinders within reach of where it was at the start of the step,
    /// and that position (issue #16: the substeps' collision checks look at these only
    /// while the vehicle stays within [`NEAR_MARGIN_M`] of it; the same hits bit for bit).
    near: Vec<Vec<usize>>,
    near_at: Vec<Vec3>,
    /// Wind (issue #28), off unless set: each vehicle's gusts and the air load they make.
    wind: Option<SimWind>,
}

/// The wind of a simulation: one gust realisation per vehicle, sampled once per control
/// period, and the air each vehicle flies through over it.
#[derive(Debug, Clone)]
struct SimWind {
    params: Vec<WindParams>,
    gusts: Vec<Gusts>,
    air: Vec<AirLoad>,
    seed: u64,
    /// Winds changed since the first (each change's gusts get a stream of their own).
    changes: u64,
}

/// How far (horizontally) a vehicle may move within one control step before its list of
/// nearby cylinders is not used (m); a vehicle at 5 m/s moves 0.1 m in a 50 Hz step.
const NEAR_MARGIN_M: f64 = 0.25;

/// One RK4 step of every flying vehicle, [`LANES`] per call (padded with copies of the
/// first, whose results are dropped).
fn step_flying_in_lanes(lm: &LaneModel, vehicles: &mut [SimVehicle], dt: f64) {
    let mut idx = [0usize; LANES];
    let mut n = 0;
    let run = |idx: &[usize], vehicles: &mut [SimVehicle]| {
        let v = |l: usize| &vehicles[idx[l.min(idx.len() - 1)]];
        let next =
            step_lanes(lm, std::array::from_fn(|l| &v(l).state), std::array::from_fn(|l| &v(l).rpm_target), dt, false);
        for (l, &i) in idx.iter().enumerate() {
            vehicles[i].state = next[l];
        }
    };
    for i in 0..vehicles.len() {
        if vehicles[i].status != VehicleStatus::Flying {
            continue;
        }
        idx[n] = i;
        n += 1;
        if n == LANES {
            run(&idx, vehicles);
            n = 0;
        }
    }
    if n > 0 {
        run(&idx[..n], vehicles);
    }
}

/// Largest tilt at which touching the floor counts as a landing (rad, ≈ 29°).
const TOUCHDOWN_TILT_RAD: f64 = 0.5;

impl Sim {
    /// Every vehicle of `world` flies `model`, starting at rest at its start pose with
    /// rotors at hover speed.
    pub fn new(world: World, model: &Quadrotor, config: SimConfig) -> Self {
        let models = vec![model.clone(); world.vehicles.len()];
        Self::with_models(world, models, config)
    }

    /// One model per vehicle of `world`, in order.
    ///
    /// # Panics
    /// If `models.len()` differs from the number of vehicles in the world.
    pub fn with_models(world: World, models: Vec<Quadrotor>, config: SimConfig) -> Self {
        assert_eq!(models.len(), world.vehicles.len(), "one model per vehicle");
        let vehicles = world
            .vehicles
            .iter()
            .zip(models)
            .map(|(spec, model)| {
                let hover = model.params().hover_rpm();
                let s = RigidBodyState::at_rest(Vec3::from(spec.start_m), spec.start_yaw_rad, hover);
                SimVehicle {
                    model,
                    state: s,
                    rpm_target: [hover; 4],
                    status: VehicleStatus::Flying,
                    rejected_commands: 0,
                }
            })
            .collect::<Vec<SimVehicle>>();
        let lanes =
            (vehicles.len() > 1 && crate::cpu::has_avx() && vehicles.iter().all(|v| v.model == vehicles[0].model))
                .then(|| LaneModel::new(&vehicles[0].model));
        let n = vehicles.len();
        Self {
            config,
            world,
            vehicles,
            physics_steps: 0,
            touchdown_mps: None,
            lanes,
            near: vec![Vec::new(); n],
            near_at: vec![Vec3::zeros(); n],
            wind: None,
        }
    }

    /// Wind over every vehicle (issue #28; `None`, the default, is still air): a steady wind
    /// plus Dryden gusts ([`crate::wind`]), vehicle i's drawn from `(seed, "wind/vehicle/i")`,
    /// acting through each vehicle's drag — its file's, or, when its file sets none, the
    /// Crazyflie's rotor drag ([`AeroParams::FORSTER_ROTOR_DRAG`]), so that wind pushes.
    /// With wind, vehicles are stepped one at a time (the four-lane RK4 has no air load).
    pub fn set_wind(&mut self, wind: Option<&WindParams>, seed: u64) {
        let dt = self.config.control_dt();
        self.wind = wind.map(|p| SimWind {
            params: vec![*p; self.vehicles.len()],
            gusts: (0..self.vehicles.len())
                .map(|i| Gusts::new(p, dt, component_rng(seed, &format!("wind/vehicle/{i}"))))
                .collect(),
            seed,
            changes: 0,
            air: self
                .vehicles
                .iter()
                .map(|v| AirLoad {
                    air_world_mps: p.mean_world_mps(),
                    rotor_drag: if v.model.params().aero.has_drag() {
                        [0.0; 3]
                    } else {
                        AeroParams::FORSTER_ROTOR_DRAG
                    },
                })
                .collect(),
        });
    }

    /// Vehicle `i`'s wind from now on (the others' unchanged; the first wind set makes the
    /// others' still air). Its gusts start afresh from a stream of their own,
    /// `(seed, "wind/vehicle/i/change/k")` at the k-th change, so a change never shifts another
    /// vehicle's numbers.
    pub fn set_vehicle_wind(&mut self, i: usize, p: &WindParams, seed: u64) {
        if self.wind.is_none() {
            let calm = WindParams { gust_mps: Some(0.0), ..WindParams::new(0.0, 0.0) };
            self.set_wind(Some(&calm), seed);
        }
        let dt = self.config.control_dt();
        if let Some(w) = &mut self.wind {
            w.params[i] = *p;
            w.changes += 1;
            let tag = format!("wind/vehicle/{i}/change/{}", w.changes);
            w.gusts[i] = Gusts::new(p, dt, component_rng(w.seed, &tag));
        }
    }

    /// The wind of vehicle `i`, if any is set.
    pub fn wind(&self, i: usize) -> Option<&WindParams> {
        self.wind.as_ref().and_then(|w| w.params.get(i))
    }

    /// The velocity of the air at vehicle `i` over the last control period, world frame (m/s;
    /// zero in still air).
    pub fn air_velocity(&self, i: usize) -> Vec3 {
        self.wind.as_ref().map_or(Vec3::zeros(), |w| w.air[i].air_world_mps)
    }

    /// Ground contact, off by default (the paper's experiments count any floor contact as a
    /// collision). With `Some(v)`, a vehicle that touches the floor at no more than `v` m/s
    /// and less than 0.5 rad of tilt lands instead of crashing, and landed vehicles rest on
    /// the floor until their thrust lifts them; `fieldpilot sim` uses this for takeoff and
    /// landing.
    pub fn set_ground_contact(&mut self, touchdown_mps: Option<f64>) {
        self.touchdown_mps = touchdown_mps;
    }

    /// Puts vehicle `i` at rest on the floor below its current position (level, same
    /// heading, rotors stopped) and marks it [`VehicleStatus::Landed`].
    pub fn land(&mut self, i: usize) {
        let floor = self.world.room.floor_m;
        let v = &mut self.vehicles[i];
        v.state = rest_on_floor(&v.state, floor, v.model.params().body.collision_radius_m, [0.0; 4]);
        v.rpm_target = [0.0; 4];
        v.status = VehicleStatus::Landed;
    }

    /// Rates.
    pub fn config(&self) -> SimConfig {
        self.config
    }

    /// The world (static part).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The vehicles, in world order.
    pub fn vehicles(&self) -> &[SimVehicle] {
        &self.vehicles
    }

    /// Replaces the state of vehicle `i` (e.g. to start a test from a given condition).
    pub fn set_state(&mut self, i: usize, state: RigidBodyState) {
        self.vehicles[i].state = state;
    }

    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        self.physics_steps as f64 * self.config.physics_dt()
    }

    /// Control steps taken so far.
    pub fn control_steps(&self) -> u64 {
        self.physics_steps / u64::from(self.config.substeps())
    }

    /// The other vehicles as the sensors of vehicle `i` see them.
    pub fn others_2d(&self, i: usize, out: &mut Vec<Vehicle2d>) {
        out.clear();
        out.extend(self.vehicles.iter().enumerate().filter(|(j, _)| *j != i).map(|(j, v)| Vehicle2d {
            index: j,
            position_m: v.state.position_m,
            radius_m: v.model.params().body.collision_radius_m,
        }));
    }

    /// Advances one control period. `commands[i]` drives vehicle i (missing entries keep
    /// the previous command; a non-finite command is refused, counted, and the previous
    /// one kept). Returns the collisions that happened, in time then vehicle order.
    pub fn step(&mut self, commands: &[MotorCommand]) -> Vec<CollisionEvent> {
        for (v, c) in self.vehicles.iter_mut().zip(commands) {
            match c.steady_state_rpm(v.model.params()) {
                Ok(rpm) => v.rpm_target = rpm,
                Err(_) => v.rejected_commands += 1,
            }
        }
        let dt = self.config.physics_dt();
        let mut events = Vec::new();
        let floor = self.world.room.floor_m;
        for (i, v) in self.vehicles.iter().enumerate() {
            let p = v.state.position_m;
            near_cylinders(&self.world, &p, v.model.params().body.collision_radius_m, NEAR_MARGIN_M, &mut self.near[i]);
            self.near_at[i] = p;
        }
        if let Some(w) = &mut self.wind {
            for (a, g) in w.air.iter_mut().zip(&mut w.gusts) {
                a.air_world_mps = g.step();
            }
        }
        let lanes = self.lanes.as_ref().filter(|_| self.wind.is_none());
        for _ in 0..self.config.substeps() {
            if let Some(lm) = lanes {
                step_flying_in_lanes(lm, &mut self.vehicles, dt);
            }
            for (k, v) in self.vehicles.iter_mut().enumerate() {
                let air = self.wind.as_ref().map(|w| &w.air[k]);
                let step = |v: &SimVehicle| match air {
                    Some(a) => v.model.step_in_air(&v.state, &v.rpm_target, dt, a),
                    None => v.model.step(&v.state, &v.rpm_target, dt),
                };
                match v.status {
                    VehicleStatus::Flying if lanes.is_some() => {}
                    VehicleStatus::Flying => v.state = step(v),
                    VehicleStatus::Landed => {
                        let next = step(v);
                        let r = v.model.params().body.collision_radius_m;
                        if next.position_m.z > rest_height(floor, r) && next.is_finite() {
                            v.state = next;
                            v.status = VehicleStatus::Flying;
                        } else {
                            v.state = rest_on_floor(&v.state, floor, r, next.rotor_rpm);
                        }
                    }
                    _ => {}
                }
            }
            self.physics_steps += 1;
            let t = self.time_s();
            for i in 0..self.vehicles.len() {
                if self.vehicles[i].status != VehicleStatus::Flying {
                    continue;
                }
                if !self.vehicles[i].state.is_finite() {
                    self.vehicles[i].status = VehicleStatus::Diverged { time_s: t };
                    continue;
                }
                let p = self.vehicles[i].state.position_m;
                let r = self.vehicles[i].model.params().body.collision_radius_m;
                let others = self
                    .vehicles
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != i)
                    .map(|(j, o)| (j, o.state.position_m, o.model.params().body.collision_radius_m));
                let moved = p - self.near_at[i];
                let hit = if moved.x * moved.x + moved.y * moved.y < NEAR_MARGIN_M * NEAR_MARGIN_M {
                    collision_among(&self.world, &p, r, self.near[i].iter().copied(), others)
                } else {
                    collision_of(&self.world, &p, r, others)
                };
                if let Some(hit) = hit {
                    let st = &self.vehicles[i].state;
                    let tilt = (st.attitude * Vec3::z()).z.clamp(-1.0, 1.0).acos();
                    let soft = self
                        .touchdown_mps
                        .is_some_and(|vmax| st.velocity_mps.norm() <= vmax && tilt <= TOUCHDOWN_TILT_RAD);
                    if hit == Hit::Floor && soft {
                        let v = &mut self.vehicles[i];
                        v.state = rest_on_floor(&v.state, floor, r, v.state.rotor_rpm);
                        v.status = VehicleStatus::Landed;
                        continue;
                    }
                    self.vehicles[i].status = VehicleStatus::Crashed { hit, time_s: t };
                    events.push(CollisionEvent { vehicle: i, hit, time_s: t });
                    if let Hit::Vehicle(j) = hit
                        && self.vehicles[j].status == VehicleStatus::Flying
                    {
                        self.vehicles[j].status = VehicleStatus::Crashed { hit: Hit::Vehicle(i), time_s: t };
                        events.push(CollisionEvent { vehicle: j, hit: Hit::Vehicle(i), time_s: t });
                    }
                }
            }
        }
        events
    }
}

/// Height of the centre of a vehicle resting on the floor: just clear of it.
fn rest_height(floor: f64, radius: f64) -> f64 {
    floor + radius + 1e-3
}

fn rest_on_floor(s: &RigidBodyState, floor: f64, radius: f64, rotor_rpm: [f64; 4]) -> RigidBodyState {
    let yaw = s.attitude.euler_angles().2;
    let p = Vec3::new(s.position_m.x, s.position_m.y, rest_height(floor, radius));
    RigidBodyState { rotor_rpm, ..RigidBodyState::at_rest(p, yaw, 0.0) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::VehicleParams;
    use crate::world::{Cylinder, VehicleSpec};

    fn spec(name: &str, start: [f64; 3]) -> VehicleSpec {
        VehicleSpec { name: name.into(), start_m: start, start_yaw_rad: 0.0, target_m: start, target_yaw_rad: 0.0 }
    }

    #[test]
    fn wind_pushes_a_hovering_vehicle_downwind_through_the_rotor_drag_and_is_seeded() {
        // GIVEN a vehicle holding hover thrust, in still air and in 2 m/s steady wind from the
        // east (blowing towards -x)
        let model = Quadrotor::new(VehicleParams::cf2x());
        let w = World::new("t", vec![spec("a", [0.0, 0.0, 2.5])], vec![]);
        let hover = MotorCommand::uniform_rpm(model.params().hover_rpm());
        let fly = |wind: Option<WindParams>, seed: u64| {
            let mut sim = Sim::new(w.clone(), &model, SimConfig::default());
            sim.set_wind(wind.as_ref(), seed);
            for _ in 0..50 {
                sim.step(&[hover]);
            }
            *sim.vehicles()[0].state()
        };
        let still = fly(None, 0);
        let steady = WindParams { gust_mps: Some(0.0), ..WindParams::new(2.0, 90.0) };
        let pushed = fly(Some(steady), 0);
        // WHEN it flies 1 s THEN the still one stays put and the other drifts west at the
        // rotor drag's acceleration: k Σω v_air / m = 9.1785e-7 · 6060 rad/s · 2 / 0.027 ≈ 0.41 m/s²
        assert!(still.velocity_mps.xy().norm() < 1e-9, "{:?}", still.velocity_mps);
        let a = -pushed.velocity_mps.x / 1.0;
        assert!(a > 0.3 && a < 0.45, "drift acceleration {a} m/s²");
        assert!(pushed.velocity_mps.y.abs() < 1e-6);
        // Gusts: the same seed flies the same, another seed another way.
        let gusty = Some(WindParams::new(2.0, 90.0));
        assert_eq!(format!("{:?}", fly(gusty, 3)), format!("{:?}", fly(gusty, 3)));
        assert_ne!(format!("{:?}", fly(gusty, 3)), format!("{:?}", fly(gusty, 4)));
    }

    #[test]
    fn rates_must_divide() {
        assert!(SimConfig::try_new(50, 500).is_ok());
        assert!(SimConfig::try_new(50, 520).is_err());
        assert!(SimConfig::try_new(0, 500).is_err());
        assert_eq!(SimConfig::default().substeps(), 10);
    }

    #[test]
    fn vehicles_stepped_in_lanes_fly_bitwise_as_if_alone() {
        // GIVEN six vehicles of one model, one of which sinks into the floor (so the calls
        // hold 4 + 2 flying vehicles, then 4 + 1 with padding once it has crashed),
        let model = Quadrotor::new(VehicleParams::cf2x());
        let starts =
            [[0.0, 0.0, 2.0], [3.0, 0.0, 2.5], [0.0, 3.0, 1.5], [3.0, 3.0, 3.0], [6.0, 0.0, 2.0], [6.0, 3.0, 0.1]];
        let w = World::new("t", starts.iter().enumerate().map(|(i, p)| spec(&format!("v{i}"), *p)).collect(), vec![]);
        let mut sim = Sim::new(w.clone(), &model, SimConfig::default());
        let h = model.params().hover_rpm();
        let cmds: Vec<MotorCommand> =
            (0..6).map(|i| MotorCommand::Rpm([h * 1.01, h * 0.99, h * (1.0 + 0.002 * i as f64), h])).collect();
        // WHEN it flies 2 s, and each vehicle is flown alone with the same commands,
        for _ in 0..100 {
            sim.step(&cmds);
        }
        // THEN every vehicle's state is bitwise its lone flight's (the lanes are
        // an arithmetic-preserving batching, not an approximation).
        for (i, v) in sim.vehicles().iter().enumerate() {
            let alone = World::new("t", vec![w.vehicles[i].clone()], vec![]);
            let mut one = Sim::new(alone, &model, SimConfig::default());
            for _ in 0..100 {
                one.step(&cmds[i..=i]);
            }
            assert_eq!(format!("{:?}", v.state()), format!("{:?}", one.vehicles()[0].state()), "vehicle {i}");
            assert_eq!(v.status(), one.vehicles()[0].status(), "vehicle {i}");
        }
        assert!(matches!(sim.vehicles()[5].status(), VehicleStatus::Crashed { .. }), "the low one hit the floor");
        assert!(sim.lanes.is_some() == crate::cpu::has_avx());
    }

    #[test]
    fn non_finite_commands_are_refused_and_counted() {
        let model = Quadrotor::new(VehicleParams::cf2x());
        let mut sim = Sim::new(World::new("t", vec![spec("a", [0.0, 0.0, 2.0])], vec![]), &model, SimConfig::default());
        let before = sim.vehicles()[0].rpm_target();
        sim.step(&[MotorCommand::Pwm([f64::NAN, 30_000.0, 30_000.0, 30_000.0])]);
        assert_eq!(sim.vehicles()[0].rejected_commands(), 1);
        assert_eq!(sim.vehicles()[0].rpm_target(), before);
        assert!(sim.vehicles()[0].state().is_finite());
    }

    #[test]
    fn falling_onto_the_floor_and_flying_into_each_other_are_reported() {
        let mut params = VehicleParams::cf2x();
        params.motor.time_constant_s = 0.0;
        let model = Quadrotor::new(params);
        let w = World::new(
            "t",
            vec![spec("a", [0.0, 0.0, 0.5]), spec("b", [3.0, 0.0, 2.0]), spec("c", [3.1, 0.0, 2.0])],
            vec![],
        );
        // b and c start 0.1 m apart (< 2 × 0.06): they collide on the first substep.
        let mut sim = Sim::new(w, &model, SimConfig::default());
        let ev = sim.step(&[]);
        assert_eq!(ev.len(), 2);
        assert_eq!((ev[0].vehicle, ev[0].hit), (1, Hit::Vehicle(2)));
        assert_eq!((ev[1].vehicle, ev[1].hit), (2, Hit::Vehicle(1)));
        // a: motors off, free fall from 0.5 m hits the floor when z = r_c, t = sqrt(2 (0.5 - 0.06) / g) ≈ 0.30 s.
        let off = MotorCommand::uniform_rpm(0.0);
        let mut t_hit = None;
        for _ in 0..50 {
            for e in sim.step(&[off]) {
                t_hit = Some((e.vehicle, e.hit, e.time_s));
            }
        }
        let (v, hit, t) = t_hit.unwrap();
        assert_eq!((v, hit), (0, Hit::Floor));
        // The first step held hover (no command given), so the fall starts at t = 0.02 s.
        assert!((t - 0.02 - (2.0 * 0.44 / 9.8f64).sqrt()).abs() <= 0.002, "{t}");
        assert!(matches!(sim.vehicles()[0].status(), VehicleStatus::Crashed { hit: Hit::Floor, .. }));
    }

    #[test]
    fn hitting_a_cylinder_names_it() {
        let model = Quadrotor::new(VehicleParams::cf2x());
        let w = World::new(
            "t",
            vec![spec("a", [0.0, 0.0, 2.0])],
            vec![
                Cylinder { x_m: 9.0, y_m: 9.0, radius_m: 0.5, height_m: 5.0 },
                Cylinder { x_m: 0.6, y_m: 0.0, radius_m: 0.5, height_m: 5.0 },
            ],
        );
        let mut sim = Sim::new(w, &model, SimConfig::default());
        let mut s = *sim.vehicles()[0].state();
        s.velocity_mps = Vec3::new(1.0, 0.0, 0.0);
        sim.set_state(0, s);
        let hover = MotorCommand::uniform_rpm(model.params().hover_rpm());
        let ev: Vec<_> = (0..10).flat_map(|_| sim.step(&[hover])).collect();
        assert_eq!(ev.len(), 1);
        assert_eq!(ev[0].hit, Hit::Cylinder(1));
        // Surface at x = 0.1, sphere radius 0.06: contact at x = 0.04, t = 0.04 s.
        assert!((ev[0].time_s - 0.04).abs() < 0.0021, "{}", ev[0].time_s);
    }

    #[test]
    fn ground_contact_lands_softly_rests_and_lifts_off() {
        let model = Quadrotor::new(VehicleParams::cf2x());
        let hover = model.params().hover_rpm();
        let mut sim = Sim::new(World::new("t", vec![spec("a", [0.0, 0.0, 0.3])], vec![]), &model, SimConfig::default());
        // Without ground contact a slow touch is a floor collision (the paper's scoring).
        let mut off = sim.clone();
        let mut hit = false;
        for _ in 0..100 {
            hit |= off.step(&[MotorCommand::uniform_rpm(hover * 0.97)]).iter().any(|e| e.hit == Hit::Floor);
        }
        assert!(hit);
        // With it, the same descent lands and the vehicle rests at the floor.
        sim.set_ground_contact(Some(1.0));
        for _ in 0..100 {
            assert!(sim.step(&[MotorCommand::uniform_rpm(hover * 0.97)]).is_empty());
        }
        assert_eq!(sim.vehicles()[0].status(), VehicleStatus::Landed);
        let z = sim.vehicles()[0].state().position_m.z;
        assert!((z - 0.061).abs() < 1e-9, "{z}");
        // Idle rotors: stays put. More than hover: lifts off.
        sim.step(&[MotorCommand::uniform_rpm(hover * 0.5)]);
        assert_eq!(sim.vehicles()[0].status(), VehicleStatus::Landed);
        for _ in 0..50 {
            sim.step(&[MotorCommand::uniform_rpm(hover * 1.1)]);
        }
        assert_eq!(sim.vehicles()[0].status(), VehicleStatus::Flying);
        assert!(sim.vehicles()[0].state().position_m.z > 0.2);
        // A fast impact is still a crash.
        let mut fast =
            Sim::new(World::new("t", vec![spec("a", [0.0, 0.0, 3.0])], vec![]), &model, SimConfig::default());
        fast.set_ground_contact(Some(1.0));
        let crashed = (0..200).any(|_| !fast.step(&[MotorCommand::uniform_rpm(0.0)]).is_empty());
        assert!(crashed, "a free fall from 3 m is not a landing");
    }
}
