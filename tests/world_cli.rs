//! `fieldpilot world`, the bundled worlds, and the CLI surface.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use common::{fieldpilot, scratch_dir};
use fieldpilot::world::World;
use fieldpilot::world::scenario::{CrossingParams, crossing, single_agent, trap};

const BUNDLED: &[(&str, &[&str])] = &[
    (
        "missions/worlds/crossing_dmin0.7_n12_seed3.toml",
        &["--scenario", "crossing", "--dmin", "0.7", "--n", "12", "--seed", "3"],
    ),
    ("missions/worlds/trap_dmin0.7_seed1.toml", &["--scenario", "trap", "--seed", "1"]),
    ("missions/worlds/single_seed2.toml", &["--scenario", "single", "--seed", "2"]),
];

#[test]
fn generated_worlds_are_reproduced_byte_for_byte() {
    // The committed files were written by the commands below. If this fails, the generator
    // or the RNG stream changed: every seeded world of every user changes with it. Re-mint
    // only on purpose (`fieldpilot world ... > FILE` for each row) and say so in the commit.
    for (file, args) in BUNDLED {
        let committed = std::fs::read_to_string(format!("{}/{file}", env!("CARGO_MANIFEST_DIR"))).unwrap();
        let mut a = vec!["world"];
        a.extend_from_slice(args);
        let o = fieldpilot(&a);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(
            String::from_utf8(o.stdout).unwrap(),
            committed,
            "{file} is no longer what `fieldpilot world {}` writes",
            args.join(" ")
        );
    }
}

#[test]
fn world_files_load_and_match_the_library_generators() {
    let dir = env!("CARGO_MANIFEST_DIR");
    let load = |f: &str| World::from_file(std::path::Path::new(&format!("{dir}/{f}"))).unwrap();
    assert_eq!(load(BUNDLED[0].0), crossing(&CrossingParams::paper(0.7, 12), 3).unwrap());
    assert_eq!(load(BUNDLED[1].0), trap(0.7, 1).unwrap());
    assert_eq!(load(BUNDLED[2].0), single_agent(2).unwrap());
    let open = load("missions/worlds/open_crossing.toml");
    assert_eq!(open.vehicles.len(), 3);
    assert!(open.cylinders.is_empty());
}

#[test]
fn world_writes_to_a_file_and_rejects_bad_options() {
    let d = scratch_dir("world");
    let out = d.join("w.toml");
    let o = fieldpilot(&[
        "world",
        "--scenario",
        "crossing",
        "--dmin",
        "0.9",
        "--n",
        "9",
        "--agents",
        "6",
        "--seed",
        "11",
        "--out",
        &out.display().to_string(),
    ]);
    assert!(o.status.success());
    let w = World::from_file(&out).unwrap();
    assert_eq!((w.cylinders.len(), w.vehicles.len()), (9, 6));
    for (args, needle) in [
        (vec!["world", "--scenario", "crossing", "--n", "200", "--dmin", "0.9"], "cannot place"),
        (vec!["world", "--scenario", "crossing", "--dmin", "-1"], "non-negative"),
        (vec!["world", "--scenario", "single", "--dmin", "0.8"], "fixed d_min"),
        (vec!["world", "--agents", "0"], "--agents"),
    ] {
        let o = fieldpilot(&args);
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(needle), "{args:?}: {e}");
    }
}

#[test]
fn help_lists_every_subcommand() {
    let o = fieldpilot(&["--help"]);
    assert!(o.status.success());
    let help = String::from_utf8(o.stdout).unwrap();
    for sub in ["sim", "bridge", "train", "eval", "plot", "fly", "world", "mission", "replay-motors", "run", "vehicle"]
    {
        assert!(help.lines().any(|l| l.trim_start().starts_with(sub)), "{sub} missing from --help:\n{help}");
    }
}

#[test]
fn run_flies_the_bundled_default_and_a_crossing_world_alone_without_cylinders() {
    // The README's main-job command.
    let o = fieldpilot(&["run"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8(o.stdout).unwrap();
    assert!(out.contains("3/3 reached"), "{out}");
    // The acceptance case through the CLI.
    let w = format!("{}/{}", env!("CARGO_MANIFEST_DIR"), BUNDLED[0].0);
    let o = fieldpilot(&["run", "--world", &w, "--without-cylinders", "--one-at-a-time"]);
    assert!(o.status.success());
    assert!(String::from_utf8(o.stdout).unwrap().contains("3/3 reached"));
    // With the cylinders and no avoidance, the baseline crashes: exit status 1, and the hit is named.
    let o = fieldpilot(&["run", "--world", &w]);
    assert_eq!(o.status.code(), Some(1));
    let out = String::from_utf8(o.stdout).unwrap();
    assert!(out.contains("collided with cylinder"), "{out}");
}

#[test]
fn vehicle_prints_the_derived_numbers() {
    let o = fieldpilot(&["vehicle"]);
    assert!(o.status.success());
    let out = String::from_utf8(o.stdout).unwrap();
    assert!(out.contains("hover rpm") && out.contains("14468."), "{out}");
    let d = scratch_dir("veh");
    let bad = d.join("v.toml");
    std::fs::write(&bad, fieldpilot::vehicle::CF2X_TOML.replace("yaw_torque_sign = 1", "yaw_torque_sign = 2")).unwrap();
    let o = fieldpilot(&["vehicle", "--vehicle", &bad.display().to_string()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("yaw_torque_sign"));
}

#[test]
fn eval_writes_the_tables_and_every_trial_and_rejects_bad_options() {
    let d = scratch_dir("eval");
    let out = d.join("out");
    let o = fieldpilot(&[
        "eval",
        "--table",
        "2",
        "--trials",
        "2",
        "--env",
        "0.9,9",
        "--controller",
        "1",
        "--threads",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = String::from_utf8(o.stdout).unwrap();
    for needle in ["**Table 2**", "**Table 3**", "**Table 7**", "| (0.9, 9) | 1 |", "(0.989)"] {
        assert!(md.contains(needle), "{needle} missing:\n{md}");
    }
    let csv = std::fs::read_to_string(out.join("table2_trials.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2 * 3, "one row per vehicle of every trial:\n{csv}");
    let jsonl = std::fs::read_to_string(out.join("table2_trials.jsonl")).unwrap();
    assert_eq!(jsonl.lines().count(), 2);
    assert!(jsonl.lines().all(|l| l.starts_with('{') && l.ends_with('}') && l.contains("\"world_seed\":")));
    assert!(
        std::fs::read_to_string(out.join("table2.md")).unwrap().starts_with("<!-- made by `fieldpilot eval --table 2")
    );
    assert!(std::fs::read_to_string(out.join("table2_scr.svg")).unwrap().starts_with("<svg"));
    for (args, needle) in [
        (vec!["eval", "--table", "9"], "--table 9"),
        (vec!["eval", "--env", "0.7"], "--env 0.7"),
        (vec!["eval", "--lambda=-1"], "lambda"),
        (vec!["eval", "--v-tilde", "fast"], "--v-tilde fast"),
        (vec!["eval", "--scan-noise", "0.02"], "--scan-noise needs --sensor scan"),
        (vec!["eval", "--sensor", "scan", "--scan-noise", "nan"], "--scan-noise NaN"),
    ] {
        let o = fieldpilot(&args);
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains(needle),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

#[test]
fn every_table_flies_the_scan_when_asked_and_says_so() {
    let d = scratch_dir("eval-scan");
    let out = d.join("out");
    let run = |sensor: &[&str]| {
        let mut args = vec!["eval", "--table", "4", "--trials", "4", "--controller", "1", "--threads", "1"];
        args.extend_from_slice(sensor);
        args.extend_from_slice(&["--out", out.to_str().unwrap()]);
        let o = fieldpilot(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        (String::from_utf8(o.stdout).unwrap(), std::fs::read_to_string(out.join("table4_trials.jsonl")).unwrap())
    };
    let (ideal_md, ideal) = run(&[]);
    let (scan_md, scan) = run(&["--sensor", "scan", "--scan-noise", "0.02"]);
    assert!(!ideal_md.contains("Sensor: scan"), "{ideal_md}");
    assert!(scan_md.starts_with("Sensor: scan 2 cm (`--sensor scan --scan-noise 0.02`)"), "{scan_md}");
    let made = std::fs::read_to_string(out.join("table4.md")).unwrap();
    assert!(made.contains("--sensor scan --scan-noise 0.02`"), "{made}");
    // The same worlds, flown with another sensor: other trajectories.
    assert_ne!(ideal, scan);
}

#[test]
fn plot_draws_a_trial_from_above() {
    let d = scratch_dir("plot");
    let svg = d.join("t.svg");
    let o = fieldpilot(&[
        "plot",
        "--scenario",
        "single",
        "--seed",
        "2",
        "--controller",
        "astar",
        "--out",
        svg.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = std::fs::read_to_string(&svg).unwrap();
    let circles = |fill: &str| s.lines().filter(|l| l.starts_with("<circle") && l.contains(fill)).count();
    assert_eq!(circles("#ccc"), 12, "twelve cylinders");
    assert_eq!(circles("fill=\"white\""), 1, "one start marker");
    assert!(s.contains("<polyline") && s.contains("reached at"));
    // A value no command knows is clap's usage error; one plot cannot fly is refused.
    let o = fieldpilot(&["plot", "--controller", "7", "--out", svg.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let o = fieldpilot(&["plot", "--controller", "se3", "--out", svg.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
}

#[test]
fn sim_rejects_bad_options_before_binding_anything() {
    for (args, needle) in [
        (vec!["sim", "--speed", "0"], "needs --lockstep"),
        (vec!["sim", "--home", "100,0,0"], "--home 100,0,0"),
        (vec!["sim", "--vehicles", "0"], "--vehicles"),
        (vec!["sim", "--world", "/nonexistent.toml"], "cannot read"),
    ] {
        let o = fieldpilot(&args);
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains(needle),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

#[test]
fn fly_crosses_the_default_forest_over_udp_and_bridge_refuses_bad_options() {
    let d = scratch_dir("fly");
    let o = fieldpilot(&["fly", "--out", d.to_str().unwrap()]);
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "{out}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("3/3 reached") && out.contains("0 lockstep timeouts"), "{out}");
    assert!(std::fs::read_to_string(d.join("fly.svg")).unwrap().contains("<polyline"));
    assert!(std::fs::metadata(d.join("fly.tlog")).unwrap().len() > 10_000);
    for (args, needle) in [
        (vec!["bridge", "--autopilot", "serial:///dev/ttyUSB0"], "expected serial:DEVICE:BAUD"),
        (vec!["bridge", "--autopilot", "serial:/dev/fieldpilot-no-such-port:57600"], "cannot open the autopilot link"),
        (vec!["bridge", "--goto", "1,2"], "--goto"),
        (vec!["fly", "--max-time", "0"], "--max-time"),
    ] {
        let o = fieldpilot(&args);
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains(needle),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

#[test]
fn an_interrupted_eval_resumes_without_redoing_or_losing_trials() {
    let d = scratch_dir("resume");
    let out = d.join("out");
    let args = [
        "eval",
        "--table",
        "2",
        "--trials",
        "3",
        "--env",
        "0.9,9",
        "--controller",
        "1",
        "--out",
        out.to_str().unwrap(),
    ];
    let o = fieldpilot(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let full = std::fs::read_to_string(out.join("table2_trials.jsonl")).unwrap();
    assert_eq!(full.lines().count(), 3);
    // As if killed after the first trial, in the middle of writing the second line.
    let first = full.lines().next().unwrap();
    std::fs::write(out.join("table2_trials.jsonl"), format!("{first}\n{{\"cell\":\"(0.9")).unwrap();
    let mut resumed: Vec<&str> = args.to_vec();
    resumed.push("--resume");
    let o = fieldpilot(&resumed);
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("resuming, 1 trials done, 1 unreadable"), "{err}");
    assert!(err.contains("2/2 trials"), "only the missing two ran: {err}");
    assert_eq!(std::fs::read_to_string(out.join("table2_trials.jsonl")).unwrap(), full);
    let o = fieldpilot(&["eval", "--resume"]);
    assert_eq!(o.status.code(), Some(2), "--resume needs --out");
}

#[test]
fn regress_13_a_short_patrol_says_its_memory_was_not_sampled_instead_of_0_kib() {
    // Issue #13: `fly --patrol` printed "RSS 0 KiB" when it ended before the first sample.
    let d = scratch_dir("patrol");
    let o = fieldpilot(&["fly", "--patrol", "--max-time", "15", "--out", d.to_str().unwrap()]);
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "{out}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("RSS not sampled") && !out.contains("RSS 0 KiB"), "{out}");
}

#[test]
fn sim_opens_the_open_sky_world_by_default_and_mission_reads_plans() {
    let o = fieldpilot(&[
        "sim",
        "--lockstep",
        "--speed",
        "0",
        "--duration",
        "0.2",
        "--onboard-port",
        "0",
        "--gcs-port",
        "0",
    ]);
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "{out}");
    assert!(out.contains("world open_sky (open sky), 1 vehicle(s)"), "{out}");
    // `fieldpilot mission`: what PX4 would say of a plan; 2 for an unreadable file.
    let ok = fieldpilot(&["mission", "missions/corridor.plan"]);
    assert!(ok.status.success() && String::from_utf8_lossy(&ok.stdout).contains("PX4 would fly it"));
    let d = scratch_dir("mission");
    let bad = d.join("bad.plan");
    std::fs::write(&bad, "{\"fileType\": \"Plan\", \"mission\": {\"items\": [{\"type\": \"ComplexItem\", \"complexItemType\": \"StructureScan\"}]}}").unwrap();
    let o = fieldpilot(&["mission", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("StructureScan"));
    // A takeoff after a waypoint: PX4's feasibility check refuses it (exit 1), naming why.
    let late = d.join("late.plan");
    let item = |cmd: u16, alt: f64| {
        format!(
            "{{\"type\": \"SimpleItem\", \"command\": {cmd}, \"frame\": 3, \"autoContinue\": true, \"params\": [0, 0, 0, null, 47.3978, 8.5456, {alt}]}}"
        )
    };
    std::fs::write(
        &late,
        format!(
            "{{\"fileType\": \"Plan\", \"version\": 1, \"mission\": {{\"version\": 2, \"items\": [{}, {}]}}}}",
            item(16, 5.0),
            item(22, 5.0)
        ),
    )
    .unwrap();
    let o = fieldpilot(&["mission", late.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stdout).contains("takeoff not first waypoint item"));
}

/// One `--controller` value set for every command (issue #30): a value no command knows is
/// a usage error (clap's exit code 2, with the values listed); a known one a command cannot
/// fly is refused by that command, saying which it flies.
#[test]
fn every_command_takes_one_controller_value_set() {
    for (args, code, needle) in [
        (vec!["eval", "--controller", "4"], 2, "invalid value '4' for '--controller"),
        (vec!["bridge", "--controller", "7"], 2, "possible values: fieldpilot, 1, 2, 3, se3, drl, astar"),
        (
            vec!["bridge", "--controller", "se3"],
            1,
            "--controller se3: this command flies fieldpilot or the paper's 1, 2, 3",
        ),
        (vec!["eval", "--controller", "drl"], 1, "--controller drl: this command flies"),
        (vec!["run", "--controller", "astar"], 1, "A* is `fieldpilot plot --controller astar`"),
        (vec!["sim", "--controller", "fieldpilot"], 1, "the sim's own modes fly drl or se3"),
    ] {
        let o = fieldpilot(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(code), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    // The old spellings still work: `run --controller apf1`, `fp`.
    let o = fieldpilot(&["run", "--controller", "apf1", "--max-steps", "5"]);
    assert!(o.status.success() && String::from_utf8_lossy(&o.stdout).contains("controller 1,"));
    let o = fieldpilot(&["run", "--controller", "fp", "--max-steps", "5"]);
    assert!(o.status.success() && String::from_utf8_lossy(&o.stdout).contains("controller fieldpilot,"));
}
