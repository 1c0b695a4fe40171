//! `sage eval agent --agent vlm` end to end against a loopback HTTP server that plays a
//! model: answers are used when they parse, a bad answer falls back to the no-prior
//! agent after one retry (recorded in `vlm_log.jsonl`), and a rerun is served from the
//! cache without the server. Only 127.0.0.1 is contacted.

use std::path::Path;
use std::process::Command;

use crate::fake_model::{FakeModel, Play, walk};

const SAGE: &str = env!("CARGO_BIN_EXE_sage");
const KEY: &str = "sk-cli-SECRET-777";

/// A two-sample test set: one screen with a Settings button.
fn test_set(dir: &Path) -> std::path::PathBuf {
    std::fs::create_dir_all(dir.join("screens")).unwrap();
    std::fs::write(
        dir.join("screens/0.xml"),
        r#"<hierarchy rotation="0"><node class="android.widget.FrameLayout" package="com.x" bounds="[0,0][1080,2400]"><node class="android.widget.Button" resource-id="com.x:id/settings" text="Settings" clickable="true" package="com.x" bounds="[100,200][500,300]"/><node class="android.widget.Button" resource-id="com.x:id/help" text="Help" clickable="true" package="com.x" bounds="[100,400][500,500]"/></node></hierarchy>"#,
    )
    .unwrap();
    let mut lines = String::new();
    for (i, goal) in ["Open Settings", "Open Help"].iter().enumerate() {
        let v = serde_json::json!({
            "format_version": 1,
            "id": format!("t{i}/0/none"),
            "task": format!("t{i}"),
            "step": 0,
            "condition": "none",
            "input": {
                "goal": goal,
                "history": [],
                "screen": {"xml": "screens/0.xml", "width": 1080, "height": 2400, "device_width": 1080, "device_height": 2400},
                "coords": "abs"
            },
            "truth": {"tool": {"action": "click", "coordinate": [300, 250]}, "action_text": "tap \"Settings\""}
        });
        lines.push_str(&v.to_string());
        lines.push('\n');
    }
    let p = dir.join("test_samples.jsonl");
    std::fs::write(&p, lines).unwrap();
    p
}

fn run(url: &str, test: &Path, out: &Path) -> std::process::Output {
    Command::new(SAGE)
        .args([
            "eval",
            "agent",
            "--agent",
            "vlm",
            "--vlm-url",
            url,
            "--vlm-model",
            "fake-vl",
            "--vlm-timeout",
            "5",
        ])
        .arg("--test")
        .arg(test)
        .arg("--out")
        .arg(out)
        .env("SAGE_VLM_API_KEY", KEY)
        .output()
        .unwrap()
}

#[test]
fn eval_agent_vlm_uses_checks_falls_back_and_caches() {
    let tmp = tempfile::tempdir().unwrap();
    let test = test_set(&tmp.path().join("data"));
    let good = "Action: tap \"Settings\"\n<tool_call>\n{\"name\": \"mobile_use\", \"arguments\": {\"action\": \"click\", \"coordinate\": [300, 250]}}\n</tool_call>";
    // Sample 1: a good answer. Sample 2: prose twice -> the no-prior agent answers.
    let model = FakeModel::start(vec![
        Play::Answer(good.into()),
        Play::Answer("I would tap Help.".into()),
        Play::Answer("Tap Help, I said.".into()),
    ]);
    let url = model.url.clone();
    let out = tmp.path().join("run/preds.jsonl");
    let r = run(&url, &test, &out);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(model.hits(), 3, "one request, then one plus a retry");
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(stderr.contains("1 fell back to no-prior"), "{stderr}");
    let preds = std::fs::read_to_string(&out).unwrap();
    let lines: Vec<serde_json::Value> = preds
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[0]["response"], good);
    assert!(
        lines[1]["response"]
            .as_str()
            .unwrap()
            .contains("<tool_call>"),
        "fallback answer: {}",
        lines[1]
    );
    let log = std::fs::read_to_string(tmp.path().join("run/vlm_log.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 1, "{log}");
    assert!(log.contains("\"outcome\":\"fallback\""), "{log}");
    // A rerun is served from the cache: the same predictions, no request.
    let out2 = tmp.path().join("run/preds2.jsonl");
    let r = run(&url, &test, &out2);
    assert!(r.status.success());
    assert_eq!(std::fs::read_to_string(&out2).unwrap(), preds);
    assert_eq!(model.hits(), 3, "the rerun made no request");
    // The key is nowhere on disk or in the output.
    for text in [
        String::from_utf8_lossy(&r.stderr).into_owned(),
        String::from_utf8_lossy(&r.stdout).into_owned(),
        log,
    ] {
        assert!(!text.contains(KEY));
    }
    for e in walk(&tmp.path().join("run")) {
        assert!(
            !std::fs::read_to_string(&e)
                .unwrap_or_default()
                .contains(KEY),
            "{}",
            e.display()
        );
    }
}
