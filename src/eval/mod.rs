//! Evaluations. So far: the controller report (step responses and point-to-point flights
//! of the DRL cascade beside the SE(3) baseline). The paper's Tables 2–7 follow.

pub mod controllers;
pub mod crossing;
