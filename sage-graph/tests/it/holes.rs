//! The holes of issue 20 that concern sage-graph, each kept closed by a test: device
//! files and FIFOs among the inputs, symbolic links out of a DroidBot folder, link loops
//! in a dump folder, a huge screenshot in an HTML export, type errors in `graph.json`,
//! and the DroidBot import and export problems. docs/reliability.md lists them.
#![allow(clippy::many_single_char_names)]

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use sage_graph::safe_io::{self, walk_files};
use sage_graph::{
    Action, GraphError, Screen, ScreenDeduper, ScreenNode, Transition, UiGraph, export_droidbot,
    import_droidbot,
};

const XML: &str = r#"<hierarchy rotation="0"><node class="android.widget.FrameLayout" package="com.example" bounds="[0,0][1080,1920]"><node class="android.widget.Button" resource-id="com.example:id/ok" text="OK" clickable="true" package="com.example" bounds="[10,10][200,100]"/></node></hierarchy>"#;
const XML2: &str = r#"<hierarchy rotation="0"><node class="android.widget.FrameLayout" package="com.example" bounds="[0,0][1080,1920]"><node class="android.widget.ListView" resource-id="com.example:id/list" scrollable="true" package="com.example" bounds="[0,0][1080,1900]"/></node></hierarchy>"#;
const SECRET: &str = "root:x:0:0:TOP-SECRET-LINE:/root:/bin/sh";

fn is_xml(p: &Path) -> bool {
    p.extension().is_some_and(|e| e == "xml")
}

fn mkfifo(p: &Path) -> bool {
    std::process::Command::new("mkfifo")
        .arg(p)
        .status()
        .is_ok_and(|s| s.success())
}

/// A two-screen graph whose screens have screenshots `a.png` and `b.png` in `dir`.
fn graph_with_shots(dir: &Path) -> UiGraph {
    std::fs::write(dir.join("a.png"), b"\x89PNG\r\n\x1a\nnot really").unwrap();
    std::fs::write(dir.join("b.png"), b"\x89PNG\r\n\x1a\nnot really either").unwrap();
    let mut g = UiGraph::new("com.example");
    let a = g.add_screen(ScreenNode::new(
        Screen::parse(XML, "a").unwrap(),
        Some(".Main".into()),
        Some("a.png".into()),
    ));
    let b = g.add_screen(ScreenNode::new(
        Screen::parse(XML2, "b").unwrap(),
        Some(".List".into()),
        Some("b.png".into()),
    ));
    g.root = Some(a);
    g.add_transition(
        a,
        b,
        Transition {
            action: Action::Back,
            region: None,
            seen: 1,
            executed: true,
            verified: true,
        },
    );
    g
}

/// Every file under `dir` (links not followed) and its bytes.
fn all_bytes(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            let m = std::fs::symlink_metadata(&p).unwrap();
            if m.is_dir() {
                stack.push(p);
            } else if m.is_file() {
                out.push((p.clone(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out
}

// Case 1: a dump that is a device file (`ln -s /dev/zero d/a.xml`).
#[test]
fn a_dump_that_links_to_a_device_is_refused_by_name_without_reading() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("ok.xml"), XML).unwrap();
    let dev = d.path().join("a.xml");
    std::os::unix::fs::symlink("/dev/zero", &dev).unwrap();
    let files = walk_files(d.path(), &is_xml).unwrap();
    assert_eq!(files.len(), 2, "{files:?}");
    let t = Instant::now();
    let e = Screen::parse_file(&dev).unwrap_err();
    assert!(t.elapsed() < Duration::from_secs(2));
    let msg = e.to_string();
    assert!(
        msg.contains("a.xml") && msg.contains("character device"),
        "{msg}"
    );
    // Every reader of the crate holds the rule, not only the dump parser.
    let e = UiGraph::load(&dev).unwrap_err().to_string();
    assert!(e.contains("character device"), "{e}");
    let e = safe_io::read_capped(&dev, 1 << 20, "screenshot")
        .unwrap_err()
        .to_string();
    assert!(e.contains("character device"), "{e}");
    assert!(Screen::parse_file(&d.path().join("ok.xml")).is_ok());
}

// Case 2: a FIFO among the dumps (`mkfifo d/f.xml`): refused before it is opened.
#[test]
fn a_fifo_among_the_inputs_is_refused_without_blocking() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("f.xml");
    if !mkfifo(&f) {
        eprintln!("skipped: no mkfifo on this machine");
        return;
    }
    let t = Instant::now();
    let e = Screen::parse_file(&f).unwrap_err().to_string();
    assert!(e.contains("f.xml") && e.contains("FIFO"), "{e}");
    let e = UiGraph::load(&f).unwrap_err().to_string();
    assert!(e.contains("FIFO"), "{e}");
    // A FIFO passed where a folder of DroidBot files is read: reported, never opened.
    let run = d.path().join("run");
    std::fs::create_dir_all(run.join("states")).unwrap();
    assert!(mkfifo(&run.join("states/state_1.json")));
    let mut dedup = ScreenDeduper::xml_only(0.9);
    let (_, report) = import_droidbot(&run, &mut dedup).unwrap();
    assert!(
        report
            .problems
            .iter()
            .any(|(p, m)| p.ends_with("state_1.json") && m.contains("FIFO")),
        "{:?}",
        report.problems
    );
    assert!(
        t.elapsed() < Duration::from_secs(5),
        "took {:?}",
        t.elapsed()
    );
}

// Case 3: a DroidBot screenshot that is a symlink out of the folder.
#[test]
fn a_screenshot_linked_out_of_a_droidbot_folder_is_neither_imported_nor_copied_nor_embedded() {
    let root = tempfile::tempdir().unwrap();
    let secret = root.path().join("outside_secret.txt");
    std::fs::write(&secret, SECRET).unwrap();
    let src = root.path().join("src");
    std::fs::create_dir_all(&src).unwrap();
    let g = graph_with_shots(&src);
    let o = root.path().join("o");
    let r = export_droidbot(&g, &src, &o).unwrap();
    assert_eq!(r.screenshots, 2);
    // Replace one exported screenshot by a link out of the folder.
    let shot = std::fs::read_dir(o.join("states"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|x| x == "png"))
        .unwrap();
    std::fs::remove_file(&shot).unwrap();
    std::os::unix::fs::symlink(&secret, &shot).unwrap();
    let mut dedup = ScreenDeduper::xml_only(0.9);
    let (g2, report) = import_droidbot(&o, &mut dedup).unwrap();
    assert!(
        report
            .problems
            .iter()
            .any(|(p, m)| p == &shot && m.contains("outside the folder")),
        "{:?}",
        report.problems
    );
    // Export again, as DroidBot and as HTML: the secret is nowhere.
    let o2 = root.path().join("o2");
    export_droidbot(&g2, &o, &o2).unwrap();
    for (p, bytes) in all_bytes(&o2) {
        assert!(
            !String::from_utf8_lossy(&bytes).contains("TOP-SECRET"),
            "{} holds the secret",
            p.display()
        );
    }
    let html = g2.to_html(&o);
    assert!(!html.contains("TOP-SECRET"));
    let b64 = base64_of(SECRET.as_bytes());
    assert!(!html.contains(&b64[..20]));
    // A graph.json whose screenshot is a link out of its folder: the same.
    std::fs::remove_file(src.join("a.png")).unwrap();
    std::os::unix::fs::symlink(&secret, src.join("a.png")).unwrap();
    let html = g.to_html(&src);
    assert!(!html.contains(&b64[..20]));
    let o3 = root.path().join("o3");
    let r = export_droidbot(&g, &src, &o3).unwrap();
    assert_eq!(r.screenshots, 1, "{r:?}");
    assert!(
        all_bytes(&o3)
            .iter()
            .all(|(_, b)| !String::from_utf8_lossy(b).contains("TOP-SECRET"))
    );
}

fn base64_of(b: &[u8]) -> String {
    use base64::Engine as _;
    base64::engine::general_purpose::STANDARD.encode(b)
}

// Case 7: symbolic link loops in a dump folder.
#[test]
fn folder_walks_follow_no_link_loop_and_visit_each_file_once() {
    let d = tempfile::tempdir().unwrap();
    let a = d.path().join("l/a");
    std::fs::create_dir_all(&a).unwrap();
    std::fs::write(a.join("ok.xml"), XML).unwrap();
    for s in ["s1", "s2", "s3"] {
        std::os::unix::fs::symlink(".", a.join(s)).unwrap();
    }
    // A link back up, and a second name for the same file.
    std::os::unix::fs::symlink("..", a.join("up")).unwrap();
    std::os::unix::fs::symlink("ok.xml", a.join("again.xml")).unwrap();
    let t = Instant::now();
    let files = walk_files(&d.path().join("l"), &is_xml).unwrap();
    assert!(t.elapsed() < Duration::from_secs(2));
    assert_eq!(files.len(), 1, "{files:?}");
}

// Case 7, held out: a link among the dumps to a folder outside (`/`, or any other)
// is not entered: the walk stays in the folder it was given (it would otherwise read
// every `*.xml` file of the machine).
#[test]
fn folder_walks_never_enter_a_linked_folder_outside_the_root() {
    let d = tempfile::tempdir().unwrap();
    let root = d.path().join("dumps");
    let outside = d.path().join("elsewhere");
    std::fs::create_dir_all(root.join("sub")).unwrap();
    std::fs::create_dir_all(&outside).unwrap();
    std::fs::write(root.join("ok.xml"), XML).unwrap();
    std::fs::write(outside.join("secret.xml"), XML2).unwrap();
    std::os::unix::fs::symlink(&outside, root.join("out")).unwrap();
    std::os::unix::fs::symlink("../../elsewhere", root.join("sub/deeper")).unwrap();
    // A link to a folder inside is still followed.
    std::os::unix::fs::symlink("sub", root.join("inside")).unwrap();
    std::fs::write(root.join("sub/b.xml"), XML2).unwrap();
    let files = walk_files(&root, &is_xml).unwrap();
    assert!(
        files
            .iter()
            .all(|f| !f.to_string_lossy().contains("secret")),
        "{files:?}"
    );
    assert_eq!(files.len(), 2, "{files:?}");
}

// Case 13: a huge screenshot in an HTML export is linked, not embedded.
#[test]
fn a_huge_screenshot_is_linked_from_the_html_not_embedded() {
    let d = tempfile::tempdir().unwrap();
    let g = graph_with_shots(d.path());
    // A sparse file far over the limit costs nothing on disk and must not be read.
    let f = std::fs::OpenOptions::new()
        .write(true)
        .open(d.path().join("a.png"))
        .unwrap();
    f.set_len(1 << 30).unwrap();
    let html = g.to_html(d.path());
    assert!(html.len() < 1 << 20, "{} bytes of HTML", html.len());
    assert!(
        html.contains("file://") && html.contains("a.png"),
        "no link"
    );
    // The small one is still embedded; a limit below it links it too.
    assert!(html.contains("data:image/png;base64,"));
    let html = g.to_html_with(d.path(), 4);
    assert_eq!(html.matches("file://").count(), 2);
}

// Case 14: type errors in graph.json name the line and column.
#[test]
fn type_errors_in_graph_json_name_line_and_column() {
    let d = tempfile::tempdir().unwrap();
    let g = graph_with_shots(d.path());
    let text = g.to_json().unwrap();
    let p = d.path().join("graph.json");
    let cases = [
        (r#""seen": 1"#, r#""seen": 1099511627776"#),
        (r#""from": 0"#, r#""from": -1"#),
        (r#""seen": 1"#, r#""seen": "NaN""#),
    ];
    for (from, to) in cases {
        assert!(text.contains(from), "fixture lacks {from}: {text}");
        std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
        let e = UiGraph::load(&p).unwrap_err().to_string();
        assert!(
            e.contains("graph.json") && e.contains("line ") && e.contains("column "),
            "{to}: {e}"
        );
    }
}

// DroidBot import: an edge to an unknown state is reported, not a phantom screen; a
// garbage utg.js is an error.
#[test]
fn droidbot_edges_to_unknown_states_are_reported_and_garbage_utg_is_an_error() {
    let d = tempfile::tempdir().unwrap();
    let g = graph_with_shots(d.path());
    let o = d.path().join("o");
    export_droidbot(&g, d.path(), &o).unwrap();
    let utg = std::fs::read_to_string(o.join("utg.js")).unwrap();
    let v: serde_json::Value =
        serde_json::from_str(utg.trim_start_matches("var utg =").trim()).unwrap();
    let mut v2 = v.clone();
    v2["edges"][0]["to"] = serde_json::json!("no-such-state");
    std::fs::write(o.join("utg.js"), format!("var utg = {v2}")).unwrap();
    let mut dedup = ScreenDeduper::xml_only(0.9);
    let (g2, report) = import_droidbot(&o, &mut dedup).unwrap();
    assert_eq!(g2.screen_count(), 2, "a phantom screen was made");
    assert!(
        report
            .problems
            .iter()
            .any(|(_, m)| m.contains("no-such-state")),
        "{:?}",
        report.problems
    );
    std::fs::write(o.join("utg.js"), "var utg = {{{ garbage").unwrap();
    let mut dedup = ScreenDeduper::xml_only(0.9);
    let e = import_droidbot(&o, &mut dedup).unwrap_err().to_string();
    assert!(e.contains("utg.js") && e.contains("line 1"), "{e}");
}

// DroidBot export into a non-empty folder: stale files of an earlier export are removed
// (a later import does not read them); a folder holding anything else is refused.
#[test]
fn droidbot_export_cleans_its_own_stale_files_and_refuses_foreign_folders() {
    let d = tempfile::tempdir().unwrap();
    let g = graph_with_shots(d.path());
    let o = d.path().join("o");
    export_droidbot(&g, d.path(), &o).unwrap();
    let stale = o.join("states/state_000099.json");
    std::fs::copy(o.join("states/state_000000.json"), &stale).unwrap();
    let mut small = UiGraph::new("com.example");
    small.add_screen(ScreenNode::new(
        Screen::parse(XML, "a").unwrap(),
        None,
        None,
    ));
    export_droidbot(&small, d.path(), &o).unwrap();
    assert!(!stale.exists());
    let mut dedup = ScreenDeduper::xml_only(0.9);
    let (g2, report) = import_droidbot(&o, &mut dedup).unwrap();
    assert_eq!((g2.screen_count(), report.states), (1, 1));
    std::fs::create_dir_all(o.join("events")).unwrap();
    std::fs::write(o.join("events/event_1.json"), "{}").unwrap();
    let e = export_droidbot(&small, d.path(), &o).unwrap_err();
    assert!(matches!(e, GraphError::Refused { .. }), "{e:?}");
    assert!(o.join("events/event_1.json").exists());
}

// Escape codes in file names are printed escaped.
#[test]
fn escape_codes_in_file_names_are_printed_escaped() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("evil\u{1b}[2J\u{7}.xml");
    std::fs::write(&p, "not xml at all").unwrap();
    let e = Screen::parse_file(&p).unwrap_err().to_string();
    assert!(!e.contains('\u{1b}') && !e.contains('\u{7}'), "{e:?}");
    assert!(e.contains("\\u{1b}[2J"), "{e}");
    let e = UiGraph::load(&p).unwrap_err().to_string();
    assert!(!e.contains('\u{1b}'), "{e:?}");
}
