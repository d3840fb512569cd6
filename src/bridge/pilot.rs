//! The bridge's pilot: the paper's APF + DRL controller, and for `Output::Position` the
//! model of the vehicle it flies (`reference`). Restarted together at a new goal or a
//! take-over anew (the planner's map kept), reset at an autopilot reboot.

use super::reference::Reference;
use crate::control::{ApfDrlController, Controller};
use crate::vehicle::Quadrotor;

/// The controller and the model it flies.
#[derive(Debug)]
pub(super) struct Pilot {
    pub(super) ctrl: ApfDrlController,
    pub(super) reference: Reference,
}

impl Pilot {
    pub(super) fn new(ctrl: ApfDrlController) -> Self {
        let reference = Reference::new(ctrl.cascade().attitude().model().clone());
        Self { ctrl, reference }
    }

    /// The vehicle the cascade was trained on.
    pub(super) fn model(&self) -> &Quadrotor {
        self.ctrl.cascade().attitude().model()
    }

    /// Forget the flight so far and the planner's map (an autopilot reboot: its local frame
    /// may be another).
    pub(super) fn reset(&mut self) {
        self.ctrl.reset();
        self.reference.reset();
    }

    /// Forget the flight so far, keeping what the planner mapped (a new goal, a take-over
    /// anew after a hold): the walls of a mission's first leg are still there for its next.
    pub(super) fn restart(&mut self) {
        self.ctrl.reset_keeping_map();
        self.reference.reset();
    }
}
