//! `sage priors build --describer vlm` and `sage dataset build --teacher vlm` end to end
//! against a loopback HTTP server that plays a model: the model's words land where the
//! seam puts them and nowhere else, a rerun is served from the cache with the same bytes,
//! answers that break the seam's contract fall back to the deterministic default (the
//! output is then that of the default), and the model needs an endpoint. Only 127.0.0.1
//! is contacted.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::fake_model::{FakeModel, Play};
use crate::perturb_vlm::{all_fell_back, p, priors, sage};

fn json_of(out: &std::process::Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout).expect("--json prints one JSON object")
}

/// The flags of the fake model at `url` (no HTTP retries: a model that is down fails
/// each question at once).
fn model_at(url: &str) -> [&str; 6] {
    [
        "--vlm-url",
        url,
        "--vlm-model",
        "test-vl",
        "--vlm-retries",
        "0",
    ]
}

/// `sage ARGS EXTRA...` (with `--json` among them): the JSON it prints.
fn sage_json(args: &[&str], extra: &[&str]) -> serde_json::Value {
    json_of(&sage(&[args, extra].concat()))
}

fn goals(priors: &Path) -> Vec<String> {
    std::fs::read_to_string(priors)
        .unwrap()
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            v["goal"].as_str().unwrap().to_string()
        })
        .collect()
}

fn build_priors(graph: &Path, url: &str, out: &Path) -> serde_json::Value {
    json_of(&sage(&[
        "priors",
        "build",
        p(graph),
        "--out",
        p(out),
        "--describer",
        "vlm",
        "--vlm-url",
        url,
        "--vlm-model",
        "test-vl",
        "--vlm-timeout",
        "5",
        "--json",
    ]))
}

#[test]
fn describer_writes_goals_with_the_model_and_caches() {
    let tmp = tempfile::tempdir().unwrap();
    let (xml_priors, graph) = priors(tmp.path());
    let model = FakeModel::start(vec![Play::Answer(
        r#"{"goal": "Reach the screen the model named"}"#.into(),
    )]);
    let out = tmp.path().join("vlm/priors.jsonl");
    let summary = build_priors(&graph, &model.url, &out);
    let d = &summary["describer"];
    let n = summary["priors"].as_u64().unwrap();
    assert!(n > 0, "{summary}");
    // One question per path (each is asked once, then cached within the run).
    assert!(model.hits() > 0);
    assert_eq!(
        d["requests"].as_u64(),
        Some(model.hits() as u64 + d["cache_hits"].as_u64().unwrap()),
        "{summary}"
    );
    assert_eq!(d["fallbacks"], 0, "{summary}");
    assert!(
        goals(&out)
            .iter()
            .all(|g| g == "Reach the screen the model named"),
        "every goal is the model's"
    );
    // The steps are the dump's words, as with the xml describer: only the goals differ.
    let strip = |path: &Path| -> Vec<serde_json::Value> {
        std::fs::read_to_string(path)
            .unwrap()
            .lines()
            .map(|l| {
                let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                v.as_object_mut().unwrap().remove("goal");
                v.as_object_mut().unwrap().remove("text");
                v
            })
            .collect()
    };
    assert_eq!(strip(&out), strip(&xml_priors));
    // A rerun is served from the cache: the same bytes, no request.
    let asked = model.hits();
    let out2 = tmp.path().join("vlm/priors2.jsonl");
    build_priors(&graph, &model.url, &out2);
    assert_eq!(model.hits(), asked, "the rerun made no request");
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&out2).unwrap());
}

#[test]
fn describer_falls_back_to_the_dump_when_the_model_breaks_the_contract() {
    let tmp = tempfile::tempdir().unwrap();
    let (xml_priors, graph) = priors(tmp.path());
    // Longer than a goal may be: refused, retried once, then the xml describer answers.
    let long = "very ".repeat(60);
    let model = FakeModel::start(vec![Play::Answer(format!(r#"{{"goal": "{long}"}}"#))]);
    let out = tmp.path().join("vlm/priors.jsonl");
    let summary = build_priors(&graph, &model.url, &out);
    let fallbacks = all_fell_back(&summary, "describer");
    // Every goal fell back, so the file is that of the xml describer, byte for byte.
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(&xml_priors).unwrap()
    );
    let log = std::fs::read_to_string(tmp.path().join("vlm/vlm_log.jsonl")).unwrap();
    assert_eq!(log.lines().count() as u64, fallbacks, "{log}");
    assert!(
        log.lines().all(|l| l.contains("\"seam\":\"describer\"")),
        "{log}"
    );
}

/// Perturbed priors of a small simulated exploration, and their graph.
fn perturbed(dir: &Path) -> (PathBuf, PathBuf) {
    let (priors, graph) = priors(dir);
    let out = dir.join("perturbed.jsonl");
    sage(&[
        "perturb",
        p(&priors),
        "--graph",
        p(&graph),
        "--seed",
        "2",
        "--out",
        p(&out),
    ]);
    (out, graph)
}

/// `sage dataset build` of `perturbed`, with the model teacher at `model` when given
/// (and the `extra` flags).
fn dataset(
    perturbed: &Path,
    graph: &Path,
    out: &Path,
    model: Option<&str>,
    extra: &[&str],
) -> serde_json::Value {
    let mut args = vec![
        "dataset",
        "build",
        "--perturbed",
        p(perturbed),
        "--graph",
        p(graph),
        "--out",
        p(out),
        "--seed",
        "4",
        "--json",
    ];
    if let Some(url) = model {
        args.extend_from_slice(&[
            "--teacher",
            "vlm",
            "--vlm-url",
            url,
            "--vlm-model",
            "test-vl",
        ]);
    }
    sage_json(&args, extra)
}

/// The assistant turns of a ShareGPT training file.
fn answers(train: &Path) -> Vec<String> {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(train).unwrap()).unwrap();
    v.as_array()
        .unwrap()
        .iter()
        .flat_map(|s| s["messages"].as_array().unwrap().clone())
        .filter(|m| m["role"] == "assistant")
        .map(|m| m["content"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn teacher_writes_thoughts_with_the_model_and_falls_back_to_the_template() {
    let tmp = tempfile::tempdir().unwrap();
    let (perturbed, graph) = perturbed(tmp.path());
    let template = tmp.path().join("ds-template");
    dataset(&perturbed, &graph, &template, None, &[]);
    let thought = "The Settings entry is on screen and serves the goal.";
    let model = FakeModel::start(vec![Play::Answer(format!(r#"{{"thought": "{thought}"}}"#))]);
    let ds = tmp.path().join("ds-vlm");
    let stats = dataset(&perturbed, &graph, &ds, Some(&model.url), &[]);
    let t = &stats["teacher"];
    assert!(model.hits() > 0, "{stats}");
    assert_eq!(t["fallbacks"], 0, "{stats}");
    let with_model = answers(&ds.join("train.json"));
    assert!(!with_model.is_empty());
    // Full-CoT: every training answer has the model's thought and still the operator's
    // decision line.
    assert!(
        with_model
            .iter()
            .all(|a| a.contains(thought) && a.contains("Decision:")),
        "{:?}",
        with_model.first()
    );
    // The teacher writes only thoughts: the samples and splits are the template run's.
    for f in ["test_samples.jsonl", "dataset_info.json", "stats.json"] {
        assert_eq!(
            std::fs::read(ds.join(f)).unwrap(),
            std::fs::read(template.join(f)).unwrap(),
            "{f}"
        );
    }
    // A rerun is served from the cache: the same bytes, no request.
    let asked = model.hits();
    let again = tmp.path().join("ds-vlm2");
    let cache = ds.join(".sage-cache/vlm");
    dataset(
        &perturbed,
        &graph,
        &again,
        Some(&model.url),
        &["--vlm-cache", p(&cache)],
    );
    assert_eq!(model.hits(), asked, "the rerun made no request");
    assert_eq!(
        std::fs::read(ds.join("train.json")).unwrap(),
        std::fs::read(again.join("train.json")).unwrap()
    );
    // A model that states the verdict breaks the teacher's contract: retried once, then
    // the template writes the thought, so the file is the template's.
    let verdict = FakeModel::start(vec![Play::Answer(
        r#"{"thought": "The prior fits, so FOLLOW it."}"#.into(),
    )]);
    let fb = tmp.path().join("ds-fallback");
    let stats = dataset(&perturbed, &graph, &fb, Some(&verdict.url), &[]);
    let t = &stats["teacher"];
    assert!(t["fallbacks"].as_u64().unwrap() > 0, "{stats}");
    assert_eq!(t["answers"], 0, "{stats}");
    assert_eq!(
        std::fs::read(fb.join("train.json")).unwrap(),
        std::fs::read(template.join("train.json")).unwrap()
    );
}

#[test]
fn describer_and_teacher_with_the_model_need_an_endpoint() {
    let tmp = tempfile::tempdir().unwrap();
    for args in [
        vec![
            "priors",
            "build",
            "g.json",
            "--out",
            "x.jsonl",
            "--describer",
            "vlm",
        ],
        vec![
            "dataset",
            "build",
            "--perturbed",
            "x.jsonl",
            "--graph",
            "g.json",
            "--out",
            "ds",
            "--teacher",
            "vlm",
        ],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_sage"))
            .args(&args)
            .current_dir(tmp.path())
            .env_remove("SAGE_VLM_URL")
            .output()
            .unwrap();
        assert!(!o.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("--vlm-url"), "{args:?}: {err}");
    }
}

fn explore(out: &Path, model: &[&str]) -> serde_json::Value {
    let args = [
        "explore",
        "--app",
        "sim:gen:1",
        "--steps",
        "150",
        "--seed",
        "1",
        "--out",
        p(out),
        "--json",
    ];
    sage_json(&args, model)
}

#[test]
fn annotator_with_the_model_steers_the_budgets_and_falls_back_to_the_heuristic() {
    let tmp = tempfile::tempdir().unwrap();
    let graph = |dir: &str| std::fs::read(tmp.path().join(dir).join("graph.json")).unwrap();
    explore(&tmp.path().join("heuristic"), &[]);
    // A model that is down: every screen keeps the heuristic regions, so the run is the
    // heuristic run, byte for byte.
    let down = FakeModel::start(vec![Play::Status(500, "{}")]);
    let flags = |url: &str| -> Vec<String> {
        ["--annotator", "vlm"]
            .iter()
            .chain(&model_at(url))
            .map(|x| (*x).to_string())
            .collect()
    };
    let f = flags(&down.url);
    let f: Vec<&str> = f.iter().map(String::as_str).collect();
    let s = explore(&tmp.path().join("down"), &f);
    assert!(down.hits() > 0, "the model was never asked: {s}");
    assert_eq!(s["model"]["answers"], 0, "{s}");
    assert!(s["model"]["fallbacks"].as_u64().unwrap() > 0, "{s}");
    assert!(
        graph("down") == graph("heuristic"),
        "the fallback is not the heuristic"
    );
    // A model that calls the first element of every screen a distraction (budget 0): the
    // SAGE policy never taps those, so the run differs.
    let ads = FakeModel::start(vec![Play::Answer(
        r#"{"regions": [{"name": "distraction", "elements": [0]}]}"#.into(),
    )]);
    let f = flags(&ads.url);
    let f: Vec<&str> = f.iter().map(String::as_str).collect();
    let s = explore(&tmp.path().join("ads"), &f);
    assert!(ads.hits() > 0);
    assert_eq!(s["model"]["fallbacks"], 0, "{s}");
    assert!(
        graph("ads") != graph("heuristic"),
        "the model's regions changed nothing"
    );
    // The choice is recorded: a resume keeps the model's annotator (and needs the model).
    let o = Command::new(env!("CARGO_BIN_EXE_sage"))
        .args([
            "explore",
            "--resume",
            p(&tmp.path().join("ads")),
            "--steps",
            "200",
        ])
        .env_remove("SAGE_VLM_URL")
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--vlm-url"), "{err}");
}

/// `sage eval online` on version 2 of generated app 1 with priors from an exploration of
/// version 1, agent `agent` (and `extra` flags); the `--json` report.
fn online(dir: &Path, agent: &str, extra: &[&str]) -> serde_json::Value {
    let run = dir.join("v1");
    let v2 = dir.join("v2.json");
    if !v2.exists() {
        sage(&[
            "explore",
            "--app",
            "sim:gen:1",
            "--steps",
            "300",
            "--seed",
            "1",
            "--out",
            p(&run),
        ]);
        sage(&["sim", "drift", "sim:gen:1", "--seed", "1", "--out", p(&v2)]);
    }
    let graph = run.join("graph.json");
    let args = [
        "eval",
        "online",
        "--app",
        p(&v2),
        "--graph",
        p(&graph),
        "--agent",
        agent,
        "--tasks",
        "4",
        "--max-steps",
        "5",
        "--bootstrap",
        "0",
        "--seed",
        "2",
        "--json",
    ];
    sage_json(&args, extra)
}

#[test]
fn online_evaluation_of_the_model_agent_sees_screenshots_and_falls_back_to_no_prior() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("online-vlm");
    let stop = "Action: stop, the task is done.\n<tool_call>\n{\"name\": \"mobile_use\", \"arguments\": {\"action\": \"terminate\", \"status\": \"success\"}}\n</tool_call>";
    let model = FakeModel::start(vec![Play::Answer(stop.into())]);
    let r = online(
        tmp.path(),
        "vlm",
        &[&model_at(&model.url)[..], &["--out", p(&out)]].concat(),
    );
    assert_eq!(r["agent"], "vlm:test-vl", "{}", r["agent"]);
    assert_eq!(r["model"]["fallbacks"], 0, "{}", r["model"]);
    let episodes = r["episodes"].as_array().unwrap();
    assert!(!episodes.is_empty());
    // The model stops at once in every episode, as it answered.
    assert!(
        episodes
            .iter()
            .all(|e| e["steps"] == 1 && e["terminated"] == true),
        "{episodes:?}"
    );
    // Every request carried the simulator's screenshot.
    let bodies = model.bodies.lock().unwrap().clone();
    assert!(!bodies.is_empty());
    assert!(
        bodies
            .iter()
            .all(|b| b.to_string().contains("data:image/png;base64,")),
        "a request without a screenshot"
    );
    assert!(out.join("online.json").is_file() && out.join("online.md").is_file());
    // A model that is down: every step falls back to the no-prior agent, so the
    // episodes are exactly those of `--agent no-prior`.
    let down = FakeModel::start(vec![Play::Status(500, "{}")]);
    let out2 = tmp.path().join("online-down");
    let fell = online(
        tmp.path(),
        "vlm",
        &[&model_at(&down.url)[..], &["--out", p(&out2)]].concat(),
    );
    let reference = online(tmp.path(), "no-prior", &[]);
    assert!(down.hits() > 0);
    assert_eq!(fell["model"]["answers"], 0);
    assert_eq!(fell["episodes"], reference["episodes"]);
    // The model agent needs a folder for its cache and log.
    let o = Command::new(env!("CARGO_BIN_EXE_sage"))
        .args([
            "eval", "online", "--app", "a.json", "--graph", "g.json", "--agent", "vlm",
        ])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--out"));
}

#[test]
fn online_suite_runs_the_model_agent_beside_the_reference_agents() {
    let tmp = tempfile::tempdir().unwrap();
    let down = FakeModel::start(vec![Play::Status(500, "{}")]);
    let out = tmp.path().join("suite");
    let r = sage_json(
        &[
            "eval",
            "online-suite",
            "--apps",
            "1",
            "--steps",
            "150",
            "--tasks",
            "3",
            "--max-steps",
            "4",
            "--bootstrap",
            "0",
            "--agents",
            "no-prior,vlm",
            "--out",
            p(&out),
            "--json",
        ],
        &model_at(&down.url),
    );
    let pooled = r["pooled"].as_array().unwrap();
    assert_eq!(pooled.len(), 2, "{r}");
    assert_eq!(pooled[0]["agent"], "no-prior");
    assert_eq!(pooled[1]["agent"], "vlm:test-vl");
    // Every step fell back to no-prior, so the model agent scores exactly as no-prior.
    assert!(down.hits() > 0);
    assert_eq!(r["model"]["answers"], 0, "{}", r["model"]);
    assert!(pooled[0]["success"]["none"].is_f64(), "{}", pooled[0]);
    assert_eq!(pooled[0]["success"], pooled[1]["success"]);
    assert_eq!(pooled[0]["gain"], pooled[1]["gain"]);
    assert!(out.join("vlm_log.jsonl").is_file());
    let o = Command::new(env!("CARGO_BIN_EXE_sage"))
        .args(["eval", "online-suite", "--apps", "1", "--agents", "vlm"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--out"));
}
