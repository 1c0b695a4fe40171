//! `sage explore precision` and `sage explore faults` run the app that `--screens` and
//! `--archetype` name: their fault-free SAGE run is the run `sage explore` makes on the
//! same generated app. `sage explore reach` on a DroidBot folder, and the same count in
//! `compare`.

use crate::perturb_vlm::{p, sage};

/// `sage ARGS --json`'s one JSON object.
fn json(args: &[&str]) -> serde_json::Value {
    serde_json::from_slice(&sage(args).stdout).expect("--json prints one JSON object")
}

fn count(v: &serde_json::Value) -> u64 {
    v.as_u64()
        .or_else(|| v.as_f64().map(|x| x as u64))
        .expect("a count")
}

#[test]
fn precision_and_faults_explore_the_named_size_and_archetype() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let app = tmp.path().join("drawer.json");
    let out = tmp.path().join("run");
    let sized = ["--apps", "1", "--steps", "30", "--screens", "40"];

    sage(&[
        "sim",
        "generate",
        "--seed",
        "1",
        "--screens",
        "40",
        "--archetype",
        "drawer",
        "--out",
        p(&app),
    ]);
    let spec = format!("sim:{}", p(&app));
    let direct = json(&[
        "explore",
        "--app",
        &spec,
        "--policy",
        "sage",
        "--steps",
        "30",
        "--seed",
        "1",
        "--json",
        "--out",
        p(&out),
    ]);
    let want = count(&direct["truth_screens_visited"]);

    let mut args = vec!["explore", "precision"];
    args.extend(sized);
    args.extend(["--archetype", "drawer", "--judge", "xml", "--json"]);
    let pr = json(&args);
    assert_eq!(count(&pr["runs"][0]["truth_screens_visited"]), want);

    let mut args = vec!["explore", "faults"];
    args.extend(sized);
    args.extend(["--archetype", "drawer", "--json"]);
    let f = json(&args);
    let none = f["rows"]
        .as_array()
        .and_then(|rows| rows.iter().find(|r| r["faults"] == "none"))
        .expect("a fault-free row");
    assert_eq!(count(&none["mean_truth_screens_visited"]), want);

    // Another archetype is another app: the default `tabs` run differs here.
    let mut args = vec!["explore", "precision"];
    args.extend(sized);
    args.extend(["--judge", "xml", "--json"]);
    let tabs = json(&args);
    assert_ne!(count(&tabs["runs"][0]["truth_screens_visited"]), want);
    assert!(out.join("graph.json").is_file());
}

/// `sage explore reach` reads a DroidBot folder (utg.js + events/) and prints the
/// content-free state strings met after each count of events; `compare` gives the
/// same count per simulated run.
#[test]
fn reach_reads_a_droidbot_folder_and_compare_counts_the_same_strings() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let run = tmp.path().join("droidbot");
    std::fs::create_dir_all(run.join("events")).expect("mkdir");
    std::fs::write(
        run.join("utg.js"),
        r#"var utg = {"app_package": "com.app", "nodes": [
 {"state_str": "a", "structure_str": "S1", "package": "com.app", "activity": ".Main"},
 {"state_str": "b", "structure_str": "S1", "package": "com.app", "activity": ".Main"},
 {"state_str": "c", "structure_str": "S2", "package": "com.app", "activity": ".Form"}]}"#,
    )
    .expect("utg.js");
    for (i, (a, b)) in [("a", "b"), ("b", "a"), ("a", "c")].iter().enumerate() {
        std::fs::write(
            run.join(format!("events/event_{i}.json")),
            format!(r#"{{"start_state": "{a}", "stop_state": "{b}"}}"#),
        )
        .expect("event");
    }
    let v = json(&["explore", "reach", "--at", "2,3,9", "--json", p(&run)]);
    let r = &v["runs"][0]["reach"];
    assert_eq!((count(&r["states"]), count(&r["structures"])), (3, 2));
    let curve: Vec<(u64, u64)> = r["curve"]
        .as_array()
        .expect("curve")
        .iter()
        .map(|x| (count(&x["events"]), count(&x["structures"])))
        .collect();
    assert_eq!(curve, vec![(2, 1), (3, 2)], "9 is past the end");
    let table = String::from_utf8(sage(&["explore", "reach", "--at", "2,9", p(&run)]).stdout)
        .expect("utf-8");
    assert!(table.contains("| 1 (1) | - |"), "{table}");

    let v = json(&[
        "explore",
        "compare",
        "--apps",
        "2",
        "--screens",
        "40",
        "--steps",
        "60",
        "--policies",
        "dfs-greedy",
        "--json",
    ]);
    let runs: Vec<u64> = v["runs"]
        .as_array()
        .expect("runs")
        .iter()
        .map(|r| count(&r["droidbot_structures"]))
        .collect();
    assert!(runs.iter().all(|n| *n > 1), "{runs:?}");
    let mean = v["policies"][0]["mean_droidbot_structures"]
        .as_f64()
        .expect("mean");
    assert!((mean - runs.iter().sum::<u64>() as f64 / 2.0).abs() < 1e-9);
}
