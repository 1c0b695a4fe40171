//! `sage perturb --rephraser vlm` end to end against a loopback HTTP server that plays a
//! model: T1 uses the model's wording and the other operators never do, a rerun is served
//! from the cache with the same bytes, answers that break the rephraser's contract fall
//! back to the rules (logged), and the model needs an endpoint. Only 127.0.0.1 is
//! contacted.

use std::path::Path;
use std::process::{Command, Output};

use crate::fake_model::{FakeModel, Play};

/// Runs `sage` with no model variables from the environment; asserts it succeeds.
pub(crate) fn sage(args: &[&str]) -> Output {
    let o = Command::new(env!("CARGO_BIN_EXE_sage"))
        .args(args)
        .env_remove("SAGE_VLM_URL")
        .env_remove("SAGE_VLM_MODEL")
        .env_remove("SAGE_VLM_API_KEY")
        .output()
        .expect("run sage");
    assert!(
        o.status.success(),
        "sage {args:?} failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

pub(crate) fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// Priors of a small simulated exploration, and their graph.
pub(crate) fn priors(dir: &Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let run = dir.join("run");
    sage(&[
        "explore",
        "--app",
        "sim:gen:1",
        "--steps",
        "150",
        "--seed",
        "1",
        "--out",
        p(&run),
    ]);
    let graph = run.join("graph.json");
    let priors = dir.join("priors.jsonl");
    sage(&["priors", "build", p(&graph), "--out", p(&priors)]);
    (priors, graph)
}

fn perturb(priors: &Path, graph: &Path, url: &str, out: &Path) -> serde_json::Value {
    let o = sage(&[
        "perturb",
        p(priors),
        "--graph",
        p(graph),
        "--seed",
        "3",
        "--all",
        "--rephraser",
        "vlm",
        "--vlm-url",
        url,
        "--vlm-model",
        "test-vl",
        "--vlm-timeout",
        "5",
        "--out",
        p(out),
        "--json",
    ]);
    serde_json::from_slice(&o.stdout).expect("--json prints one JSON object")
}

fn records(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// Asserts that the model object `seam` of a `--json` summary shows no answer used and
/// every question refused, asked once more and fallen back (one corrective retry each;
/// repeated questions come from the cache); returns the number of fallbacks.
pub(crate) fn all_fell_back(summary: &serde_json::Value, seam: &str) -> u64 {
    let m = &summary[seam];
    let fallbacks = m["fallbacks"].as_u64().unwrap();
    assert!(fallbacks > 0, "{summary}");
    assert_eq!(m["answers"], 0, "{summary}");
    assert_eq!(m["requests"].as_u64(), Some(2 * fallbacks), "{summary}");
    fallbacks
}

#[test]
fn perturb_rephrases_t1_with_the_model_and_caches() {
    let tmp = tempfile::tempdir().unwrap();
    let (priors, graph) = priors(tmp.path());
    let model = FakeModel::start(vec![Play::Answer(r#"{"text": "please show it"}"#.into())]);
    let out = tmp.path().join("out/perturbed.jsonl");
    let summary = perturb(&priors, &graph, &model.url, &out);
    let asked = model.hits();
    let r = &summary["rephraser"];
    assert!(asked > 0, "T1 asked the model: {summary}");
    // Questions asked twice in the run (the same text and variant) come from the cache.
    let requests = r["requests"].as_u64().unwrap();
    let cached = r["cache_hits"].as_u64().unwrap();
    assert_eq!(requests, asked as u64 + cached, "{summary}");
    assert_eq!(r["answers"].as_u64(), Some(requests), "{summary}");
    assert_eq!(r["fallbacks"], 0, "{summary}");
    let recs = records(&out);
    let worded = |x: &serde_json::Value| x.to_string().contains("please show it");
    let t1: Vec<&serde_json::Value> = recs.iter().filter(|x| x["k"] == 1).collect();
    assert!(!t1.is_empty());
    assert!(
        t1.iter().all(|x| worded(x)),
        "every T1 record uses the model's words"
    );
    // Only T1 rephrases: no other record carries the model's words.
    assert!(recs.iter().filter(|x| x["k"] != 1).all(|x| !worded(x)));
    // A rerun is served from the cache: the same bytes, no request.
    let out2 = tmp.path().join("out/perturbed2.jsonl");
    let again = perturb(&priors, &graph, &model.url, &out2);
    assert_eq!(model.hits(), asked, "the rerun made no request");
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&out2).unwrap());
    assert_eq!(again["rephraser"]["cache_hits"].as_u64(), Some(requests));
}

#[test]
fn perturb_falls_back_to_the_rules_when_the_model_breaks_the_contract() {
    let tmp = tempfile::tempdir().unwrap();
    let (priors, graph) = priors(tmp.path());
    // Far longer than any text may grow: every answer is refused, retried once, then the
    // rules answer.
    let long = "word ".repeat(200);
    let model = FakeModel::start(vec![Play::Answer(format!(r#"{{"text": "{long}"}}"#))]);
    let out = tmp.path().join("out/perturbed.jsonl");
    let summary = perturb(&priors, &graph, &model.url, &out);
    let fallbacks = all_fell_back(&summary, "rephraser");
    let cached = summary["rephraser"]["cache_hits"].as_u64().unwrap();
    assert_eq!(model.hits() as u64 + cached, 2 * fallbacks, "{summary}");
    let recs = records(&out);
    assert!(recs.iter().all(|x| !x.to_string().contains("word word")));
    let log = std::fs::read_to_string(tmp.path().join("out/vlm_log.jsonl")).unwrap();
    assert_eq!(log.lines().count() as u64, fallbacks, "{log}");
    assert!(
        log.lines().all(|l| l.contains("\"outcome\":\"fallback\"")),
        "{log}"
    );
}

#[test]
fn perturb_with_the_model_needs_an_endpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let (priors, graph) = priors(tmp.path());
    let o = Command::new(env!("CARGO_BIN_EXE_sage"))
        .args([
            "perturb",
            p(&priors),
            "--graph",
            p(&graph),
            "--seed",
            "1",
            "--rephraser",
            "vlm",
        ])
        .args(["--out", p(&tmp.path().join("x.jsonl"))])
        .env_remove("SAGE_VLM_URL")
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--vlm-url"));
}
