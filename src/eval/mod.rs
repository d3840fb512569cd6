//! Evaluations: the controller report (step responses and point-to-point flights of the
//! DRL cascade beside the SE(3) baseline), the paper's experiments (Tables 2–7 and the
//! beyond-the-paper switches) on one parallel, seeded runner, the A* + SE(3) baseline of
//! Table 6 ([`astar`]), the SVG charts and top views ([`plot`]) and the trial journal a run
//! writes as it goes ([`journal`]).

pub mod astar;
pub mod controllers;
pub mod experiment;
pub mod journal;
pub mod plot;
pub mod shard;
pub mod tables;
