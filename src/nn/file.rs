//! The policy file: one trained actor network, versioned, with the configuration and
//! seed that produced it (`policies/*.toml`).
//!
//! Weights are written in shortest round-trip decimal form, so loading a file gives back
//! the exact bits that were saved.

use super::{Mlp, OutputActivation, Policy};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// How a policy was trained (enough to train it again).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingRecord {
    /// The command that produced the file.
    pub command: String,
    /// Master seed.
    pub seed: u64,
    /// Episodes trained.
    pub episodes: usize,
    /// Steps per episode.
    pub episode_steps: usize,
    /// Vehicle file name it was trained on.
    pub vehicle: String,
    /// Control step (s).
    pub control_dt_s: f64,
    /// Physics steps per control step.
    pub physics_substeps: u32,
    /// Replay buffer size.
    pub replay_size: usize,
    /// Mini-batch size.
    pub batch_size: usize,
    /// Discount γ.
    pub gamma: f64,
    /// Target update rate τ.
    pub tau: f64,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Target policy smoothing noise σ̃.
    pub policy_noise: f64,
    /// Its clip c.
    pub noise_clip: f64,
    /// Actor update every this many critic updates.
    pub policy_delay: usize,
    /// Exploration noise σ (Gaussian on the action).
    pub exploration_noise: f64,
    /// Steps of uniformly random actions before the policy acts.
    pub random_steps: usize,
    /// Mean return of the last 10 episodes.
    pub final_return: f64,
    /// fieldpilot version that trained it.
    pub fieldpilot_version: String,
    /// The training kernel ([`super::Kernel::name`]); files from before it was recorded
    /// were all trained with `"reference"`.
    #[serde(default = "reference_kernel")]
    pub kernel: String,
}

fn reference_kernel() -> String {
    super::Kernel::Reference.name().into()
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LayerFile {
    inputs: usize,
    outputs: usize,
    /// Input-major: weights[i * outputs + o].
    weights: Vec<f32>,
    biases: Vec<f32>,
}

/// A policy file's contents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyFile {
    /// Must be `"fieldpilot-policy"`.
    pub format: String,
    /// Schema version, currently 1.
    pub version: u32,
    /// Which controller: `angular`, `vertical` or `horizontal`.
    pub controller: String,
    /// Meaning of each input, in order, with units.
    pub inputs: Vec<String>,
    /// Always `"relu"` in version 1.
    pub hidden_activation: String,
    /// Always `"tanh"` for actors.
    pub output_activation: String,
    /// `"odd"`: evaluated as (net(s) − net(−s)) / 2 (see [`Policy`]); `"none"`: plain.
    pub symmetry: String,
    /// Provenance.
    pub training: TrainingRecord,
    layers: Vec<LayerFile>,
}

/// A policy file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum PolicyFileError {
    /// I/O.
    #[error("cannot read policy {path}: {source}")]
    Read {
        /// Path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// Bad TOML or schema.
    #[error("policy {what}: {reason}")]
    Invalid {
        /// Which file.
        what: String,
        /// What is wrong.
        reason: String,
    },
}

impl PolicyFile {
    /// Wraps a trained network.
    pub fn new(controller: &str, inputs: Vec<String>, policy: &Policy, training: TrainingRecord) -> Self {
        let net = &policy.net;
        Self {
            format: "fieldpilot-policy".into(),
            version: 1,
            controller: controller.into(),
            inputs,
            hidden_activation: "relu".into(),
            output_activation: match net.output_activation() {
                OutputActivation::Tanh => "tanh".into(),
                OutputActivation::Linear => "linear".into(),
            },
            symmetry: if policy.odd { "odd".into() } else { "none".into() },
            training,
            layers: net
                .layers()
                .iter()
                .map(|l| LayerFile { inputs: l.inputs, outputs: l.outputs, weights: l.w.clone(), biases: l.b.clone() })
                .collect(),
        }
    }

    /// Parses and checks a policy file's text.
    ///
    /// # Errors
    /// [`PolicyFileError::Invalid`] for bad TOML, an unknown format or version, or
    /// layer shapes that do not chain.
    pub fn from_toml_str(text: &str, what: &str) -> Result<Self, PolicyFileError> {
        let bad = |reason: String| PolicyFileError::Invalid { what: what.into(), reason };
        let f: Self = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
        if f.format != "fieldpilot-policy" || f.version != 1 {
            return Err(bad(format!("format {:?} version {} is not fieldpilot-policy 1", f.format, f.version)));
        }
        if f.hidden_activation != "relu" {
            return Err(bad(format!("hidden_activation {:?} is not supported (relu)", f.hidden_activation)));
        }
        f.network().map_err(bad)?;
        if f.symmetry != "odd" && f.symmetry != "none" {
            return Err(bad(format!("symmetry {:?} must be \"odd\" or \"none\"", f.symmetry)));
        }
        if f.layers[0].inputs != f.inputs.len() {
            return Err(bad(format!("{} input names for {} inputs", f.inputs.len(), f.layers[0].inputs)));
        }
        Ok(f)
    }

    /// Reads a policy file.
    ///
    /// # Errors
    /// As [`Self::from_toml_str`], plus [`PolicyFileError::Read`].
    pub fn from_file(path: &Path) -> Result<Self, PolicyFileError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| PolicyFileError::Read { path: path.display().to_string(), source })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// The file as TOML text.
    pub fn to_toml_string(&self) -> String {
        let body = toml::to_string(self).unwrap_or_else(|e| panic!("a policy always serialises: {e}"));
        format!("# fieldpilot policy network (format: src/nn/file.rs; weights input-major)\n{body}")
    }

    /// The policy (network and symmetry).
    ///
    /// # Errors
    /// A message when the layers do not form a network.
    pub fn policy(&self) -> Result<Policy, String> {
        Ok(Policy { net: self.network()?, odd: self.symmetry == "odd" })
    }

    /// The network.
    ///
    /// # Errors
    /// A message when the layers do not form a network.
    pub fn network(&self) -> Result<Mlp, String> {
        let out = match self.output_activation.as_str() {
            "tanh" => OutputActivation::Tanh,
            "linear" => OutputActivation::Linear,
            o => return Err(format!("output_activation {o:?} is not supported")),
        };
        Mlp::from_layers(
            self.layers.iter().map(|l| (l.inputs, l.outputs, l.weights.clone(), l.biases.clone())).collect(),
            out,
        )
    }
}
