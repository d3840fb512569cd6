//! Every environment by name, for the Python package and `fieldpilot train rollout` (issue
//! #32): the paper's three training tasks ([`super::env`]) and the hover and waypoint tasks
//! ([`super::hover`]) as one [`Task`], the random stream an episode draws from, and
//! [`step_all`], which steps many of them with Gymnasium's next-step autoreset.

use super::avoid::AvoidTask;
use super::batch::step_batch;
use super::env::{AngularEnv, Body, Env, HorizontalEnv, Phased, Randomize, Step, VerticalEnv};
use super::hover::{ActionLevel, HoverTask};
use crate::control::DrlPolicies;
use crate::control::drl::load_policy;
use crate::rng::{ComponentRng, component_rng};
use crate::vehicle::lanes::LaneModel;
use crate::vehicle::{Quadrotor, RigidBodyState};
use std::path::Path;

/// The control step of every task (s): the paper's 50 Hz, as `fieldpilot train`.
pub const CONTROL_DT: f64 = 0.02;
/// Physics steps per control step (500 Hz RK4), as `fieldpilot train`.
pub const SUBSTEPS: u32 = 10;
/// The task names.
pub const TASKS: [&str; 5] = ["angular", "vertical", "horizontal", "hover", "waypoint"];

/// One environment of any task.
#[derive(Debug, Clone)]
pub enum Task {
    /// The angular training task (pitch prototype).
    Angular(AngularEnv),
    /// The vertical training task.
    Vertical(VerticalEnv),
    /// The horizontal training task, through the trained angular and vertical networks.
    Horizontal(Box<HorizontalEnv>),
    /// Hover or waypoint at an action level.
    Hover(Box<HoverTask>),
}

/// What a task is built from besides its name.
#[derive(Debug, Clone)]
pub struct TaskOptions {
    /// Action level of the hover and waypoint tasks.
    pub level: ActionLevel,
    /// Randomise every episode as `fieldpilot train --randomize`.
    pub randomize: Option<Randomize>,
    /// The networks the horizontal task and the attitude and position levels fly.
    pub policies: DrlPolicies,
    /// Episode length of the hover and waypoint tasks (s).
    pub episode_s: f64,
}

impl Default for TaskOptions {
    /// RPM level, no randomisation, the shipped networks, 8 s episodes.
    fn default() -> Self {
        Self { level: ActionLevel::Rpm, randomize: None, policies: DrlPolicies::shipped(), episode_s: 8.0 }
    }
}

impl Task {
    /// Task `name` (one of [`TASKS`]) on `model`.
    pub fn new(name: &str, model: Quadrotor, o: &TaskOptions) -> Result<Self, String> {
        if !(o.episode_s.is_finite() && o.episode_s >= CONTROL_DT) {
            return Err(format!("episode_s must be at least {CONTROL_DT} s, got {}", o.episode_s));
        }
        let timing = (CONTROL_DT, SUBSTEPS, o.episode_s);
        let (r, p) = (o.randomize, &o.policies);
        Ok(match name {
            "angular" => Self::Angular(AngularEnv::new(model, CONTROL_DT, SUBSTEPS).randomized(r)),
            "vertical" => Self::Vertical(VerticalEnv::new(model, CONTROL_DT, SUBSTEPS).randomized(r)),
            "horizontal" => Self::Horizontal(Box::new(
                HorizontalEnv::new(model, CONTROL_DT, SUBSTEPS, p.angular.clone(), p.vertical.clone()).randomized(r),
            )),
            "hover" => Self::Hover(Box::new(HoverTask::new(model, o.level, false, timing, p.clone()).randomized(r))),
            "waypoint" => Self::Hover(Box::new(HoverTask::new(model, o.level, true, timing, p.clone()).randomized(r))),
            _ => return Err(format!("unknown task {name:?} (one of {})", TASKS.join(", "))),
        })
    }

    /// Length of an observation.
    pub fn obs_dim(&self) -> usize {
        match self {
            Self::Angular(e) => e.state_dim(),
            Self::Vertical(e) => e.state_dim(),
            Self::Horizontal(e) => e.state_dim(),
            Self::Hover(_) => HoverTask::OBS_DIM,
        }
    }

    /// Length of an action.
    pub fn act_dim(&self) -> usize {
        match self {
            Self::Hover(h) => h.level().dim(),
            _ => 1,
        }
    }

    /// Steps per episode.
    pub fn episode_steps(&self) -> usize {
        match self {
            Self::Angular(e) => e.episode_steps(),
            Self::Vertical(e) => e.episode_steps(),
            Self::Horizontal(e) => e.episode_steps(),
            Self::Hover(h) => h.episode_steps(),
        }
    }

    /// Starts an episode from `rng`; the first observation.
    pub fn reset(&mut self, rng: &mut ComponentRng) -> Vec<f32> {
        match self {
            Self::Angular(e) => e.reset(rng),
            Self::Vertical(e) => e.reset(rng),
            Self::Horizontal(e) => e.reset(rng),
            Self::Hover(h) => h.reset(rng),
        }
    }

    /// One control step.
    ///
    /// # Panics
    /// If `action` is shorter than [`Task::act_dim`].
    pub fn step(&mut self, action: &[f32]) -> Step {
        self.step_phased(action)
    }

    /// The vehicle's true state.
    pub fn state(&self) -> &RigidBodyState {
        match self {
            Self::Angular(e) => e.state(),
            Self::Vertical(e) => e.state(),
            Self::Horizontal(e) => e.state(),
            Self::Hover(h) => h.state(),
        }
    }
}

/// `$body` for whichever environment `$self` holds, bound to `$e`.
macro_rules! each {
    ($self:ident, $e:ident => $body:expr) => {
        match $self {
            Task::Angular($e) => $body,
            Task::Vertical($e) => $body,
            Task::Horizontal($e) => $body,
            Task::Hover($e) => $body,
        }
    };
}

impl Phased for Task {
    fn command(&mut self, action: &[f32]) -> [f64; 4] {
        each!(self, e => e.command(action))
    }

    fn body(&self) -> &Body {
        each!(self, e => e.body())
    }

    fn body_mut(&mut self) -> &mut Body {
        each!(self, e => e.body_mut())
    }

    fn conclude(&mut self) -> Step {
        each!(self, e => e.conclude())
    }
}

/// The networks in `dir` (angular.toml, vertical.toml, horizontal.toml as `fieldpilot train`
/// writes them; with only the first two, the shipped horizontal one), or the shipped ones.
pub fn policies(dir: Option<&Path>) -> Result<DrlPolicies, String> {
    let Some(p) = dir else {
        return Ok(DrlPolicies::shipped());
    };
    if p.join("horizontal.toml").exists() {
        return DrlPolicies::from_dir(p).map_err(|e| e.to_string());
    }
    let mut s = DrlPolicies::shipped();
    s.angular = load_policy(p, "angular", 2).map_err(|e| e.to_string())?;
    s.vertical = load_policy(p, "vertical", 2).map_err(|e| e.to_string())?;
    Ok(s)
}

/// The random stream of an environment reset with `seed` (one per environment; its episodes
/// draw from it one after another).
pub fn stream(seed: u64) -> ComponentRng {
    component_rng(seed, "train/tasks/env")
}

/// Steps `tasks` (with their streams and ended flags) with their action rows, appending one
/// [`Step`] per task to `out`. Under `autoreset`, a task whose last step ended is reset
/// instead (its first observation, reward 0, neither flag: Gymnasium's next-step autoreset);
/// the others step in runs through [`step_batch`], four vehicles' physics at a time with
/// `lanes`.
///
/// # Panics
/// If the slices differ in length or `actions` is shorter than `tasks.len() * act_dim`.
pub fn step_all(
    tasks: &mut [Task],
    rngs: &mut [ComponentRng],
    ended: &mut [bool],
    actions: &[f32],
    lanes: Option<&LaneModel>,
    autoreset: bool,
    out: &mut Vec<Step>,
) {
    let n = tasks.len();
    assert!(rngs.len() == n && ended.len() == n, "one stream and one flag per task");
    let a = tasks.first().map_or(1, Task::act_dim);
    let mut k = 0;
    while k < n {
        if autoreset && ended[k] {
            ended[k] = false;
            out.push(Step { state: tasks[k].reset(&mut rngs[k]), reward: 0.0, terminated: false, truncated: false });
            k += 1;
            continue;
        }
        let run = (k..n).find(|&j| autoreset && ended[j]).unwrap_or(n);
        let from = out.len();
        step_batch(&mut tasks[k..run], &actions[k * a..run * a], a, lanes, out);
        for (e, s) in ended[k..run].iter_mut().zip(&out[from..]) {
            *e = s.terminated || s.truncated;
        }
        k = run;
    }
}

/// [`step_all`]'s rule, one environment at a time, for the avoidance task (whose step is a
/// whole trial's: its physics are not split out): under `autoreset`, an environment whose last
/// step ended is reset instead.
///
/// # Panics
/// If the slices differ in length or `actions` is shorter than `envs.len() * 3`.
pub fn step_avoid_all(
    envs: &mut [AvoidTask],
    rngs: &mut [ComponentRng],
    ended: &mut [bool],
    actions: &[f32],
    autoreset: bool,
    out: &mut Vec<Step>,
) {
    assert!(rngs.len() == envs.len() && ended.len() == envs.len(), "one stream and one flag per task");
    for (k, e) in envs.iter_mut().enumerate() {
        if autoreset && ended[k] {
            ended[k] = false;
            out.push(Step { state: e.reset(&mut rngs[k]), reward: 0.0, terminated: false, truncated: false });
        } else {
            let s = e.step(&actions[k * 3..(k + 1) * 3]);
            ended[k] = s.terminated || s.truncated;
            out.push(s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::VehicleParams;

    #[test]
    fn every_task_by_name_and_an_unknown_one_refused() {
        let m = Quadrotor::new(VehicleParams::cf2x());
        let dims: Vec<(usize, usize)> = TASKS
            .iter()
            .map(|t| Task::new(t, m.clone(), &TaskOptions::default()).map(|t| (t.obs_dim(), t.act_dim())).unwrap())
            .collect();
        assert_eq!(dims, [(2, 1), (2, 1), (6, 1), (12, 4), (12, 4)]);
        assert!(Task::new("hovr", m.clone(), &TaskOptions::default()).unwrap_err().contains("one of angular"));
        assert!(Task::new("hover", m, &TaskOptions { episode_s: f64::NAN, ..TaskOptions::default() }).is_err());
    }

    #[test]
    fn autoreset_resets_on_the_step_after_the_end_and_runs_step_like_single_tasks() {
        let m = Quadrotor::new(VehicleParams::cf2x());
        let o = TaskOptions { episode_s: 0.1, ..TaskOptions::default() };
        let one = Task::new("waypoint", m.clone(), &o).unwrap();
        let n = 6;
        let mut tasks = vec![one.clone(); n];
        let mut rngs: Vec<ComponentRng> = (0..n as u64).map(stream).collect();
        let mut ended = vec![false; n];
        let mut alone = vec![one; n];
        let mut alone_rngs: Vec<ComponentRng> = (0..n as u64).map(stream).collect();
        for k in 0..n {
            assert_eq!(tasks[k].reset(&mut rngs[k]), alone[k].reset(&mut alone_rngs[k]));
        }
        let lm = LaneModel::new(&m);
        let mut out = Vec::new();
        let mut alone_ended = vec![false; n];
        for t in 0..13 {
            // Task 2 is reset early once, so that it ends out of step with the others.
            if t == 2 {
                tasks[2].reset(&mut rngs[2]);
                alone[2].reset(&mut alone_rngs[2]);
            }
            let actions: Vec<f32> = (0..n * 4).map(|i| ((i + t) % 5) as f32 * 0.3 - 0.6).collect();
            out.clear();
            step_all(&mut tasks, &mut rngs, &mut ended, &actions, Some(&lm), true, &mut out);
            for k in 0..n {
                let want = if alone_ended[k] {
                    alone_ended[k] = false;
                    Step { state: alone[k].reset(&mut alone_rngs[k]), reward: 0.0, terminated: false, truncated: false }
                } else {
                    let s = alone[k].step(&actions[k * 4..(k + 1) * 4]);
                    alone_ended[k] = s.terminated || s.truncated;
                    s
                };
                assert_eq!(out[k], want, "task {k} step {t}");
            }
        }
        assert_eq!(ended, alone_ended);
    }
}
