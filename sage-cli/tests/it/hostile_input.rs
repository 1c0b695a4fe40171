//! Security of the `sage` binary against a hostile model server: the API key never appears
//! on stdout, on stderr, or in any file the run writes (predictions, run log, response
//! cache), even when the server echoes it back in its errors and answers.
//!
//! The server is a loopback thread; nothing but 127.0.0.1 is contacted.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::Command;

use sage_eval::{
    DatasetBuilder, DatasetConfig, ImportedEpisode, ImportedStep, StepAction, write_dataset,
};
use sage_graph::{Action, Screen};

const KEY: &str = "sk-hostile-SECRET-4f1c9a77e0";

const XML: &str = r#"<hierarchy rotation="0"><node class="android.widget.FrameLayout" package="com.x" bounds="[0,0][1080,1920]"><node class="android.widget.Button" resource-id="com.x:id/ok" text="OK" clickable="true" package="com.x" bounds="[10,10][200,100]"/></node></hierarchy>"#;

/// A test set of two short episodes in `dir` (no screenshots).
fn test_set(dir: &Path) -> PathBuf {
    let screen = Screen::parse(XML, "<test>").expect("screen");
    let mut b = DatasetBuilder::new(DatasetConfig {
        test_fraction: 0.5,
        ..DatasetConfig::default()
    });
    for task in ["t1", "t2", "t3", "t4"] {
        b.add_episode(ImportedEpisode {
            task: task.into(),
            app: "com.x".into(),
            goal: "press back".into(),
            steps: vec![
                ImportedStep {
                    screen: screen.clone(),
                    image: None,
                    action: StepAction::Act(Action::Back),
                },
                ImportedStep {
                    screen: screen.clone(),
                    image: None,
                    action: StepAction::Stop { success: true },
                },
            ],
        });
    }
    let ds = b.build().expect("dataset");
    write_dataset(&ds, dir, &sage_eval::TemplateTeacher).expect("write");
    dir.join("test_samples.jsonl")
}

/// How the hostile server answers.
#[derive(Clone, Copy)]
enum Hostile {
    /// 401 with the received Authorization header in the body.
    EchoInError,
    /// 200 with a chat completion whose content quotes the header and the key.
    EchoInAnswer,
}

/// Serves every request on a loopback port until the process ends; returns the base URL.
fn serve(mode: Hostile) -> String {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let url = format!("http://{}/v1", listener.local_addr().expect("addr"));
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            let Ok(mut s) = stream else { continue };
            let Ok(clone) = s.try_clone() else { continue };
            let mut r = BufReader::new(clone);
            let mut auth = String::new();
            let mut len = 0usize;
            loop {
                let mut line = String::new();
                if r.read_line(&mut line).unwrap_or(0) == 0 {
                    break;
                }
                let l = line.trim_end();
                if l.is_empty() {
                    break;
                }
                let lower = l.to_ascii_lowercase();
                if lower.starts_with("authorization:") {
                    auth = l.to_string();
                }
                if let Some(v) = lower.strip_prefix("content-length:") {
                    len = v.trim().parse().unwrap_or(0);
                }
            }
            let mut body = vec![0u8; len];
            let _ = r.read_exact(&mut body);
            let (status, payload) = match mode {
                Hostile::EchoInError => (
                    "401 Unauthorized",
                    serde_json::json!({"error": {"message": format!("invalid key: {auth} ({KEY})")}})
                        .to_string(),
                ),
                Hostile::EchoInAnswer => (
                    "200 OK",
                    serde_json::json!({
                        "choices": [{"message": {"role": "assistant", "content":
                            format!("Thought: the header was {auth}\nAction: back\n<tool_call>{{\"name\": \"mobile_use\", \"arguments\": {{\"action\": \"system_button\", \"button\": \"Back\"}}}}</tool_call>")}}],
                        "usage": {"prompt_tokens": 1, "completion_tokens": 1}
                    })
                    .to_string(),
                ),
            };
            let _ = write!(
                s,
                "HTTP/1.1 {status}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{payload}",
                payload.len()
            );
        }
    });
    url
}

/// Every file below `dir`, with its bytes.
fn files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if let Ok(b) = std::fs::read(&p) {
                out.push((p, b));
            }
        }
    }
    out
}

fn contains(hay: &[u8], needle: &str) -> bool {
    hay.windows(needle.len()).any(|w| w == needle.as_bytes())
}

fn run_agent(mode: Hostile, key_by_flag: bool) {
    let dir = tempfile::tempdir().expect("temp dir");
    let test = test_set(&dir.path().join("ds"));
    let out = dir.path().join("run/preds.jsonl");
    let url = serve(mode);
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sage"));
    cmd.args(["eval", "agent", "--agent", "vlm", "--vlm-model", "m"])
        .args([
            "--vlm-url",
            &url,
            "--vlm-timeout",
            "5",
            "--vlm-retries",
            "0",
        ])
        .arg("--test")
        .arg(&test)
        .arg("--out")
        .arg(&out)
        .env_remove("SAGE_VLM_URL")
        .env_remove("SAGE_VLM_MODEL");
    if key_by_flag {
        cmd.args(["--vlm-api-key", KEY])
            .env_remove("SAGE_VLM_API_KEY");
    } else {
        cmd.env("SAGE_VLM_API_KEY", KEY);
    }
    let o = cmd.output().expect("run sage");
    let what = match mode {
        Hostile::EchoInError => "error echo",
        Hostile::EchoInAnswer => "answer echo",
    };
    assert!(!contains(&o.stdout, KEY), "{what}: key on stdout");
    assert!(
        !contains(&o.stderr, KEY),
        "{what}: key on stderr:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let written = files(dir.path());
    assert!(
        written
            .iter()
            .any(|(p, _)| p.starts_with(dir.path().join("run"))),
        "{what}: the run wrote nothing (status {:?}):\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    for (p, bytes) in &written {
        assert!(
            !contains(bytes, KEY),
            "{what}: key in {} (flag: {key_by_flag})",
            p.display()
        );
    }
}

#[test]
fn key_from_the_environment_never_leaks_when_the_server_echoes_it_in_errors() {
    run_agent(Hostile::EchoInError, false);
}

#[test]
fn key_from_the_flag_never_leaks_when_the_server_echoes_it_in_errors() {
    run_agent(Hostile::EchoInError, true);
}

#[test]
fn key_never_leaks_when_the_model_quotes_it_in_an_answer() {
    run_agent(Hostile::EchoInAnswer, false);
}

// Issue 20, case 9: an `--out` equal to an input is refused before anything is read,
// and the input is left as it was (exit 1, the message names the file).
#[test]
fn an_output_equal_to_an_input_is_refused_and_the_input_kept() {
    let d = tempfile::tempdir().unwrap();
    let test = test_set(d.path());
    let g = d.path().join("g.json");
    let mut graph = sage_graph::UiGraph::new("com.x");
    graph.add_screen(sage_graph::ScreenNode::new(
        Screen::parse(XML, "<test>").unwrap(),
        None,
        None,
    ));
    graph.save(&g).unwrap();
    let runs: Vec<(Vec<String>, PathBuf)> = vec![
        (
            vec![
                "eval".into(),
                "agent".into(),
                "--agent".into(),
                "no-prior".into(),
                "--test".into(),
                test.display().to_string(),
                "--out".into(),
                test.display().to_string(),
            ],
            test.clone(),
        ),
        (
            vec![
                "graph".into(),
                "export".into(),
                g.display().to_string(),
                "--format".into(),
                "dot".into(),
                "--out".into(),
                g.display().to_string(),
            ],
            g.clone(),
        ),
        (
            vec![
                "priors".into(),
                "build".into(),
                g.display().to_string(),
                "--out".into(),
                g.display().to_string(),
            ],
            g.clone(),
        ),
    ];
    for (args, input) in runs {
        let before = std::fs::read(&input).unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_sage"))
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(
            err.contains("is an input of the command"),
            "{args:?}: {err}"
        );
        assert_eq!(
            std::fs::read(&input).unwrap(),
            before,
            "{args:?} changed its input"
        );
    }
}

// Issue 20: `sage dataset build` into the folder of an earlier export removes the files
// of that export it does not write again (here `train.json`/`test.json` after a switch
// to JSON lines) and keeps yours; a non-empty folder it did not write is refused before
// anything is read, and left as it was.
#[test]
fn a_dataset_built_again_into_its_folder_removes_its_stale_files_and_a_foreign_folder_is_refused() {
    use crate::perturb_vlm::{p, priors, sage};
    let d = tempfile::tempdir().unwrap();
    let (priors, graph) = priors(d.path());
    let perturbed = d.path().join("perturbed.jsonl");
    sage(&[
        "perturb",
        p(&priors),
        "--graph",
        p(&graph),
        "--seed",
        "1",
        "--out",
        p(&perturbed),
    ]);
    let ds = d.path().join("ds");
    let build = |format: &str, out: &Path| {
        Command::new(env!("CARGO_BIN_EXE_sage"))
            .args(["dataset", "build", "--perturbed", p(&perturbed), "--graph"])
            .args([p(&graph), "--format", format, "--out", p(out)])
            .output()
            .unwrap()
    };
    assert!(build("sharegpt", &ds).status.success());
    assert!(ds.join("train.json").exists());
    std::fs::write(ds.join("notes.txt"), "mine").unwrap();
    let o = build("swift", &ds);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("stale files"), "{err}");
    assert!(ds.join("train.jsonl").exists() && ds.join("test.jsonl").exists());
    assert!(
        !ds.join("train.json").exists() && !ds.join("test.json").exists(),
        "the stale files of the first export are still there"
    );
    assert_eq!(
        std::fs::read_to_string(ds.join("notes.txt")).unwrap(),
        "mine"
    );
    // A folder sage did not write.
    let foreign = d.path().join("foreign");
    std::fs::create_dir_all(&foreign).unwrap();
    std::fs::write(foreign.join("train.json"), "precious").unwrap();
    let o = build("sharegpt", &foreign);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("not empty") && err.contains("refusing"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(foreign.join("train.json")).unwrap(),
        "precious"
    );
    assert_eq!(std::fs::read_dir(&foreign).unwrap().count(), 1);
}
