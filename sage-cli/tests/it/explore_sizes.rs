//! `sage explore precision` and `sage explore faults` run the app that `--screens` and
//! `--archetype` name: their fault-free SAGE run is the run `sage explore` makes on the
//! same generated app.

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
