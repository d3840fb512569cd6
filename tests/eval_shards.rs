//! `eval --shard K/N`, `eval merge` and `eval status` (issue #33) over the command line:
//! the merge of N shards writes the files of one unsharded run byte for byte, for several N,
//! and refuses sets that are not one complete run, saying why.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use common::{fieldpilot, scratch_dir};
use std::path::Path;

/// A small Table 2: two forests, two controllers, 3 trials each.
const RUN: [&str; 12] = [
    "eval",
    "--table",
    "2",
    "--env",
    "0.9,9",
    "--env",
    "0.9,12",
    "--controller",
    "1",
    "--controller",
    "fp",
    "--trials",
];

fn eval(extra: &[&str]) -> std::process::Output {
    let args: Vec<&str> = RUN.iter().copied().chain(["3", "--seed", "4"]).chain(extra.iter().copied()).collect();
    fieldpilot(&args)
}

fn ok(o: &std::process::Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn read(dir: &Path, f: &str) -> Vec<u8> {
    std::fs::read(dir.join(f)).unwrap_or_else(|e| panic!("{}: {e}", dir.join(f).display()))
}

#[test]
fn merged_shards_write_the_files_of_one_unsharded_run() {
    let one = scratch_dir("shards-one");
    ok(&eval(&["--out", one.to_str().unwrap()]));
    for n in [1, 2, 5] {
        let shards = scratch_dir("shards");
        for k in 1..=n {
            // Each shard on its own thread count: the slices do not depend on it.
            let threads = (1 + k % 2).to_string();
            let s = format!("{k}/{n}");
            ok(&eval(&["--out", shards.to_str().unwrap(), "--shard", &s, "--threads", &threads]));
        }
        let status = ok(&fieldpilot(&["eval", "status", shards.to_str().unwrap()]));
        assert!(
            status.contains(&format!("table2: {n} done, 0 running, 0 stopped, 0 missing of {n} shards")),
            "{status}"
        );
        let merged = scratch_dir("shards-merged");
        ok(&fieldpilot(&["eval", "merge", shards.to_str().unwrap(), "--out", merged.to_str().unwrap()]));
        for f in ["table2_trials.jsonl", "table2_trials.csv", "table2_scr.svg"] {
            assert!(read(&one, f) == read(&merged, f), "N = {n}: {f} differs");
        }
        // The markdown too, but for its first line (where and how it was made).
        let body = |d: &Path| String::from_utf8(read(d, "table2.md")).unwrap().split_once('\n').unwrap().1.to_string();
        assert_eq!(body(&one), body(&merged), "N = {n}");
        assert!(String::from_utf8(read(&merged, "table2.md")).unwrap().contains(&format!("merged from {n} shards")));
    }
}

#[test]
fn incomplete_or_mixed_shard_sets_are_refused_with_the_reason() {
    let dir = scratch_dir("shards-bad");
    let d = dir.to_str().unwrap();
    ok(&eval(&["--out", d, "--shard", "1/3"]));
    ok(&eval(&["--out", d, "--shard", "3/3"]));
    // Shard 2 never ran: status says so, --missing lists it for a resubmit, merge names it.
    let status = ok(&fieldpilot(&["eval", "status", d]));
    assert!(status.contains("table2 shard 2/3: missing") && status.contains("1 missing of 3"), "{status}");
    assert_eq!(ok(&fieldpilot(&["eval", "status", d, "--missing"])).trim(), "2");
    let o = fieldpilot(&["eval", "merge", d, "--out", scratch_dir("m").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("trial(s) missing") && err.contains("shards with missing trials: 2"), "{err}");
    // A shard of another run (another seed) beside them: refused, both commands named.
    let other = scratch_dir("shards-other");
    let args: Vec<&str> =
        RUN.iter().copied().chain(["3", "--seed", "5", "--out", other.to_str().unwrap(), "--shard", "2/3"]).collect();
    ok(&fieldpilot(&args));
    let o = fieldpilot(&[
        "eval",
        "merge",
        dir.join("table2_trials.shard-1-of-3.jsonl").to_str().unwrap(),
        other.join("table2_trials.shard-2-of-3.jsonl").to_str().unwrap(),
        dir.join("table2_trials.shard-3-of-3.jsonl").to_str().unwrap(),
        "--out",
        scratch_dir("m").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("is of another run") && err.contains("--seed 5"), "{err}");
    // A shard split another way: refused.
    ok(&eval(&["--out", other.to_str().unwrap(), "--shard", "1/2"]));
    let o = fieldpilot(&[
        "eval",
        "merge",
        dir.join("table2_trials.shard-1-of-3.jsonl").to_str().unwrap(),
        other.join("table2_trials.shard-1-of-2.jsonl").to_str().unwrap(),
        "--out",
        scratch_dir("m").to_str().unwrap(),
    ]);
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("the others are of 3"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // Bad shard specs never start.
    for bad in ["0/3", "4/3", "3"] {
        let o = eval(&["--out", d, "--shard", bad]);
        assert!(String::from_utf8_lossy(&o.stderr).contains("expected K/N"), "{bad}");
    }
    let o = eval(&["--shard", "1/2"]);
    assert_eq!(o.status.code(), Some(2), "--shard needs --out");
}

#[test]
fn a_sweep_flies_one_cell_per_value_and_shards_like_any_run() {
    let sweep =
        ["eval", "--table", "4", "--trials", "4", "--seed", "5", "--controller", "fieldpilot", "--controller", "1"];
    let with = |extra: &[&str]| -> Vec<String> {
        sweep
            .iter()
            .chain(["--sweep", "FP_LAMBDA=0.12,0.24", "--sweep", "FP_CLIP=0.25,0.35"].iter())
            .chain(extra)
            .map(|s| s.to_string())
            .collect()
    };
    let one = scratch_dir("sweep-one");
    let args = with(&["--out", one.to_str().unwrap()]);
    let md = ok(&fieldpilot(&args.iter().map(String::as_str).collect::<Vec<_>>()));
    // Two controllers × a 2 × 2 grid: eight cells, each named by its point, each its own config.
    for point in [
        "FP_LAMBDA=0.12 FP_CLIP=0.25",
        "FP_LAMBDA=0.12 FP_CLIP=0.35",
        "FP_LAMBDA=0.24 FP_CLIP=0.25",
        "FP_LAMBDA=0.24 FP_CLIP=0.35",
    ] {
        for c in ["trap fieldpilot", "trap c1"] {
            assert!(md.contains(&format!("| {c} {point} |")), "{c} {point}:\n{md}");
        }
    }
    let jsonl = String::from_utf8(read(&one, "table4_trials.jsonl")).unwrap();
    let configs: std::collections::BTreeSet<&str> =
        jsonl.lines().map(|l| l.split("\"config\":\"").nth(1).unwrap().split('"').next().unwrap()).collect();
    assert_eq!(configs.len(), 8, "one recorded config per cell");
    assert!(std::fs::read_to_string(one.join("table4.md")).unwrap().starts_with("<!-- made by `fieldpilot eval --table 4 --trials 4 --seed 5 --sweep FP_LAMBDA=0.12,0.24 --sweep FP_CLIP=0.25,0.35"));
    // Sharded in 3 and merged: the same files.
    let shards = scratch_dir("sweep-shards");
    for k in 1..=3 {
        let s = format!("{k}/3");
        let args = with(&["--out", shards.to_str().unwrap(), "--shard", &s]);
        ok(&fieldpilot(&args.iter().map(String::as_str).collect::<Vec<_>>()));
    }
    let merged = scratch_dir("sweep-merged");
    ok(&fieldpilot(&["eval", "merge", shards.to_str().unwrap(), "--out", merged.to_str().unwrap()]));
    for f in ["table4_trials.jsonl", "table4_trials.csv", "table4_scr.svg"] {
        assert!(read(&one, f) == read(&merged, f), "{f} differs");
    }
    // A parameter eval does not fly, and a value it refuses.
    for (bad, needle) in [
        ("FP_STATUS_HZ=1,2", "does not change what eval flies"),
        ("FP_LAMBDA=-1", "lambda"),
        ("FP_NOPE=1", "no parameter FP_NOPE"),
    ] {
        let o = fieldpilot(&["eval", "--table", "4", "--trials", "1", "--sweep", bad]);
        assert_eq!(o.status.code(), Some(1), "{bad}");
        assert!(String::from_utf8_lossy(&o.stderr).contains(needle), "{bad}: {}", String::from_utf8_lossy(&o.stderr));
    }
}

#[test]
fn a_sharded_seed_sweep_trains_what_one_sweep_trains_and_the_merge_picks_and_reports() {
    let train = |out: &Path, extra: &[&str]| {
        let o = out.to_str().unwrap();
        let mut args =
            vec!["train", "--seeds", "3..5", "--episodes", "2", "--only", "vertical", "--print-every", "0", "--out", o];
        args.extend_from_slice(extra);
        ok(&fieldpilot(&args));
    };
    let one = scratch_dir("seeds-one");
    train(&one, &[]);
    let shards = scratch_dir("seeds-shards");
    train(&shards, &["--shard", "2/2"]);
    train(&shards, &["--shard", "1/2", "--threads", "1"]);
    for seed in 3..=5 {
        let f = format!("seed-{seed}/vertical.toml");
        assert!(read(&one, &f) == read(&shards, &f), "seed {seed}: the shard trained another network");
    }
    let best = scratch_dir("seeds-best");
    let report = ok(&fieldpilot(&["train", "merge", shards.to_str().unwrap(), "--out", best.to_str().unwrap()]));
    let picked: u64 =
        report.split("vertical from seed ").nth(1).unwrap().trim_end_matches(['.', '\n']).parse().unwrap();
    assert!(read(&best, "vertical.toml") == read(&shards, &format!("seed-{picked}/vertical.toml")));
    assert!(
        report.contains(&format!("| {picked} |"))
            && std::fs::read_to_string(best.join("seeds.md")).unwrap().contains('*')
    );
    // A seed gone: named with its shard.
    std::fs::remove_dir_all(shards.join("seed-4")).unwrap();
    let o = fieldpilot(&["train", "merge", shards.to_str().unwrap(), "--out", best.to_str().unwrap()]);
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("not trained (or not finished): 4 (shard 2/2)"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}
