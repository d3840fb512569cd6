//! Evaluations: the controller report (step responses and point-to-point flights of the
//! DRL cascade beside the SE(3) baseline) and the paper's experiments (Tables 2–7 and the
//! beyond-the-paper switches) on one parallel, seeded runner.

pub mod controllers;
pub mod experiment;
pub mod tables;
