//! `sage graph dedup [--tau T] [--json] PATH...` end to end, in the exact output form the
//! issue fixes: recaptures of one screen group together, another screen stays apart,
//! broken and oversized dumps are reported with their path and go on, folders are
//! searched recursively for `*.xml` / `*.uix` only, and a run where nothing parses fails.

use std::fmt::Write as _;
use std::path::Path;
use std::process::{Command, Output};

fn dedup(args: &[&str], paths: &[&Path]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sage"))
        .args(["graph", "dedup"])
        .args(args)
        .args(paths)
        .output()
        .expect("run sage graph dedup")
}

/// A settings-like screen: a list of `rows` rows under a toolbar; `title` is content and
/// never part of a control path.
fn screen(rows: usize, title: &str) -> String {
    let mut xml = String::from(
        r#"<?xml version='1.0' encoding='UTF-8' standalone='yes' ?><hierarchy rotation="0"><node index="0" text="" resource-id="" class="android.widget.FrameLayout" package="com.example" content-desc="" bounds="[0,0][1080,2400]">"#,
    );
    let _ = write!(
        xml,
        r#"<node index="0" text="{title}" resource-id="com.example:id/toolbar" class="android.widget.TextView" package="com.example" content-desc="" bounds="[0,0][1080,200]"/>"#
    );
    for i in 0..rows {
        let _ = write!(
            xml,
            r#"<node index="{i}" text="row {i}" resource-id="com.example:id/row_{i}" class="android.widget.TextView" package="com.example" content-desc="" bounds="[0,{}][1080,{}]"/>"#,
            200 + 100 * i,
            300 + 100 * i
        );
    }
    xml.push_str("</node></hierarchy>");
    xml
}

#[test]
fn dedup_json_groups_recaptures_reports_bad_files_and_searches_folders() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    std::fs::create_dir_all(dir.join("nested/deeper")).unwrap();
    // Two captures of one screen (other text), one different screen (other ids) in a
    // nested folder as .uix, a file that is not a dump by its name.
    std::fs::write(dir.join("a.xml"), screen(8, "Settings")).unwrap();
    std::fs::write(dir.join("nested/b.xml"), screen(8, "Réglages 设置")).unwrap();
    std::fs::write(dir.join("nested/deeper/c.uix"), screen(2, "Other")).unwrap();
    std::fs::write(dir.join("notes.txt"), screen(8, "ignored")).unwrap();
    // Broken: empty, a failed dump, and one over the 64 MiB size limit (sparse).
    std::fs::write(dir.join("empty.xml"), "").unwrap();
    std::fs::write(dir.join("idle.xml"), "ERROR: could not get idle state.\n").unwrap();
    let big = std::fs::File::create(dir.join("big.xml")).unwrap();
    big.set_len(64 * 1024 * 1024 + 1).unwrap();
    drop(big);

    let o = dedup(&["--json"], &[dir]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    assert_eq!(v["screens"], 3, "{v}");
    let name = |p: &serde_json::Value| {
        Path::new(p.as_str().unwrap())
            .strip_prefix(dir)
            .unwrap()
            .display()
            .to_string()
    };
    let mut groups: Vec<Vec<String>> = v["groups"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| g.as_array().unwrap().iter().map(name).collect())
        .collect();
    groups.sort();
    assert_eq!(
        groups,
        vec![
            vec!["a.xml".to_string(), "nested/b.xml".to_string()],
            vec!["nested/deeper/c.uix".to_string()],
        ]
    );
    let mut errors: Vec<(String, String)> = v["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| (name(&e["path"]), e["error"].as_str().unwrap().to_string()))
        .collect();
    errors.sort();
    let files: Vec<&str> = errors.iter().map(|(p, _)| p.as_str()).collect();
    assert_eq!(files, ["big.xml", "empty.xml", "idle.xml"]);
    assert!(errors[0].1.contains("more than the limit"), "{errors:?}");
    assert!(errors[1].1.contains("empty"), "{errors:?}");
    assert!(
        errors[2].1.contains("could not get idle state"),
        "{errors:?}"
    );
    for (p, e) in &errors {
        assert!(e.contains(p.as_str()), "the message names the file: {e}");
    }
    assert!(v["seconds"].as_f64().is_some_and(|s| s >= 0.0), "{v}");

    // --tau 1 still merges the two captures (identical control paths); the text form
    // names every file.
    let o = dedup(&["--tau", "1"], &[dir]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.starts_with("6 files: 3 parsed into 2 distinct screens (tau_xml = 1), 3 failed"),
        "{text}"
    );
}

#[test]
fn dedup_fails_when_nothing_parses_and_on_a_missing_path() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("empty.xml"), "").unwrap();
    let o = dedup(&["--json"], &[tmp.path()]);
    assert!(!o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (v["screens"].as_u64(), v["errors"].as_array().map(Vec::len)),
        (Some(0), Some(1))
    );
    let o = dedup(&[], &[&tmp.path().join("absent")]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no such file or folder"));
}
