//! Controllers: pure structs that turn a state and a target into motor commands.
//!
//! Every controller implements [`Controller`]; the simulator, the trainer, the evaluator
//! and the companion bridge all drive them the same way, once per control step.
//!
//! The avoidance controllers stack as the paper's hierarchy, with fieldpilot's method as a
//! wrapper, never inside the paper's pieces:
//!
//! - [`apf`]: the paper's APF layer (Eq. 17–25), variants 1–3 and its §6.1 extras;
//! - [`shaping`]: fieldpilot's force shaping (issue #15), one function per rule;
//! - [`avoidance`]: the two put together ([`avoidance::AvoidParams`]); [`choice`]: which of
//!   the paper's controllers or fieldpilot's method flies ([`Avoider`]);
//! - [`planner`]: the planning layer above them (issue #29): a [`local_map`] of what
//!   proximity has shown, and the subgoal the avoidance flies to;
//! - [`drl`]: the trained cascade (Eq. 10–15); [`ApfDrlController`]: avoidance + cascade.

pub mod apf;
mod apf_drl;
pub mod avoidance;
pub mod choice;
pub mod drl;
pub mod local_map;
pub mod planner;
pub mod predict;
mod se3;
pub mod shaping;
mod target;

pub use apf_drl::{ApfDrlController, natural_velocity};
pub use avoidance::AvoidParams;
pub use choice::Avoider;
pub use drl::{DrlAttitude, DrlCascade, DrlPolicies, HorizontalFrame};
pub use se3::{Se3Controller, Se3Gains};
pub use target::{Controller, PositionTarget};
