use super::*;
use crate::control::apf::ApfVariant;
use crate::control::{AvoidParams, Avoider, DrlCascade};
use crate::eval::experiment::{run_resumable, to_jsonl, to_jsonl_line};
use crate::eval::tables::{Table, cells};
use crate::vehicle::{Quadrotor, VehicleParams};

/// A small run: controller 1 and fieldpilot's method in the (0.9, 9) forest, 5 trials each,
/// 150 control steps a trial (cheap; the records are as deterministic as a full trial's).
fn small(seed: u64) -> Experiment {
    let base = AvoidParams::default();
    let mut cells =
        cells(Table::Crossing, &base, &[(0.9, 9)], &[Avoider::Paper(ApfVariant::Full), Avoider::Fieldpilot]);
    for c in &mut cells {
        c.max_steps = 150;
    }
    Experiment { cells, trials: 5, seed, threads: 2 }
}

fn fly_shard(e: &Experiment, shard: Option<Shard>) -> Vec<TrialRecord> {
    let model = Quadrotor::new(VehicleParams::cf2x());
    let cascade = DrlCascade::shipped(model.clone());
    run_shard(&model, &cascade, e, shard, Vec::new(), &|_| {}, &|_, _| {})
}

fn text(e: &Experiment, records: &[TrialRecord]) -> String {
    records.iter().map(|r| to_jsonl_line(e, r) + "\n").collect()
}

#[test]
fn shards_are_disjoint_and_cover_every_job_for_any_n() {
    let e = small(1);
    let all = jobs(&e, None);
    assert_eq!(all.len(), 10);
    for n in [1, 2, 3, 4, 7, 10, 13] {
        let mut union: Vec<(usize, usize)> = (1..=n).flat_map(|k| jobs(&e, Some(Shard { k, n }))).collect();
        assert_eq!(union.len(), all.len(), "N = {n}: no job twice");
        union.sort_unstable();
        assert_eq!(union, all, "N = {n}: every job once");
    }
    assert_eq!(Shard::parse("3/8"), Ok(Shard { k: 3, n: 8 }));
    for bad in ["0/4", "5/4", "4", "a/b", "1/0", ""] {
        assert!(Shard::parse(bad).is_err(), "{bad}");
    }
}

#[test]
fn merged_shards_are_byte_identical_to_one_unsharded_run() {
    let e = small(7);
    let model = Quadrotor::new(VehicleParams::cf2x());
    let cascade = DrlCascade::shipped(model.clone());
    let one = to_jsonl(&e, &run_resumable(&model, &cascade, &e, Vec::new(), &|_| {}, &|_, _| {}));
    for n in [2, 3, 4] {
        // Each shard on another thread count, its file in the order the shard flew it.
        let files: Vec<(String, String)> = (1..=n)
            .map(|k| {
                let e = Experiment { threads: 1 + k % 2, ..e.clone() };
                let s = Shard { k, n };
                (s.tag(), text(&e, &fly_shard(&e, Some(s))))
            })
            .rev()
            .collect();
        let merged = merge(&e, &files, Some(n)).unwrap();
        assert_eq!(to_jsonl(&e, &merged), one, "N = {n}");
    }
}

#[test]
fn mixed_incomplete_or_overlapping_sets_are_refused_by_name() {
    let e = small(9);
    let (a, b) = (Shard { k: 1, n: 2 }, Shard { k: 2, n: 2 });
    let (ra, rb) = (fly_shard(&e, Some(a)), fly_shard(&e, Some(b)));
    let (ta, tb) = (text(&e, &ra), text(&e, &rb));
    // One shard missing: the missing trials and their shard are named.
    let err = merge(&e, &[("a".into(), ta.clone())], Some(2)).unwrap_err();
    let MergeError::Missing { count, shards, .. } = &err else { panic!("{err}") };
    assert_eq!((*count, shards.as_slice()), (rb.len(), [2].as_slice()));
    assert!(err.to_string().contains("shard 2/2"), "{err}");
    // A shard given twice, and a trial repeated inside one file.
    let err = merge(&e, &[("a".into(), ta.clone()), ("a again".into(), ta.clone()), ("b".into(), tb.clone())], Some(2));
    assert!(matches!(err, Err(MergeError::Twice { count, .. }) if count == ra.len()), "{err:?}");
    let doubled = format!("{tb}{}", tb.lines().next().unwrap());
    let err = merge(&e, &[("a".into(), ta.clone()), ("b".into(), doubled)], Some(2)).unwrap_err();
    assert!(matches!(err, MergeError::Twice { count: 1, .. }), "{err}");
    // Another seed, other options: not a shard of this run.
    let other_seed = Experiment { seed: 10, ..e.clone() };
    let tc = text(&other_seed, &fly_shard(&other_seed, Some(b)));
    let err = merge(&e, &[("a".into(), ta.clone()), ("c".into(), tc)], Some(2)).unwrap_err();
    assert!(matches!(&err, MergeError::Foreign { file, why } if file == "c" && why[0].contains("--seed")), "{err}");
    let mut other = e.clone();
    other.cells[1].max_steps = 151;
    let td = text(&other, &rb);
    let err = merge(&e, &[("a".into(), ta.clone()), ("d".into(), td)], Some(2)).unwrap_err();
    assert!(err.to_string().contains("other options"), "{err}");
    // A torn line is not a record.
    let torn = format!("{tb}{{\"cell\": \"(0.9");
    let err = merge(&e, &[("a".into(), ta), ("b".into(), torn)], Some(2)).unwrap_err();
    assert_eq!(err, MergeError::Unreadable { file: "b".into(), lines: 1 });
}
