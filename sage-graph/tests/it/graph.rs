//! Integration tests of sage-graph: the real data in `../shared/fixtures` (skipped with a
//! notice when absent) and the project's own dumps in `sage-graph/testdata`.

// Short names for the screens and screenshots of a pair read best in these tests.
#![allow(clippy::many_single_char_names)]

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use sage_graph::{
    Action, AlwaysSame, ControlPathId, ControlPathSet, DEFAULT_TAU_XML, DedupConfig, GraphError,
    LayoutJudge, Observed, ParseLimits, PerceptualHashJudge, Screen, ScreenDeduper, ScreenId,
    ScreenNode, Screenshot, Transition, UiGraph,
};

fn fixtures() -> Option<PathBuf> {
    let p = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/fixtures"
    ));
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("SKIP: {} is absent; real-data test not run", p.display());
        None
    }
}

fn testdata() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/testdata/dumps"))
}

fn xml_files(dir: &Path) -> Vec<PathBuf> {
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
            } else if p.extension().is_some_and(|x| x == "xml" || x == "uix") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

fn dump(fx: &Path, rel: &str) -> Screen {
    Screen::parse_file(&fx.join("dumps").join(rel)).unwrap()
}

// ---------------------------------------------------------------------------------------
// Parsing
// ---------------------------------------------------------------------------------------

/// Every real dump parses; the list (and any failure with its reason) is printed. All 68
/// XML files under fixtures/dumps are well-formed uiautomator or Appium dumps, so a
/// failure here is a parser bug.
#[test]
fn every_fixture_dump_parses_or_fails_precisely() {
    let Some(fx) = fixtures() else { return };
    let files = xml_files(&fx.join("dumps"));
    assert!(
        files.len() >= 60,
        "expected the ~68 real dumps, found {}",
        files.len()
    );
    let mut failed = Vec::new();
    for p in &files {
        let rel = p.strip_prefix(&fx).unwrap().display().to_string();
        match Screen::parse_file(p) {
            Ok(s) => {
                println!(
                    "parses: {rel}: {} nodes, {} windows, rotation {}, package {}",
                    s.nodes.len(),
                    s.roots.len(),
                    s.rotation,
                    s.package()
                );
                assert!(!s.nodes.is_empty(), "{rel}: no nodes");
                assert!(!s.control_paths().is_empty(), "{rel}: no control paths");
            }
            Err(e) => {
                println!("fails:  {e}");
                failed.push(e.to_string());
            }
        }
    }
    assert!(failed.is_empty(), "real dumps failed to parse: {failed:#?}");
}

#[test]
fn real_dump_quirks_are_tolerated() {
    let Some(fx) = fixtures() else { return };
    // Text after </hierarchy> ("UI hierchary dumped to: /dev/tty").
    let raw = std::fs::read_to_string(fx.join("dumps/ad_auto/26dc8e881f/ui_dump.xml")).unwrap();
    assert!(!raw.trim_end().ends_with("</hierarchy>"));
    assert_eq!(
        dump(&fx, "ad_auto/26dc8e881f/ui_dump.xml").package(),
        "com.twitter.android"
    );
    // A window root not at [0,0].
    let ivi = dump(&fx, "ivi/7198454740/captured_xmls/source_Driving_top.xml");
    let root = &ivi.nodes[ivi.roots[0] as usize];
    assert_eq!((root.bounds.left, root.bounds.top), (640, 79));
    // Korean text survives.
    assert!(ivi.nodes.iter().any(|n| {
        n.text
            .chars()
            .any(|c| ('\u{ac00}'..='\u{d7a3}').contains(&c))
    }));
    // Appium page source: the tag is the class.
    let fb = dump(&fx, "appium_pagesource_facebook/75e97f2095/login.xml");
    assert!(
        fb.nodes
            .iter()
            .all(|n| n.class.starts_with("android.") || n.class.contains('.'))
    );
    assert_eq!(fb.package(), "com.facebook.katana");
    // Pretty-printed and raw captures of one screen have the same control paths.
    let a = dump(
        &fx,
        "philo_tv/e0c8d3badb/src/config/xml_files/search_dump.xml",
    );
    let b = dump(
        &fx,
        "philo_tv/e0c8d3badb/src/config/xml_files/formatted_search_dump.xml",
    );
    assert_eq!(a.control_paths(), b.control_paths());
}

#[test]
fn project_dumps_parse_and_cover_the_quirks() {
    let files = xml_files(&testdata());
    assert!(
        files.len() >= 6,
        "testdata/dumps should ship a handful of dumps"
    );
    for p in &files {
        let name = p.file_name().unwrap().to_string_lossy();
        match Screen::parse_file(p) {
            Ok(s) => assert!(
                !s.nodes.is_empty() && !name.starts_with("broken_"),
                "{name}"
            ),
            Err(e) => {
                assert!(name.starts_with("broken_"), "{e}");
                assert!(e.to_string().contains("could not get idle state"), "{e}");
            }
        }
    }
    let multi = Screen::parse_file(&testdata().join("notes_dialog_two_windows.xml")).unwrap();
    assert_eq!(multi.roots.len(), 2, "two window roots");
    assert_eq!(multi.rotation, 1);
    assert!(
        multi.nodes.iter().any(|n| n.text.contains('😀')),
        "numeric entity for an emoji"
    );
}

fn parse_err(text: &str) -> String {
    match Screen::parse(text, "in.xml") {
        Ok(_) => panic!("expected an error for {:?}", &text[..text.len().min(60)]),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_inputs_fail_with_precise_messages() {
    assert!(parse_err("").contains("empty input"));
    assert!(parse_err("  \n").contains("empty input"));
    assert!(parse_err("ERROR: could not get idle state\n").contains("could not get idle state"));
    assert!(parse_err("hello world").contains("not XML"));
    let e = parse_err("<?xml version='1.0'?><root><node/></root>");
    assert!(
        e.contains("expected a <hierarchy> root element, found <root>"),
        "{e}"
    );
    let e = parse_err(
        "<hierarchy rotation=\"0\">\n  <node class=\"a\" bounds=\"[0,0][10\"/></hierarchy>",
    );
    assert!(
        e.contains("line 2, column 3") && e.contains("malformed bounds"),
        "{e}"
    );
    let e = parse_err("<hierarchy><node class=\"a\"><node></hierarchy>");
    assert!(
        e.starts_with("in.xml: line 1, column") && e.contains("malformed XML"),
        "{e}"
    );
}

#[test]
fn truncated_real_dump_names_the_position() {
    let Some(fx) = fixtures() else { return };
    let text = std::fs::read_to_string(fx.join("dumps/futu/db028ee218/window_dump.xml")).unwrap();
    let cut = &text[..text.len() / 2];
    let e = parse_err(cut);
    assert!(e.contains("line ") && e.contains("column "), "{e}");
}

#[test]
fn hostile_inputs_fail_cleanly() {
    // 100k-deep nesting: rejected by the depth pre-scan, no recursion.
    let deep = format!(
        "<hierarchy>{}{}</hierarchy>",
        "<node>".repeat(100_000),
        "</node>".repeat(100_000)
    );
    let e = parse_err(&deep);
    assert!(e.contains("deeper than the limit of 512"), "{e}");
    // Oversized input: rejected before parsing (a 500 MB file fails the same way in
    // `Screen::parse_file`, from its metadata, without being read).
    let limits = ParseLimits {
        max_bytes: 1000,
        ..ParseLimits::default()
    };
    let big = format!(
        "<hierarchy>{}</hierarchy>",
        "<node class=\"a\"/>".repeat(200)
    );
    let e = Screen::parse_with(&big, "big.xml", &limits)
        .unwrap_err()
        .to_string();
    assert!(e.contains("more than the limit of 1000 bytes"), "{e}");
    // Too many nodes.
    let limits = ParseLimits {
        max_nodes: 50,
        ..ParseLimits::default()
    };
    let e = Screen::parse_with(&big, "many.xml", &limits)
        .unwrap_err()
        .to_string();
    assert!(e.contains("nodes"), "{e}");
}

#[test]
fn control_path_ids_are_stable() {
    // Persisted ids must never change: XXH3-64 (seed 0) of the canonical path string.
    let id = ControlPathId::of_canonical(
        "android.widget.FrameLayout#/android.widget.Button#com.example:id/ok",
    );
    assert_eq!(id, ControlPathId(0xee1f_7113_84b0_95ef), "got {:#x}", id.0);
}

// ---------------------------------------------------------------------------------------
// Dedup on real pairs
// ---------------------------------------------------------------------------------------

/// Pairs of real captures of ONE screen (content changed): they must merge.
/// - futu 3f0e0c1998 / ccda62c01d: the same stock quote screen, prices changed;
/// - douyin 1672b86a15 / af9a919b65: the video feed, a different video playing;
/// - ivi Driving_top / Driving_scrolled: one settings page, scrolled;
/// - douban 1e2ba31b71/uidump / ffe71d65c5: the same Douban page at two commits;
/// - chaos_monkey 33b68da966 / d0bc57c176: the Pixel launcher home, icons moved.
const SAME: &[(&str, &str)] = &[
    (
        "futu/3f0e0c1998/window_dump.xml",
        "futu/ccda62c01d/window_dump.xml",
    ),
    (
        "douyin/1672b86a15/uidump.xml",
        "douyin/af9a919b65/uidump.xml",
    ),
    (
        "ivi/7198454740/captured_xmls/source_Driving_top.xml",
        "ivi/7198454740/captured_xmls/source_Driving_scrolled.xml",
    ),
    (
        "douban/1e2ba31b71/uidump.xml",
        "douban/ffe71d65c5/uidump.xml",
    ),
    (
        "chaos_monkey/33b68da966/window_dump.xml",
        "chaos_monkey/d0bc57c176/window_dump.xml",
    ),
];

/// Pairs of DIFFERENT screens of one app that look alike structurally: they must not.
/// - ivi Driving_top / Lights_top: two settings pages built from one layout (0.636);
/// - Pixel launcher home / its app drawer (js_adb 6c2c763aa0);
/// - philo guide / search pages.
const DIFFERENT: &[(&str, &str)] = &[
    (
        "ivi/7198454740/captured_xmls/source_Driving_top.xml",
        "ivi/7198454740/captured_xmls/source_Lights_top.xml",
    ),
    (
        "chaos_monkey/ddb258e186/window_dump.xml",
        "js_adb/6c2c763aa0/window_dump.xml",
    ),
    (
        "philo_tv/9b3e42c7d0/src/config/ui_dump.xml",
        "philo_tv/e0c8d3badb/src/config/xml_files/guide_dump.xml",
    ),
];

fn merges(a: &Screen, b: &Screen, tau: f64) -> bool {
    let mut d = ScreenDeduper::xml_only(tau);
    for s in [a, b] {
        let paths = s.control_paths();
        let o = d
            .observe(&Observed {
                paths: &paths,
                screenshot: None,
                package: s.package(),
                activity: None,
                dialog: s.dialog_text_key(),
                title: s.title_key(),
            })
            .unwrap();
        if std::ptr::eq(s, b) {
            return !o.is_new();
        }
    }
    unreachable!()
}

#[test]
fn recaptures_merge_and_different_screens_do_not() {
    let Some(fx) = fixtures() else { return };
    let mut lowest_same: f64 = 1.0;
    let mut highest_diff: f64 = 0.0;
    for (a, b) in SAME {
        let (x, y) = (dump(&fx, a), dump(&fx, b));
        let s = x.control_paths().jaccard(&y.control_paths());
        lowest_same = lowest_same.min(s);
        assert!(
            merges(&x, &y, DEFAULT_TAU_XML),
            "{a} and {b} (S_xml {s:.3}) should merge"
        );
    }
    for (a, b) in DIFFERENT {
        let (x, y) = (dump(&fx, a), dump(&fx, b));
        let s = x.control_paths().jaccard(&y.control_paths());
        highest_diff = highest_diff.max(s);
        assert!(
            !merges(&x, &y, DEFAULT_TAU_XML),
            "{a} and {b} (S_xml {s:.3}) must stay apart"
        );
    }
    println!(
        "lowest recapture S_xml {lowest_same:.3}, highest different-screen S_xml {highest_diff:.3}"
    );
    assert!(highest_diff < DEFAULT_TAU_XML && DEFAULT_TAU_XML <= lowest_same);
}

/// com.efast.efree's alert and Gmail's alert are structurally identical stock dialogs
/// (S_xml = 1.0): the package rule keeps them apart.
#[test]
fn identical_dialogs_of_two_apps_never_merge() {
    let Some(fx) = fixtures() else { return };
    let a = dump(&fx, "autotick/7dcfcfa79f/window_dump.xml");
    let b = dump(&fx, "chaos_monkey/296d4e0d3e/window_dump.xml");
    assert_eq!(a.control_paths().jaccard(&b.control_paths()), 1.0);
    assert_ne!(a.package(), b.package());
    assert!(!merges(&a, &b, DEFAULT_TAU_XML));
}

/// Wikipedia's Settings and Developer settings have S_xml = 0.957 (same preference
/// layout); the perceptual hash keeps them apart, and recaptures of one Habitica screen
/// with changed content stay together.
#[test]
fn visual_judge_on_real_screenshots() {
    let Some(fx) = fixtures() else { return };
    let j = PerceptualHashJudge::default();
    let wiki = fx.join("droidbot/wikipedia/Wikipedia/droidbot/states");
    let a = Screenshot::File(wiki.join("screen_2020-08-30_134021.jpg"));
    let b = Screenshot::File(wiki.join("screen_2020-08-30_140440.jpg"));
    let d = j.distance(&a, &b).unwrap();
    assert!(
        d > j.max_distance(),
        "settings vs developer settings: {d} bits"
    );
    let hab = fx.join("droidbot/habitica/states");
    let c = Screenshot::File(hab.join("screen_2020-08-29_220326.jpg"));
    let e = Screenshot::File(hab.join("screen_2020-08-29_220358.jpg"));
    assert!(sage_graph::VisualJudge::same(&j, Some(&c), Some(&e)).unwrap());
    let q = fx.join("droidbot/qqmusic/output/states");
    let f = Screenshot::File(q.join("screen_2021-12-06_204625.jpg"));
    let g = Screenshot::File(q.join("screen_2021-12-06_204632.jpg"));
    let d2 = j.distance(&f, &g).unwrap();
    assert!(
        d2 <= j.max_distance(),
        "feedback form before/after typing: {d2} bits"
    );
    // A missing file is a precise error, not a panic.
    let missing = Screenshot::File(hab.join("nope.png"));
    assert!(
        j.distance(&missing, &c)
            .unwrap_err()
            .to_string()
            .contains("nope.png")
    );
}

/// The layout judge (the explorer's default with screenshots) on the same real pairs:
/// the recaptures merge (Habitica's task list: layout distance 0; QQ Music's feedback
/// form before/after typing: 18, the largest of a real recapture, under the threshold of
/// 24). Wikipedia's Settings and Developer settings share their layout (distance 12):
/// the hash backstop (88 bits, over 72) keeps them apart.
#[test]
fn layout_judge_on_real_screenshots() {
    let Some(fx) = fixtures() else { return };
    let j = LayoutJudge::default();
    let same = |a: &Screenshot, b: &Screenshot| {
        sage_graph::VisualJudge::same(&j, Some(a), Some(b)).unwrap()
    };
    let hab = fx.join("droidbot/habitica/states");
    let c = Screenshot::File(hab.join("screen_2020-08-29_220326.jpg"));
    let e = Screenshot::File(hab.join("screen_2020-08-29_220358.jpg"));
    assert!(
        same(&c, &e),
        "task list: layout distance {}",
        j.distance(&c, &e).unwrap()
    );
    let q = fx.join("droidbot/qqmusic/output/states");
    let f = Screenshot::File(q.join("screen_2021-12-06_204625.jpg"));
    let g = Screenshot::File(q.join("screen_2021-12-06_204632.jpg"));
    let d = j.distance(&f, &g).unwrap();
    assert!(
        d <= j.max_distance() && same(&f, &g),
        "feedback form: layout distance {d}"
    );
    let wiki = fx.join("droidbot/wikipedia/Wikipedia/droidbot/states");
    let a = Screenshot::File(wiki.join("screen_2020-08-30_134021.jpg"));
    let b = Screenshot::File(wiki.join("screen_2020-08-30_140440.jpg"));
    assert!(!same(&a, &b), "settings vs developer settings merged");
    // Missing on one side: structure decides.
    assert!(sage_graph::VisualJudge::same(&j, None, Some(&a)).unwrap());
}

// ---------------------------------------------------------------------------------------
// Graph, graph.json, DroidBot
// ---------------------------------------------------------------------------------------

fn tiny_screen(ids: &[&str]) -> Screen {
    let mut xml = String::from(
        "<hierarchy rotation=\"0\"><node class=\"android.widget.FrameLayout\" package=\"com.x\" bounds=\"[0,0][100,100]\">",
    );
    for id in ids {
        let _ = write!(
            xml,
            "<node class=\"android.widget.Button\" resource-id=\"com.x:id/{id}\" text=\"{id}\" clickable=\"true\" package=\"com.x\" bounds=\"[0,0][10,10]\"/>"
        );
    }
    xml.push_str("</node></hierarchy>");
    Screen::parse(&xml, "<test>").unwrap()
}

fn tap(screen: &Screen, i: usize) -> Transition {
    let node = &screen.nodes[i];
    Transition {
        action: Action::Tap {
            target: sage_graph::Target::of(screen, node),
        },
        region: None,
        seen: 1,
        executed: true,
        verified: true,
    }
}

/// root -> a -> c, root -> b -> c, c -> root (back), d unreachable.
fn sample_graph() -> UiGraph {
    let mut g = UiGraph::new("com.x");
    let s: Vec<Screen> = ["r", "a", "b", "c", "d"]
        .iter()
        .map(|n| tiny_screen(&[n, "x", "y"]))
        .collect();
    let ids: Vec<ScreenId> = s
        .iter()
        .map(|sc| g.add_screen(ScreenNode::new(sc.clone(), Some(".Main".into()), None)))
        .collect();
    g.add_transition(ids[0], ids[1], tap(&s[0], 1));
    g.add_transition(ids[0], ids[2], tap(&s[0], 2));
    g.add_transition(ids[1], ids[3], tap(&s[1], 1));
    g.add_transition(ids[2], ids[3], tap(&s[2], 1));
    g.add_transition(
        ids[3],
        ids[0],
        Transition {
            action: Action::Back,
            region: None,
            seen: 2,
            executed: true,
            verified: false,
        },
    );
    g
}

#[test]
fn graph_queries() {
    let g = sample_graph();
    let p = g.shortest_path_from_root(ScreenId(3)).unwrap().unwrap();
    assert_eq!(p.iter().map(|s| s.to.0).collect::<Vec<_>>(), vec![1, 3]);
    assert!(g.shortest_path_from_root(ScreenId(4)).unwrap().is_none());
    assert_eq!(
        g.shortest_path(ScreenId(2), ScreenId(2))
            .unwrap()
            .unwrap()
            .len(),
        0
    );
    let all = g.simple_paths(ScreenId(0), ScreenId(3), 5, 10).unwrap();
    assert_eq!(all.len(), 2);
    assert_eq!(
        g.simple_paths(ScreenId(0), ScreenId(3), 1, 10)
            .unwrap()
            .len(),
        0
    );
    assert_eq!(
        g.simple_paths(ScreenId(0), ScreenId(3), 5, 1)
            .unwrap()
            .len(),
        1
    );
    assert_eq!(
        g.reachable(ScreenId(0)).unwrap(),
        vec![ScreenId(0), ScreenId(1), ScreenId(2), ScreenId(3)]
    );
    assert!(g.is_reachable(ScreenId(3), ScreenId(2)).unwrap());
    assert!(!g.is_reachable(ScreenId(0), ScreenId(4)).unwrap());
    assert!(matches!(
        g.reachable(ScreenId(9)),
        Err(GraphError::UnknownScreen(9))
    ));
    let st = g.stats();
    assert_eq!(
        (
            st.screens,
            st.transitions,
            st.activities,
            st.components,
            st.reachable_from_root
        ),
        (5, 5, 1, 2, 4)
    );
}

#[test]
fn graph_json_round_trip_is_lossless_and_atomic() {
    let g = sample_graph();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("graph.json");
    g.save(&path).unwrap();
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    assert_eq!(names.len(), 1, "no temporary file left behind: {names:?}");
    let h = UiGraph::load(&path).unwrap();
    assert_eq!(g.to_json().unwrap(), h.to_json().unwrap());
    for ((_, a), (_, b)) in g.screens().zip(h.screens()) {
        assert_eq!(a, b);
    }
    assert_eq!(h.root, Some(ScreenId(0)));
}

#[test]
fn graph_json_reader_ignores_unknown_and_rejects_bad_fields() {
    let g = sample_graph();
    let mut v: serde_json::Value = serde_json::from_str(&g.to_json().unwrap()).unwrap();
    v["comment"] = "added by a newer writer".into();
    v["screens"][0]["future_field"] = 1.into();
    let p = Path::new("g.json");
    assert!(UiGraph::from_json(&v.to_string(), p).is_ok());
    let mut w = v.clone();
    w["format_version"] = 99.into();
    assert!(
        UiGraph::from_json(&w.to_string(), p)
            .unwrap_err()
            .to_string()
            .contains("format_version 99")
    );
    let mut w = v.clone();
    w["transitions"][1]["to"] = 42.into();
    let e = UiGraph::from_json(&w.to_string(), p)
        .unwrap_err()
        .to_string();
    assert!(e.contains("transitions[1]") && e.contains("`to`"), "{e}");
    let mut w = v.clone();
    w["screens"][2]["id"] = 7.into();
    assert!(
        UiGraph::from_json(&w.to_string(), p)
            .unwrap_err()
            .to_string()
            .contains("screens[2]")
    );
    let e = UiGraph::from_json("{\"format_version\": 1,", p)
        .unwrap_err()
        .to_string();
    assert!(e.contains("g.json: line 1"), "{e}");
}

#[test]
fn dot_export_names_every_screen_and_transition() {
    let dot = sample_graph().to_dot();
    assert!(dot.starts_with("digraph \"com.x\" {"));
    assert_eq!(dot.matches(" -> ").count(), 5);
    assert!(dot.contains("tap r (x1)") && dot.contains("back (x2)"));
}

#[test]
fn the_three_droidbot_runs_import_and_export() {
    let Some(fx) = fixtures() else { return };
    for (run, min_states, expect_problem) in [
        ("qqmusic", 20, "kill_app"),
        ("habitica", 10, "empty file"),
        ("wikipedia", 10, "empty file"),
    ] {
        let dir = fx.join("droidbot").join(run);
        let mut d = ScreenDeduper::new(
            DedupConfig::default(),
            Box::new(PerceptualHashJudge::default()),
        );
        let (g, report) = sage_graph::import_droidbot(&dir, &mut d).unwrap();
        println!("{run}: {report:?} -> {:?}", g.stats());
        assert!(
            report.states >= min_states,
            "{run}: {} states",
            report.states
        );
        assert!(report.events > 0 && g.transition_count() > 0);
        assert!(
            report
                .problems
                .iter()
                .any(|(_, m)| m.contains(expect_problem)),
            "{run}: {:?}",
            report.problems
        );
        assert!(g.root.is_some());
        assert!(!g.app.is_empty(), "{run}: the app package is known");
        // Each imported screen keeps its view tree and a screenshot that exists.
        for (_, n) in g.screens() {
            if let Some(s) = &n.screenshot {
                assert!(dir.join(s).is_file(), "{run}: {s}");
            }
        }
        // Export, then import the export: same screens and transitions.
        let out = tempfile::tempdir().unwrap();
        let er = sage_graph::export_droidbot(&g, &dir, out.path()).unwrap();
        assert_eq!(er.states, g.screen_count());
        let utg = sage_graph::read_utg(&out.path().join("utg.js")).unwrap();
        assert_eq!(utg["nodes"].as_array().unwrap().len(), g.screen_count());
        let mut d2 = ScreenDeduper::new(
            DedupConfig {
                tau_xml: 1.0,
                ..DedupConfig::default()
            },
            Box::new(AlwaysSame),
        );
        let (g2, _) = sage_graph::import_droidbot(out.path(), &mut d2).unwrap();
        assert!(g2.screen_count() <= g.screen_count() && g2.screen_count() > 0);
        assert!(g2.transition_count() > 0);
    }
}

#[test]
fn broken_droidbot_files_are_reported_and_skipped() {
    let Some(fx) = fixtures() else { return };
    let dir = tempfile::tempdir().unwrap();
    let src = fx.join("droidbot/qqmusic/output");
    for sub in ["states", "events"] {
        std::fs::create_dir_all(dir.path().join(sub)).unwrap();
        for e in std::fs::read_dir(src.join(sub)).unwrap().flatten() {
            if e.path().extension().is_some_and(|x| x == "json") {
                std::fs::copy(e.path(), dir.path().join(sub).join(e.file_name())).unwrap();
            }
        }
    }
    std::fs::write(dir.path().join("states/state_9999.json"), "{ not json").unwrap();
    std::fs::write(dir.path().join("events/event_9999.json"), "").unwrap();
    // A garbage utg.js is an error (issue 20), not an empty or partial graph.
    std::fs::write(dir.path().join("utg.js"), "var utg = {\"nodes\": [").unwrap();
    let mut d = ScreenDeduper::xml_only(DEFAULT_TAU_XML);
    let e = sage_graph::import_droidbot(dir.path(), &mut d).unwrap_err();
    assert!(e.to_string().contains("utg.js"), "{e}");
    std::fs::write(dir.path().join("utg.js"), "var utg = {\"nodes\": 7}").unwrap();
    let mut d = ScreenDeduper::xml_only(DEFAULT_TAU_XML);
    let (g, r) = sage_graph::import_droidbot(dir.path(), &mut d).unwrap();
    assert!(g.screen_count() > 0);
    let msgs: Vec<String> = r
        .problems
        .iter()
        .map(|(p, m)| format!("{}: {m}", p.display()))
        .collect();
    assert!(
        msgs.iter().any(|m| m.contains("state_9999.json: line 1")),
        "{msgs:#?}"
    );
    assert!(
        msgs.iter()
            .any(|m| m.contains("event_9999.json: empty file")),
        "{msgs:#?}"
    );
}

#[test]
fn observe_into_keeps_graph_and_deduper_in_step() {
    let mut g = UiGraph::new("com.x");
    let mut d = ScreenDeduper::xml_only(0.7);
    let a = tiny_screen(&["a", "b", "c", "d"]);
    let a2 = tiny_screen(&["a", "b", "c", "d"]);
    let z = tiny_screen(&["p", "q", "r", "s"]);
    let o1 = d.observe_into(&mut g, a, None, None, None).unwrap();
    let o2 = d.observe_into(&mut g, a2, None, None, None).unwrap();
    let o3 = d.observe_into(&mut g, z, None, None, None).unwrap();
    assert!(o1.is_new() && !o2.is_new() && o3.is_new());
    assert_eq!(o2.id(), o1.id());
    assert_eq!(g.screen_count(), 2);
    assert_eq!(g.screen(o1.id()).unwrap().members, 2);
    // Resuming from the graph gives the same answers.
    let mut d2 = ScreenDeduper::from_graph(&g, DedupConfig::default(), Box::new(AlwaysSame), None);
    let again = tiny_screen(&["p", "q", "r", "s"]);
    assert_eq!(
        d2.observe_into(&mut g, again, None, None, None)
            .unwrap()
            .id(),
        o3.id()
    );
    // A deduper out of step with the graph is refused.
    let mut fresh = ScreenDeduper::xml_only(0.7);
    assert!(
        fresh
            .observe_into(&mut g, tiny_screen(&["x"]), None, None, None)
            .is_err()
    );
}

#[test]
fn xml_only_grouping_is_deterministic() {
    let sets: Vec<ControlPathSet> = (0..50u64)
        .map(|i| {
            ControlPathSet::from_ids((0..30).map(|k| ControlPathId(k + (i % 7) * 1000)).collect())
        })
        .collect();
    let input: Vec<(&str, &ControlPathSet)> = sets.iter().map(|s| ("p", s)).collect();
    let a = sage_graph::group_xml_only(0.7, &input);
    let b = sage_graph::group_xml_only(0.7, &input);
    assert_eq!(a, b);
    assert_eq!(a.iter().map(|g| g.0).max(), Some(6));
}

/// The fast scan used by `sage graph dedup` gives exactly the full parser's answer (or
/// its error) on every real dump and on truncations of them.
#[test]
fn fast_scan_equals_full_parse_on_real_dumps() {
    let Some(fx) = fixtures() else { return };
    let full = |t: &str| {
        Screen::parse(t, "x")
            .map(|s| (s.package().to_string(), s.control_paths()))
            .map_err(|e| e.to_string())
    };
    for p in xml_files(&fx.join("dumps"))
        .iter()
        .chain(&xml_files(&testdata()))
    {
        let text = String::from_utf8_lossy(&std::fs::read(p).unwrap()).into_owned();
        let fast = sage_graph::package_and_paths(&text, "x").map_err(|e| e.to_string());
        assert_eq!(fast, full(&text), "{}", p.display());
        for k in 1..12 {
            let mut cut = text.len() * k / 12;
            while !text.is_char_boundary(cut) {
                cut -= 1;
            }
            let t = &text[..cut];
            let fast = sage_graph::package_and_paths(t, "x").map_err(|e| e.to_string());
            assert_eq!(fast, full(t), "{} cut at {cut}", p.display());
        }
    }
}

#[test]
fn html_export_is_self_contained() {
    let mut g = sample_graph();
    let dir = tempfile::tempdir().unwrap();
    // A tiny real PNG next to the graph, and a reference that escapes the folder.
    let png: &[u8] = &[
        0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0, 0, 0, 0x0d, 0x49, 0x48, 0x44, 0x52, 0,
        0, 0, 1, 0, 0, 0, 1, 8, 6, 0, 0, 0, 0x1f, 0x15, 0xc4, 0x89, 0, 0, 0, 0x0d, 0x49, 0x44,
        0x41, 0x54, 0x78, 0x9c, 0x63, 0xf8, 0x0f, 0x00, 0x01, 0x01, 0x01, 0x00, 0x18, 0xdd, 0x8d,
        0xb0, 0, 0, 0, 0, 0x49, 0x45, 0x4e, 0x44, 0xae, 0x42, 0x60, 0x82,
    ];
    std::fs::write(dir.path().join("s0.png"), png).unwrap();
    g.screen_mut(ScreenId(0)).unwrap().screenshot = Some("s0.png".into());
    g.screen_mut(ScreenId(1)).unwrap().screenshot = Some("../../etc/passwd.png".into());
    let html = g.to_html(dir.path());
    assert!(html.starts_with("<!DOCTYPE html>"));
    assert_eq!(html.matches("data:image/png;base64,").count(), 1);
    assert_eq!(
        html.matches("data:image/svg+xml;base64,").count(),
        4,
        "wireframes for the others"
    );
    assert_eq!(
        html.matches("marker-end").count(),
        5,
        "one arrow per transition"
    );
    assert!(
        !html.contains("src='http") && !html.contains("src=\"http"),
        "no external resources"
    );
}

/// The real dumps whose every window is inset from the display's left and top edges are
/// the dialogs among them (sign-out and help dialogs, an error alert, a USB prompt, an
/// email alert, a permission prompt, a progress dialog, a "Timeline data deleted" notice)
/// plus the automotive display's side panel; every
/// other dump is a full screen, whose text is content and has no dialog key.
#[test]
fn real_dialogs_are_keyed_by_their_text() {
    let Some(fx) = fixtures() else { return };
    let dumps = fx.join("dumps");
    let mut dialogs: Vec<(String, u64)> = Vec::new();
    let mut full = 0;
    for f in xml_files(&dumps) {
        let Ok(s) = Screen::parse_file(&f) else {
            continue;
        };
        let name = f
            .strip_prefix(&dumps)
            .unwrap()
            .to_string_lossy()
            .replace('\\', "/");
        if let Some(k) = s.dialog_text_key() {
            dialogs.push((name, k));
        } else {
            assert!(!s.is_dialog(), "{name}");
            full += 1;
        }
    }
    let names: Vec<&str> = dialogs.iter().map(|(n, _)| n.as_str()).collect();
    for expected in [
        "appium_pagesource_facebook/75e97f2095/cerrar_sesion.xml",
        "appium_pagesource_facebook/75e97f2095/login.xml",
        "autotick/7dcfcfa79f/window_dump.xml",
        "autotick/e93d460064/window_dump.xml",
        "chaos_monkey/296d4e0d3e/window_dump.xml",
        "chaos_monkey/c0e20ab4e4/window_dump.xml",
        "safeum/75dd1a7741/window_dump.xml",
        "llamatouch_evaluator/evaluator/testbed_evaluation/tests/test_case/click_test_case/case1/10.xml",
    ] {
        assert!(
            names.contains(&expected),
            "{expected} is a dialog: {names:?}"
        );
    }
    assert!(full > 40, "{full} full screens");
    // The side panel scrolled is one screen: its scrolled list is not its identity.
    let key = |n: &str| {
        dialogs
            .iter()
            .find(|(d, _)| d.ends_with(n))
            .map(|(_, k)| *k)
    };
    assert_eq!(
        key("source_Driving_top.xml"),
        key("source_Driving_scrolled.xml")
    );
    assert!(key("source_Driving_top.xml").is_some());
    // The two Facebook dialogs and the two stock alerts of two apps say different things.
    assert_ne!(
        key("75e97f2095/cerrar_sesion.xml"),
        key("75e97f2095/login.xml")
    );
    assert_ne!(
        key("7dcfcfa79f/window_dump.xml"),
        key("296d4e0d3e/window_dump.xml")
    );
}

/// A two-screen graph whose launch screen was dismissed by BACK, with its entry recorded.
fn graph_with_entry() -> sage_graph::UiGraph {
    use sage_graph::{
        Action, LaunchEntry, LaunchOverlay, OverlayKind, ScreenNode, Transition, UiGraph,
    };
    let xml = |pkg: &str| {
        format!(
            r#"<hierarchy rotation="0"><node class="android.widget.FrameLayout" resource-id="" package="{pkg}" bounds="[0,0][1080,1920]"/></hierarchy>"#
        )
    };
    let mut g = UiGraph::new("com.example");
    let a = g.add_screen(ScreenNode::new(
        Screen::parse(&xml("com.android.permissioncontroller"), "<t>").unwrap(),
        None,
        None,
    ));
    let b = g.add_screen(ScreenNode::new(
        Screen::parse(&xml("com.example"), "<t>").unwrap(),
        None,
        None,
    ));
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
    g.entry = Some(LaunchEntry {
        screen: b,
        overlays: vec![LaunchOverlay {
            screen: a,
            kind: OverlayKind::Permission,
            transition: 0,
            action: Action::Back,
            to: b,
        }],
    });
    g
}

#[test]
fn graph_json_records_the_entry_and_still_reads_format_version_1() {
    let g = graph_with_entry();
    let text = g.to_json().unwrap();
    assert!(text.contains("\"format_version\": 2"), "{text}");
    let back = sage_graph::UiGraph::from_json(&text, Path::new("g.json")).unwrap();
    assert_eq!(back.entry, g.entry);
    assert_eq!(back.entry_screen(), Some(sage_graph::ScreenId(1)));

    // A version 1 file (no `entry`) reads, with no entry: the entry screen is the root.
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["format_version"] = 1.into();
    v.as_object_mut().unwrap().remove("entry");
    let old = sage_graph::UiGraph::from_json(&v.to_string(), Path::new("old.json")).unwrap();
    assert_eq!(old.entry, None);
    assert_eq!(old.entry_screen(), old.root);
    assert_eq!(old.screen_count(), 2);

    // Versions outside 1..=2 are refused, naming the range read.
    v["format_version"] = 3.into();
    let err = sage_graph::UiGraph::from_json(&v.to_string(), Path::new("new.json")).unwrap_err();
    assert!(err.to_string().contains("reads 1 to 2"), "{err}");
}

#[test]
fn a_recorded_entry_naming_missing_screens_or_transitions_is_rejected() {
    let text = graph_with_entry().to_json().unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for (path, value, needle) in [
        ("/entry/screen", 9, "field `entry.screen` names screen 9"),
        ("/entry/overlays/0/transition", 4, "field `transition` is 4"),
        (
            "/entry/overlays/0/to",
            0,
            "transition 0 goes from screen 0 to 1, not from 0 to 0",
        ),
    ] {
        let mut bad = v.clone();
        *bad.pointer_mut(path).unwrap() = value.into();
        let err =
            sage_graph::UiGraph::from_json(&bad.to_string(), Path::new("g.json")).expect_err(path);
        assert!(err.to_string().contains(needle), "{path}: {err}");
    }
}
