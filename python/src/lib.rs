//! `fieldpilot._core`: the Rust side of fieldpilot's Gymnasium environments (issue #32).
//!
//! One type, [`Batch`]: N environments of one task stepped in one call, with the GIL
//! released while they step. The Python package (`fieldpilot.envs`) wraps it as a Gymnasium
//! `Env` (N = 1) and a `VectorEnv`. Nothing here has a socket, a clock or MAVLink: it calls
//! the pure core's environments ([`fieldpilot::train::tasks`]).

use fieldpilot::rng::ComponentRng;
use fieldpilot::train::avoid::{AvoidTask, WorldSource};
use fieldpilot::train::env::{Randomize, Step};
use fieldpilot::train::hover::ActionLevel;
use fieldpilot::train::tasks::{CONTROL_DT, Task, TaskOptions, policies, step_all, step_avoid_all, stream};
use fieldpilot::vehicle::lanes::LaneModel;
use fieldpilot::vehicle::{Quadrotor, RigidBodyState, VehicleParams};
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::path::Path;

fn bad(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// N environments of one task, each with its own random stream, stepped together.
///
/// `Batch(task, n=1, level="rpm", randomize=False, policies=None, vehicle=None,
/// episode_s=8.0, autoreset=False)`. With `autoreset`, a sub-environment whose
/// last step ended is reset by the next `step` instead of stepped (Gymnasium's NEXT_STEP
/// mode: that step returns its first observation, reward 0, neither flag).
#[pyclass(module = "fieldpilot._core")]
#[derive(Clone)]
struct Batch {
    tasks: Vec<Task>,
    /// The avoidance environments (a batch holds these or `tasks`).
    avoid: Vec<AvoidTask>,
    rngs: Vec<ComponentRng>,
    ended: Vec<bool>,
    autoreset: bool,
    /// The model's constants for four-at-a-time physics (`None`: one at a time).
    lanes: Option<LaneModel>,
    obs_dim: usize,
    act_dim: usize,
}

impl Batch {
    /// Steps (or, ended under autoreset, resets) every environment with its action row, on
    /// the calling thread: threads spawned per call cost more than they saved at every size
    /// measured (docs/python.md).
    fn step_all(&mut self, actions: &[f32]) -> Vec<Step> {
        let mut out = Vec::with_capacity(self.len());
        let (r, e) = (&mut self.rngs, &mut self.ended);
        if self.avoid.is_empty() {
            step_all(&mut self.tasks, r, e, actions, self.lanes.as_ref(), self.autoreset, &mut out);
        } else {
            step_avoid_all(&mut self.avoid, r, e, actions, self.autoreset, &mut out);
        }
        out
    }

    fn len(&self) -> usize {
        self.tasks.len().max(self.avoid.len())
    }

    fn reset_k(&mut self, k: usize) -> Vec<f32> {
        match self.avoid.get_mut(k) {
            Some(a) => a.reset(&mut self.rngs[k]),
            None => self.tasks[k].reset(&mut self.rngs[k]),
        }
    }

    fn truth(&self, k: usize) -> Option<&RigidBodyState> {
        if self.avoid.is_empty() { self.tasks.get(k).map(Task::state) } else { self.avoid.get(k).map(AvoidTask::state) }
    }
}

#[pymethods]
impl Batch {
    #[new]
    #[pyo3(signature = (task_name, n = 1, level = "rpm", randomize = false, policies_dir = None, vehicle = None, episode_s = 8.0, autoreset = false))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        task_name: &str,
        n: usize,
        level: &str,
        randomize: bool,
        policies_dir: Option<&str>,
        vehicle: Option<&str>,
        episode_s: f64,
        autoreset: bool,
    ) -> PyResult<Self> {
        if n == 0 {
            return Err(bad("n must be at least 1"));
        }
        let params = match vehicle {
            None => VehicleParams::cf2x(),
            Some(p) => VehicleParams::from_file(Path::new(p)).map_err(bad)?,
        };
        let model = Quadrotor::new(params);
        let lanes = Some(LaneModel::new(&model));
        let level = ActionLevel::from_name(level)
            .ok_or_else(|| bad(format!("unknown action level {level:?} (rpm, attitude, position)")))?;
        let options = TaskOptions {
            level,
            randomize: randomize.then(Randomize::default),
            policies: policies(policies_dir.map(Path::new)).map_err(bad)?,
            episode_s,
        };
        let t = Task::new(task_name, model, &options).map_err(bad)?;
        let (obs_dim, act_dim) = (t.obs_dim(), t.act_dim());
        Ok(Self {
            tasks: vec![t; n],
            avoid: Vec::new(),
            rngs: (0..n as u64).map(stream).collect(),
            ended: vec![false; n],
            autoreset,
            lanes,
            obs_dim,
            act_dim,
        })
    }

    /// A copy with the same state and random streams (Gymnasium's env checker deep-copies).
    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.clone()
    }

    /// See `__deepcopy__`.
    fn __copy__(&self) -> Self {
        self.clone()
    }

    /// N avoidance environments (see `fieldpilot::train::avoid`): a world file (`world`) or a
    /// family generated anew each episode (`family`: crossing with `dmin` and `count`, wall,
    /// wall2, pocket-u, pocket-l, buildings, corridor, mixed, swarm), `k` readings observed,
    /// actions pushing the aim up to `aim_m`, an estimate preset and a wind, the planning layer
    /// with `plan` (as `--fp-plan`), rule 7 with `cruise` (as `--fp-cruise`).
    #[staticmethod]
    #[pyo3(signature = (n = 1, world = None, family = "crossing", dmin = 0.7, count = 15, k = 8, aim_m = 2.0, estimate = "truth", wind_mps = 0.0, wind_from_deg = 0.0, max_steps = 3000, plan = false, cruise = 0.0, autoreset = false))]
    #[allow(clippy::too_many_arguments)]
    fn avoidance(
        n: usize,
        world: Option<&str>,
        family: &str,
        dmin: f64,
        count: usize,
        k: usize,
        aim_m: f64,
        estimate: &str,
        wind_mps: f64,
        wind_from_deg: f64,
        max_steps: u64,
        plan: bool,
        cruise: f64,
        autoreset: bool,
    ) -> PyResult<Self> {
        use fieldpilot::estimate::{EstimateParams, EstimatePreset};
        use fieldpilot::sim::{Realism, SimConfig, TrialLimits, TrialSetup};
        use fieldpilot::wind::WindParams;
        if n == 0 {
            return Err(bad("n must be at least 1"));
        }
        let source = match world {
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|e| bad(format!("{p}: {e}")))?;
                WorldSource::Fixed(Box::new(fieldpilot::world::World::from_toml_str(&text, p).map_err(bad)?))
            }
            None => WorldSource::named(family, dmin, count).map_err(bad)?,
        };
        let preset = EstimatePreset::ALL
            .into_iter()
            .find(|p| p.name() == estimate)
            .ok_or_else(|| bad(format!("unknown estimate {estimate:?} (truth, mocap, uwb, px4-sih)")))?;
        if !(wind_mps.is_finite() && wind_mps >= 0.0 && wind_from_deg.is_finite()) {
            return Err(bad("wind_mps must be a non-negative speed and wind_from_deg a direction"));
        }
        let realism = Realism {
            estimate: EstimateParams::preset(preset),
            wind: (wind_mps > 0.0).then(|| WindParams::new(wind_mps, wind_from_deg)),
        };
        let limits = TrialLimits { max_steps, ..TrialLimits::default() };
        let setup = TrialSetup { realism, ..TrialSetup::new(SimConfig::default(), limits) };
        let model = Quadrotor::new(VehicleParams::cf2x());
        let base = AvoidTask::default_avoid();
        let avoid = fieldpilot::control::AvoidParams {
            plan: plan.then(fieldpilot::control::planner::PlanParams::default),
            shaping: base.shaping.map(|s| fieldpilot::control::shaping::ShapingParams { cruise_clip_m: cruise, ..s }),
            ..base
        };
        let t = AvoidTask::new(source, model, setup, avoid, k, aim_m).map_err(bad)?;
        Ok(Self {
            obs_dim: t.obs_dim(),
            act_dim: 3,
            tasks: Vec::new(),
            avoid: vec![t; n],
            rngs: (0..n as u64).map(stream).collect(),
            ended: vec![false; n],
            autoreset,
            lanes: None,
        })
    }

    /// The seed of environment `k`'s episode (its world when generated, its estimate noise and
    /// gusts): `fieldpilot run --world W --seed S` flies it; `None` for the other tasks.
    fn episode_seed(&self, k: usize) -> Option<u64> {
        self.avoid.get(k).map(AvoidTask::episode_seed)
    }

    /// Environment `k`'s episode world as a world file (TOML), for the avoidance task.
    fn world_toml(&self, k: usize) -> PyResult<Option<String>> {
        match self.avoid.get(k).and_then(AvoidTask::world) {
            Some(w) => Ok(Some(w.to_toml_string())),
            None => Ok(None),
        }
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.len()
    }

    /// Length of an observation.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Length of an action.
    #[getter]
    fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Steps per episode (the truncation limit).
    #[getter]
    fn episode_steps(&self) -> usize {
        self.avoid.first().map_or_else(|| self.tasks[0].episode_steps(), AvoidTask::episode_steps)
    }

    /// Resets every environment (`seeds[k]` reseeds environment k; `None` keeps its stream)
    /// and returns the first observations, shape (n, obs_dim).
    #[pyo3(signature = (seeds = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seeds: Option<Vec<Option<u64>>>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = self.len();
        if let Some(s) = &seeds
            && s.len() != n
        {
            return Err(bad(format!("{} seeds for {n} environments", s.len())));
        }
        let mut obs = Array2::<f32>::zeros((n, self.obs_dim));
        for k in 0..n {
            if let Some(Some(seed)) = seeds.as_ref().map(|s| s[k]) {
                self.rngs[k] = stream(seed);
            }
            let o = self.reset_k(k);
            self.ended[k] = false;
            obs.row_mut(k).assign(&Array1::from(o));
        }
        Ok(obs.into_pyarray(py))
    }

    /// Resets environment `k` alone (`seed` reseeds it) and returns its first observation.
    #[pyo3(signature = (k, seed = None))]
    fn reset_one<'py>(&mut self, py: Python<'py>, k: usize, seed: Option<u64>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        if k >= self.len() {
            return Err(bad(format!("no environment {k}")));
        }
        if let Some(s) = seed {
            self.rngs[k] = stream(s);
        }
        self.ended[k] = false;
        Ok(self.reset_k(k).into_pyarray(py))
    }

    /// One control step of every environment with `actions`, shape (n, act_dim), float32;
    /// returns (observations, rewards, terminated, truncated).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f32>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
    )> {
        let n = self.len();
        let view = actions.as_array();
        if view.shape() != [n, self.act_dim] {
            return Err(bad(format!("actions of shape {:?}, expected ({n}, {})", view.shape(), self.act_dim)));
        }
        let flat: Vec<f32> = view.iter().copied().collect();
        let outs = py.detach(|| self.step_all(&flat));
        let mut obs = Array2::<f32>::zeros((n, self.obs_dim));
        let (mut rew, mut term, mut trunc) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
        for (k, o) in outs.into_iter().enumerate() {
            obs.row_mut(k).assign(&Array1::from(o.state));
            rew.push(o.reward);
            term.push(o.terminated);
            trunc.push(o.truncated);
        }
        Ok((obs.into_pyarray(py), rew.into_pyarray(py), term.into_pyarray(py), trunc.into_pyarray(py)))
    }

    /// Environment `k`'s true state: position (3, m, ENU), velocity (3, m/s), attitude
    /// quaternion (w, x, y, z; body FLU → world ENU), body rates (3, rad/s), rotor speeds (4,
    /// rpm).
    fn state<'py>(&self, py: Python<'py>, k: usize) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let s = self.truth(k).ok_or_else(|| bad(format!("no environment {k}")))?;
        let q = s.attitude.quaternion();
        let mut v = Vec::with_capacity(17);
        v.extend(s.position_m.iter());
        v.extend(s.velocity_mps.iter());
        v.extend([q.w, q.i, q.j, q.k]);
        v.extend(s.body_rate_radps.iter());
        v.extend(s.rotor_rpm);
        Ok(v.into_pyarray(py))
    }
}

/// A policy file (`policies/*.toml`, `fieldpilot train --out`) as fieldpilot evaluates it:
/// `Policy(path)`, then `policy(obs)` for observations of shape (n, inputs) gives the (n,)
/// actions — to check that a network exported from Python flies as it was trained.
#[pyclass(module = "fieldpilot._core")]
struct Policy {
    policy: fieldpilot::nn::Policy,
}

#[pymethods]
impl Policy {
    #[new]
    fn new(path: &str) -> PyResult<Self> {
        let f = fieldpilot::nn::PolicyFile::from_file(Path::new(path)).map_err(bad)?;
        Ok(Self { policy: f.policy().map_err(bad)? })
    }

    /// Input width.
    #[getter]
    fn inputs(&self) -> usize {
        self.policy.inputs()
    }

    fn __call__<'py>(&self, py: Python<'py>, obs: PyReadonlyArray2<'py, f32>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let v = obs.as_array();
        if v.shape()[1] != self.policy.inputs() || self.policy.outputs() != 1 {
            return Err(bad(format!(
                "observations of shape {:?} for a policy of {} inputs",
                v.shape(),
                self.policy.inputs()
            )));
        }
        let out: Vec<f32> = v.rows().into_iter().map(|r| self.policy.eval1(&r.to_vec())).collect();
        Ok(out.into_pyarray(py))
    }
}

/// Writes a policy file (`fieldpilot train`'s format, `src/nn/file.rs`) for a network trained
/// elsewhere: `controller` (angular, vertical, horizontal) names its inputs; `layers` are
/// `(inputs, outputs, weights input-major, biases)` of ReLU layers ending in tanh; `training`
/// is the file's `[training]` table (every field of `TrainingRecord`); `odd` evaluates it as
/// `(net(s) − net(−s)) / 2`. The file is read back and checked before it is written.
#[pyfunction]
#[pyo3(signature = (path, controller, layers, training, odd = false))]
fn save_policy(
    path: &str,
    controller: &str,
    layers: Vec<(usize, usize, Vec<f32>, Vec<f32>)>,
    training: &Bound<'_, pyo3::types::PyDict>,
    odd: bool,
) -> PyResult<()> {
    use fieldpilot::nn::{Mlp, OutputActivation, PolicyFile, TrainingRecord};
    if !["angular", "vertical", "horizontal"].contains(&controller) {
        return Err(bad(format!("unknown controller {controller:?} (angular, vertical, horizontal)")));
    }
    let mut table = toml::Table::new();
    for (k, v) in training.iter() {
        let key: String = k.extract()?;
        let value = if let Ok(i) = v.extract::<i64>() {
            toml::Value::Integer(i)
        } else if let Ok(f) = v.extract::<f64>() {
            toml::Value::Float(f)
        } else {
            toml::Value::String(v.extract::<String>()?)
        };
        table.insert(key, value);
    }
    let record: TrainingRecord = toml::Value::Table(table).try_into().map_err(bad)?;
    let net = Mlp::from_layers(layers, OutputActivation::Tanh).map_err(bad)?;
    let policy = fieldpilot::nn::Policy { net, odd };
    let text = PolicyFile::new(controller, fieldpilot::control::drl::input_names(controller), &policy, record)
        .to_toml_string();
    PolicyFile::from_toml_str(&text, path).map_err(bad)?;
    std::fs::write(path, text).map_err(|e| bad(format!("{path}: {e}")))
}

/// The module `fieldpilot._core`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Batch>()?;
    m.add_class::<Policy>()?;
    m.add_function(wrap_pyfunction!(save_policy, m)?)?;
    m.add("CONTROL_DT", CONTROL_DT)?;
    Ok(())
}
