//! The report of a training run, pure: each network's wall time taken from the progress
//! log, its speeds, the progress line, and the learning curves as CSV and as curves to plot.
//! Writing files and printing are the command line's.

use super::{ControllerKind, EpisodeLog, Trained};
use std::sync::{Mutex, PoisonError};

/// Per network: the wall time (s since the run's start) of its first and last logged
/// episode, recorded from the progress callback (which any training thread may call).
#[derive(Debug, Default)]
pub struct Spans(Mutex<Vec<(ControllerKind, f64, f64)>>);

impl Spans {
    /// An episode of `kind` was logged at `now_s`.
    pub fn seen(&self, kind: ControllerKind, now_s: f64) {
        let mut s = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        match s.iter_mut().find(|x| x.0 == kind) {
            Some(x) => x.2 = now_s,
            None => s.push((kind, now_s, now_s)),
        }
    }

    /// Each network's own wall time (s): from the time the stage before it ended (the angular
    /// and vertical networks train at once from the start, the horizontal one after both; the
    /// first episode is logged only at its end) to its last episode. 0 for one never logged.
    pub fn seconds(&self, kind: ControllerKind) -> f64 {
        let s = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        s.iter().find(|x| x.0 == kind).map_or(0.0, |x| {
            let began = if kind == ControllerKind::Horizontal {
                s.iter().filter(|y| y.0 != ControllerKind::Horizontal).map(|y| y.2).fold(0.0, f64::max)
            } else {
                0.0
            };
            x.2 - began
        })
    }
}

/// The progress line of an episode, at `secs` into the run.
pub fn progress_line(l: &EpisodeLog, secs: f64) -> String {
    format!(
        "{:<10} episode {:>4}  return {:>8.4}  final |e| {:>8.4}  critic loss {:>10.3e}  {:>6} steps  {:>7.1} s",
        l.controller.name(),
        l.episode,
        l.episode_return,
        l.final_abs_error,
        l.critic_loss,
        l.total_steps,
        secs
    )
}

/// The speed table: per network its episodes, environment steps, updates, wall time and rates.
pub fn speed_table(results: &[(Trained, f64)]) -> String {
    let mut out = format!(
        "{:<10} {:>9} {:>10} {:>10} {:>12} {:>13} {:>13}\n",
        "network", "episodes", "env steps", "updates", "wall time", "env steps/s", "updates/s"
    );
    for (t, secs) in results {
        out.push_str(&format!(
            "{:<10} {:>9} {:>10} {:>10} {:>10.1} s {:>13.0} {:>13.0}\n",
            t.kind.name(),
            t.log.len(),
            t.env_steps,
            t.updates,
            secs,
            t.env_steps as f64 / secs,
            t.updates as f64 / secs
        ));
    }
    out
}

/// `learning_curve.csv`: one row per episode of every network.
pub fn learning_curve_csv<'a>(trained: impl IntoIterator<Item = &'a Trained>) -> String {
    let mut csv = String::from("controller,episode,return,final_abs_error,critic_loss,total_steps\n");
    for t in trained {
        for l in &t.log {
            csv.push_str(&format!(
                "{},{},{},{},{},{}\n",
                t.kind.name(),
                l.episode,
                l.episode_return,
                l.final_abs_error,
                l.critic_loss,
                l.total_steps
            ));
        }
    }
    csv
}

/// One curve: its name and (episode, value) points.
pub type Curve = (String, Vec<(f64, f64)>);

/// A network's panel of the learning-curve plot: its title, the return and the final |e|
/// per episode.
pub fn curves(t: &Trained) -> (String, [Curve; 2]) {
    let of = |f: fn(&EpisodeLog) -> f64| t.log.iter().map(|l| (l.episode as f64, f(l))).collect();
    (
        format!("{} network", t.kind.name()),
        [("return".into(), of(|l| l.episode_return)), ("final |e|".into(), of(|l| l.final_abs_error))],
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::drl::DrlPolicies;

    fn log(kind: ControllerKind, episode: usize) -> EpisodeLog {
        EpisodeLog {
            controller: kind,
            episode,
            episode_return: 0.5 * episode as f64,
            final_abs_error: 0.25,
            critic_loss: 1e-3,
            total_steps: 100 * episode,
        }
    }

    #[test]
    fn each_network_is_timed_from_the_end_of_the_stage_before() {
        let s = Spans::default();
        for (k, t) in [
            (ControllerKind::Angular, 1.0),
            (ControllerKind::Vertical, 2.0),
            (ControllerKind::Angular, 4.0),
            (ControllerKind::Vertical, 10.0),
            (ControllerKind::Horizontal, 12.0),
            (ControllerKind::Horizontal, 30.0),
        ] {
            s.seen(k, t);
        }
        assert_eq!(
            [ControllerKind::Angular, ControllerKind::Vertical, ControllerKind::Horizontal].map(|k| s.seconds(k)),
            [4.0, 10.0, 20.0]
        );
        assert_eq!(Spans::default().seconds(ControllerKind::Angular), 0.0);
    }

    #[test]
    fn the_csv_and_the_curves_have_every_episode() {
        let t = Trained {
            kind: ControllerKind::Vertical,
            actor: DrlPolicies::shipped().vertical,
            log: vec![log(ControllerKind::Vertical, 1), log(ControllerKind::Vertical, 2)],
            updates: 50,
            env_steps: 200,
        };
        let csv = learning_curve_csv([&t]);
        assert_eq!(
            csv,
            "controller,episode,return,final_abs_error,critic_loss,total_steps\n\
             vertical,1,0.5,0.25,0.001,100\nvertical,2,1,0.25,0.001,200\n"
        );
        let (title, [ret, err]) = curves(&t);
        assert_eq!(
            (title.as_str(), ret.1, err.1),
            ("vertical network", vec![(1.0, 0.5), (2.0, 1.0)], vec![(1.0, 0.25), (2.0, 0.25)])
        );
        let table = speed_table(&[(t, 2.0)]);
        assert!(
            table.lines().nth(1).unwrap().contains("vertical           2        200         50        2.0 s"),
            "{table}"
        );
    }
}
