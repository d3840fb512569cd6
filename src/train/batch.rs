//! Many environments of one model stepped together (issue #32's vector environment): each
//! environment's [`Phased::command`], then the physics of four vehicles at a time through
//! [`crate::vehicle::lanes`] (bitwise [`crate::vehicle::Quadrotor::step`]'s results, so a
//! batch steps every environment exactly as it steps alone), then each
//! [`Phased::conclude`].

use super::env::{Phased, Step};
use crate::vehicle::lanes::{LANES, LaneModel, step_lanes};

/// Steps `envs[k]` with `actions[k * act_dim..(k + 1) * act_dim]`, appending each result to
/// `out` in order. With `lanes` (the model of every environment), groups of four plain
/// environments (no wind, not randomised) step their physics together; the rest, and every
/// environment without `lanes`, one at a time.
///
/// # Panics
/// If `actions` is shorter than `envs.len() * act_dim`.
pub fn step_batch<T: Phased>(
    envs: &mut [T],
    actions: &[f32],
    act_dim: usize,
    lanes: Option<&LaneModel>,
    out: &mut Vec<Step>,
) {
    let mut k = 0;
    while k < envs.len() {
        let group = &mut envs[k..];
        match lanes {
            Some(lm) if group.len() >= LANES && group[..LANES].iter().all(|e| e.body().is_plain()) => {
                step_four(&mut group[..LANES], &actions[k * act_dim..(k + LANES) * act_dim], act_dim, lm, out);
                k += LANES;
            }
            _ => {
                out.push(group[0].step_phased(&actions[k * act_dim..(k + 1) * act_dim]));
                k += 1;
            }
        }
    }
}

/// Four plain environments: their commands, their physics in the lanes, their results.
fn step_four<T: Phased>(four: &mut [T], actions: &[f32], act_dim: usize, lm: &LaneModel, out: &mut Vec<Step>) {
    let rpm: [[f64; 4]; LANES] = std::array::from_fn(|l| four[l].command(&actions[l * act_dim..(l + 1) * act_dim]));
    let (dt, substeps) = (four[0].body().physics_dt(), four[0].body().substeps);
    for e in four.iter_mut() {
        e.body_mut().begin_physics();
    }
    for _ in 0..substeps {
        let next = step_lanes(lm, std::array::from_fn(|l| &four[l].body().state), rpm.each_ref(), dt, false);
        for (e, s) in four.iter_mut().zip(next) {
            e.body_mut().state = s;
        }
    }
    for e in four.iter_mut() {
        e.body_mut().end_physics();
        out.push(e.conclude());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::DrlPolicies;
    use crate::rng::component_rng;
    use crate::train::env::Randomize;
    use crate::train::hover::{ActionLevel, HoverTask};
    use crate::vehicle::{Quadrotor, VehicleParams};

    #[test]
    fn a_batch_steps_every_environment_bitwise_as_it_steps_alone() {
        let model = Quadrotor::new(VehicleParams::cf2x());
        let lm = LaneModel::new(&model);
        for randomize in [None, Some(Randomize::default())] {
            let one =
                HoverTask::new(model.clone(), ActionLevel::Attitude, true, (0.02, 10, 8.0), DrlPolicies::shipped())
                    .randomized(randomize);
            // Nine: two groups of four and one alone.
            let mut batch: Vec<HoverTask> = vec![one.clone(); 9];
            let mut alone: Vec<HoverTask> = vec![one; 9];
            for (k, (b, a)) in batch.iter_mut().zip(alone.iter_mut()).enumerate() {
                assert_eq!(b.reset(&mut component_rng(k as u64, "t")), a.reset(&mut component_rng(k as u64, "t")));
            }
            let mut out = Vec::new();
            for t in 0..120 {
                let actions: Vec<f32> = (0..9 * 4).map(|i| ((i * 7 + t * 3) % 11) as f32 / 5.0 - 1.0).collect();
                out.clear();
                step_batch(&mut batch, &actions, 4, Some(&lm), &mut out);
                for (k, a) in alone.iter_mut().enumerate() {
                    assert_eq!(out[k], a.step(&actions[k * 4..(k + 1) * 4]), "env {k} step {t}");
                }
            }
        }
    }
}
