//! `sage explore precision` and `sage explore faults` run the app that `--screens` and
//! `--archetype` name: their fault-free SAGE run is the run `sage explore` makes on the
//! same generated app.

use std::path::Path;
use std::process::Command;

fn sage(args: &[&str]) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_sage"))
        .args(args)
        .output()
        .expect("run sage");
    assert!(
        o.status.success(),
        "sage {args:?} failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).expect("--json prints one JSON object")
}

fn truth(v: &serde_json::Value) -> u64 {
    v.as_u64()
        .or_else(|| v.as_f64().map(|x| x as u64))
        .expect("a count")
}

#[test]
fn precision_and_faults_explore_the_named_size_and_archetype() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let app = tmp.path().join("drawer.json");
    let app_s = app.to_str().unwrap();
    let out = tmp.path().join("run");
    let sized = ["--apps", "1", "--steps", "30", "--screens", "40"];

    let o = Command::new(env!("CARGO_BIN_EXE_sage"))
        .args(["sim", "generate", "--seed", "1", "--screens", "40"])
        .args(["--archetype", "drawer", "--out", app_s])
        .output()
        .expect("run sage sim generate");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let direct = sage(&[
        "explore",
        "--app",
        &format!("sim:{app_s}"),
        "--policy",
        "sage",
        "--steps",
        "30",
        "--seed",
        "1",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    let want = truth(&direct["truth_screens_visited"]);

    let mut args = vec!["explore", "precision"];
    args.extend(sized);
    args.extend(["--archetype", "drawer", "--judge", "xml", "--json"]);
    let p = sage(&args);
    assert_eq!(truth(&p["runs"][0]["truth_screens_visited"]), want);

    let mut args = vec!["explore", "faults"];
    args.extend(sized);
    args.extend(["--archetype", "drawer", "--json"]);
    let f = sage(&args);
    let none = f["rows"]
        .as_array()
        .and_then(|rows| rows.iter().find(|r| r["faults"] == "none"))
        .expect("a fault-free row");
    assert_eq!(truth(&none["mean_truth_screens_visited"]), want);

    // Another archetype is another app: the default `tabs` run differs here.
    let mut args = vec!["explore", "precision"];
    args.extend(sized);
    args.extend(["--judge", "xml", "--json"]);
    let tabs = sage(&args);
    assert_ne!(truth(&tabs["runs"][0]["truth_screens_visited"]), want);
    assert!(Path::new(&out).join("graph.json").is_file());
}
