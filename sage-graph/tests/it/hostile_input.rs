//! Hostile and broken input for the uiautomator / Appium parser: every limit of
//! [`ParseLimits`] is enforced, nothing overflows the stack or runs away in memory, and every
//! rejection names the file and, where there is one, the position.
//!
//! Crashes found by the fuzz targets in `fuzz/` are kept here as regression tests. The limits
//! are listed in docs/reliability.md.

use std::fmt::Write as _;

use sage_graph::{Bounds, GraphError, ParseLimits, Screen, UiGraph};

const ORIGIN: &str = "dumps/hostile.xml";

fn node(attrs: &str) -> String {
    format!(r#"<node class="android.widget.FrameLayout" bounds="[0,0][10,10]" {attrs}>"#)
}

/// The rejection of `text`, asserting that it names the origin (and returning its message).
fn rejection(text: &str, limits: &ParseLimits) -> String {
    match Screen::parse_with(text, ORIGIN, limits) {
        Ok(s) => panic!("accepted a hostile input with {} nodes", s.nodes.len()),
        Err(e) => {
            let msg = e.to_string();
            assert!(
                msg.starts_with(ORIGIN),
                "rejection does not name the file: {msg}"
            );
            assert!(
                matches!(e, GraphError::Parse { .. }),
                "not a parse error: {e:?}"
            );
            msg
        }
    }
}

/// `line L, column C` of a rejection, parsed back out of its message.
fn position(msg: &str) -> (usize, usize) {
    let rest = msg
        .split_once("line ")
        .unwrap_or_else(|| panic!("no line in {msg}"))
        .1;
    let (line, rest) = rest.split_once(", column ").expect("column");
    let col: String = rest.chars().take_while(char::is_ascii_digit).collect();
    (line.parse().expect("line"), col.parse().expect("column"))
}

#[test]
fn a_million_deep_document_is_rejected_at_the_first_element_too_deep() {
    // Runs on a test thread (2 MiB stack): any recursion over the nesting would overflow.
    let depth = 1_000_000;
    let mut xml = String::with_capacity(depth * 16);
    xml.push_str("<hierarchy>\n");
    for _ in 0..depth {
        xml.push_str("<node>");
    }
    for _ in 0..depth {
        xml.push_str("</node>");
    }
    xml.push_str("</hierarchy>");
    let limits = ParseLimits::default();
    let msg = rejection(&xml, &limits);
    assert!(msg.contains("deeper than the limit"), "{msg}");
    // The first element over the limit: `<hierarchy>` is level 1 on line 1, then line 2
    // holds the `<node>`s, six bytes each.
    let (line, col) = position(&msg);
    assert_eq!(line, 2, "{msg}");
    assert_eq!(col, 6 * (limits.max_depth as usize - 1) + 1, "{msg}");
}

#[test]
fn nesting_hidden_behind_closing_tags_in_comments_is_still_bounded() {
    // Closing tags inside a comment (or CDATA, or a processing instruction) are not
    // elements: they must not let real nesting slip past the depth limit. Each round opens
    // 8 elements and then "closes" them inside a comment, 500 rounds: 4,000 levels.
    let limits = ParseLimits {
        max_depth: 16,
        ..ParseLimits::default()
    };
    for (open, close) in [("<!--", "-->"), ("<![CDATA[", "]]>"), ("<?pi ", "?>")] {
        let round = format!("{}{open}{}{close}", node("").repeat(8), "</node>".repeat(8));
        let xml = format!(
            "<hierarchy>{}{}</hierarchy>",
            round.repeat(500),
            "</node>".repeat(8 * 500)
        );
        match Screen::parse_with(&xml, ORIGIN, &limits) {
            Ok(s) => {
                let deepest = s.nodes.iter().map(|n| n.depth).max().unwrap_or(0);
                panic!(
                    "{open}..{close}: accepted nodes {deepest} deep, limit {}",
                    limits.max_depth
                );
            }
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.starts_with(ORIGIN), "{msg}");
                assert!(msg.contains("line 1, column "), "{msg}");
            }
        }
    }
}

#[test]
fn a_hundred_thousand_levels_hidden_in_comments_do_not_overflow_the_stack() {
    // The same trick at a depth that would overflow a 2 MiB test-thread stack if the XML
    // parser or the tree walk recursed.
    let round = format!("{}<!--{}-->", node("").repeat(8), "</node>".repeat(8));
    let rounds = 12_500;
    let xml = format!(
        "<hierarchy>{}{}</hierarchy>",
        round.repeat(rounds),
        "</node>".repeat(8 * rounds)
    );
    let msg = rejection(&xml, &ParseLimits::default());
    assert!(
        msg.contains("deeper than the limit") || msg.contains("nodes"),
        "{msg}"
    );
}

#[test]
fn billion_laughs_is_refused_before_any_expansion() {
    let mut xml =
        String::from("<?xml version=\"1.0\"?>\n<!DOCTYPE lolz [\n<!ENTITY lol \"lol\">\n");
    for i in 1..10 {
        let prev = if i == 1 {
            "lol".to_string()
        } else {
            format!("lol{}", i - 1)
        };
        let _ = writeln!(
            xml,
            "<!ENTITY lol{i} \"{}\">",
            format!("&{prev};").repeat(10)
        );
    }
    xml.push_str("]>\n<hierarchy><node text=\"&lol9;\" bounds=\"[0,0][1,1]\"/></hierarchy>");
    let msg = rejection(&xml, &ParseLimits::default());
    assert!(msg.contains("DTD"), "{msg}");
    // roxmltree reports a DTD at the start of the document.
    let (line, _) = position(&msg);
    assert!(line <= 2, "{msg}");
}

#[test]
fn undefined_entities_are_rejected_with_their_position() {
    let xml = "<hierarchy>\n  <node text=\"a &undefined; b\" bounds=\"[0,0][1,1]\"/></hierarchy>";
    let msg = rejection(xml, &ParseLimits::default());
    assert_eq!(position(&msg).0, 2, "{msg}");
}

#[test]
fn too_many_attributes_are_rejected_at_the_element() {
    let limits = ParseLimits::default();
    let mut attrs = String::new();
    for i in 0..=limits.max_attributes {
        let _ = write!(attrs, " a{i}=\"{i}\"");
    }
    let xml = format!(
        "<hierarchy>\n{}\n  <node class=\"x\"{attrs}/></node></hierarchy>",
        node("")
    );
    let msg = rejection(&xml, &limits);
    assert!(msg.contains("attributes"), "{msg}");
    assert_eq!(position(&msg), (3, 3), "{msg}");
}

#[test]
fn exactly_the_attribute_limit_is_accepted() {
    let limits = ParseLimits {
        max_attributes: 6,
        ..ParseLimits::default()
    };
    // class, bounds and four more.
    let xml = format!(
        "<hierarchy>{}</node></hierarchy>",
        node(r#"a="1" b="2" c="3" d="4""#)
    );
    let s = Screen::parse_with(&xml, ORIGIN, &limits).expect("at the limit");
    assert_eq!(s.nodes.len(), 1);
}

#[test]
fn input_over_the_size_limit_is_rejected_before_parsing() {
    let limits = ParseLimits {
        max_bytes: 1024,
        ..ParseLimits::default()
    };
    let xml = format!(
        "<hierarchy>{}{}</node></hierarchy>",
        node(""),
        " ".repeat(1024)
    );
    let msg = rejection(&xml, &limits);
    assert!(msg.contains("1024"), "{msg}");
    // At the limit exactly it parses.
    let fits = format!("<hierarchy>{}</node></hierarchy>", node(""));
    let fits = format!("{fits}{}", " ".repeat(1024 - fits.len()));
    assert_eq!(fits.len(), 1024);
    Screen::parse_with(&fits, ORIGIN, &limits).expect("exactly at the size limit");
}

#[test]
fn too_many_nodes_are_rejected() {
    let limits = ParseLimits {
        max_nodes: 100,
        ..ParseLimits::default()
    };
    let kids = r#"<node class="k" bounds="[0,0][1,1]"/>"#.repeat(100);
    let xml = format!("<hierarchy>{}{kids}</node></hierarchy>", node(""));
    let msg = rejection(&xml, &limits);
    assert!(msg.contains("100"), "{msg}");
    let kids = r#"<node class="k" bounds="[0,0][1,1]"/>"#.repeat(99);
    let xml = format!("<hierarchy>{}{kids}</node></hierarchy>", node(""));
    assert_eq!(
        Screen::parse_with(&xml, ORIGIN, &limits)
            .expect("at the limit")
            .nodes
            .len(),
        100
    );
}

#[test]
fn long_strings_survive_intact_within_the_size_limit() {
    // One 4 MiB text attribute: kept whole, not truncated, not quadratic.
    let text = "\u{4e2d}".repeat(4 * 1024 * 1024 / 3);
    let xml = format!(
        "<hierarchy>{}</node></hierarchy>",
        node(&format!("text=\"{text}\""))
    );
    let s = Screen::parse(&xml, ORIGIN).expect("long text");
    assert_eq!(s.nodes[0].text, text);
    let again = Screen::parse(&s.to_xml(), ORIGIN).expect("round trip");
    assert_eq!(again.nodes[0].text, text);
}

#[test]
fn characters_xml_forbids_are_rejected_with_their_position() {
    for bad in [
        "&#0;",
        "&#1;",
        "&#xFFFE;",
        "&#xD800;",
        "&#x110000;",
        "\u{1}",
    ] {
        let xml =
            format!("<hierarchy>\n\n<node text=\"a{bad}b\" bounds=\"[0,0][1,1]\"/></hierarchy>");
        let msg = rejection(&xml, &ParseLimits::default());
        assert_eq!(position(&msg).0, 3, "{bad:?}: {msg}");
    }
}

#[test]
fn dump_files_with_non_utf8_bytes_are_decoded_lossily_and_size_checked_first() {
    // Latin-1 and broken bytes in a dump file become U+FFFD: the screen is kept, the text
    // shows where the bytes were.
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("latin1.xml");
    std::fs::write(
        &path,
        b"<hierarchy><node class=\"x\" text=\"caf\xe9 \xff\" bounds=\"[0,0][1,1]\"/></hierarchy>",
    )
    .expect("write");
    let s = Screen::parse_file(&path).expect("lossy text");
    assert_eq!(s.nodes[0].text, "caf\u{fffd} \u{fffd}");
    // A file over the size limit is refused from its metadata, before it is read.
    let big = dir.path().join("big.xml");
    let f = std::fs::File::create(&big).expect("create");
    f.set_len(ParseLimits::default().max_bytes as u64 + 1)
        .expect("sparse file");
    let msg = Screen::parse_file(&big).expect_err("too big").to_string();
    assert!(msg.starts_with(&big.display().to_string()), "{msg}");
    assert!(msg.contains("bytes"), "{msg}");
}

#[test]
fn malformed_xml_names_line_and_column() {
    let xml = "<hierarchy>\n  <node class=\"x\" bounds=\"[0,0][1,1]\">\n    <node class=\"y\" /\n</hierarchy>";
    let msg = rejection(xml, &ParseLimits::default());
    assert_eq!(position(&msg).0, 3, "{msg}");
}

#[test]
fn malformed_bounds_name_the_element() {
    let xml = "<hierarchy>\n<node class=\"x\" bounds=\"[0,0][1]\"/></hierarchy>";
    let msg = rejection(xml, &ParseLimits::default());
    assert!(msg.contains("bounds"), "{msg}");
    assert_eq!(position(&msg), (2, 1), "{msg}");
}

#[test]
fn extreme_bounds_do_not_overflow_geometry() {
    // Any i32 the dump holds must be safe to measure and to tap at.
    let extremes = [
        Bounds::new(i32::MIN, i32::MIN, i32::MAX, i32::MAX),
        Bounds::new(i32::MAX, i32::MAX, i32::MIN, i32::MIN),
        Bounds::new(-1, 0, i32::MAX, 1),
        Bounds::new(i32::MIN, 0, 1, 1),
    ];
    for b in extremes {
        let (w, h) = (b.width(), b.height());
        assert!(w >= 0 && h >= 0, "{b:?}");
        let c = b.center();
        if w > 0 && h > 0 {
            assert!(b.contains(c.x, c.y), "{b:?}: centre {c:?} outside");
        }
        assert!(b.area() >= 0, "{b:?}");
    }
    let xml = "<hierarchy><node class=\"x\" bounds=\"[-2147483648,-2147483648][2147483647,2147483647]\"/></hierarchy>";
    let s = Screen::parse(xml, ORIGIN).expect("extreme bounds are valid numbers");
    let _ = s.nodes[0].bounds.center();
    // One past i32 is malformed, not wrapped.
    let msg = rejection(
        "<hierarchy><node class=\"x\" bounds=\"[0,0][2147483648,1]\"/></hierarchy>",
        &ParseLimits::default(),
    );
    assert!(msg.contains("bounds"), "{msg}");
}

#[test]
fn device_errors_and_non_xml_are_reported_not_parsed() {
    for text in [
        "",
        "\u{feff}  \n",
        "ERROR: could not get idle state.",
        "no xml at all",
        "<hierarchy",
        "<notahierarchy/>",
    ] {
        rejection(text, &ParseLimits::default());
    }
}

/// A screen as JSON, with one root and two children, for the tests of corrupted links.
fn screen_json(parent_of_2: &str, children_of_0: &str, roots: &str) -> String {
    let node = |parent: &str, children: &str| {
        format!(
            r#"{{"class":"c","bounds":{{"left":0,"top":0,"right":1,"bottom":1}},"parent":{parent},"children":{children}}}"#
        )
    };
    format!(
        r#"{{"nodes":[{},{},{}],"roots":{roots}}}"#,
        node("null", children_of_0),
        node("0", "[]"),
        node(parent_of_2, "[]")
    )
}

#[test]
fn screens_from_json_with_corrupted_links_are_rejected() {
    // Found by fuzz target graph_json: a graph.json whose node names a parent that comes
    // after it (or does not exist) made `canonical_paths` index out of bounds, and a
    // child cycle would make `to_xml` loop.
    let good = screen_json("0", "[1,2]", "[0]");
    let s: Screen = serde_json::from_str(&good).expect("a well-linked screen");
    assert_eq!(s.control_path_ids().len(), 3);
    for (bad, what) in [
        (screen_json("5", "[1]", "[0]"), "parent"),
        (screen_json("2", "[1]", "[0]"), "parent"),
        (screen_json("0", "[1]", "[0]"), "children"),
        (screen_json("0", "[1,2,2]", "[0]"), "children"),
        (screen_json("0", "[1,2,0]", "[0]"), "children"),
        (screen_json("0", "[1,9]", "[0]"), "children"),
        (screen_json("0", "[1,2]", "[]"), "roots"),
        (screen_json("0", "[1,2]", "[0,1]"), "roots"),
        (screen_json("0", "[1,2]", "[7]"), "roots"),
    ] {
        let err = serde_json::from_str::<Screen>(&bad)
            .expect_err(&format!("accepted corrupted links ({what}): {bad}"));
        assert!(err.to_string().contains(what), "{what}: {err}");
    }
}

#[test]
fn graph_json_with_a_corrupted_screen_is_rejected_naming_the_file() {
    // The crash input of fuzz target graph_json, minimised: screen 0's second node names
    // parent 5 of 3 nodes.
    let screen = screen_json("5", "[1]", "[0]");
    let json = format!(
        r#"{{"format_version":{},"app":"com.example","root":0,"screens":[{{"id":0,"screen":{screen},"paths":[]}}]}}"#,
        sage_graph::GRAPH_FORMAT_VERSION
    );
    let err = UiGraph::from_json(&json, std::path::Path::new("run/graph.json"))
        .expect_err("corrupted links");
    let msg = err.to_string();
    assert!(msg.starts_with("run/graph.json"), "{msg}");
    assert!(msg.contains("parent"), "{msg}");
    // The same file with the link repaired loads.
    let fixed = json.replace(&screen, &screen_json("0", "[1,2]", "[0]"));
    UiGraph::from_json(&fixed, std::path::Path::new("run/graph.json")).expect("repaired");
}

#[test]
fn graph_json_over_the_size_limit_is_refused_before_reading() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("graph.json");
    let mut g = UiGraph::new("com.example");
    let xml =
        r#"<hierarchy><node class="a" package="com.example" bounds="[0,0][10,10]"/></hierarchy>"#;
    g.add_screen(sage_graph::ScreenNode::new(
        Screen::parse(xml, ORIGIN).expect("screen"),
        None,
        None,
    ));
    g.save(&path).expect("save");
    let len = std::fs::metadata(&path).expect("size").len();
    // Exactly the limit is read; one byte less is refused, naming the file and sizes.
    UiGraph::load_with_limit(&path, len).expect("at the limit");
    let msg = UiGraph::load_with_limit(&path, len - 1)
        .expect_err("over the limit")
        .to_string();
    assert!(msg.starts_with(&path.display().to_string()), "{msg}");
    assert!(
        msg.contains(&format!(
            "file is {len} bytes, more than the limit of {}",
            len - 1
        )),
        "{msg}"
    );
    // A sparse file one byte over the default limit: refused from its metadata, without
    // reading (or allocating) a gigabyte.
    let huge = dir.path().join("huge.json");
    std::fs::File::create(&huge)
        .and_then(|f| f.set_len(sage_graph::MAX_GRAPH_JSON_BYTES + 1))
        .expect("sparse file");
    let msg = UiGraph::load(&huge).expect_err("huge").to_string();
    assert!(msg.contains("more than the limit"), "{msg}");
}

#[test]
fn graph_json_with_non_utf8_bytes_is_rejected_at_the_line_and_column() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("graph.json");
    std::fs::write(&path, b"{\n  \"app\": \"caf\xe9\"\n}\n").expect("write");
    let msg = UiGraph::load(&path).expect_err("not UTF-8").to_string();
    assert!(msg.starts_with(&path.display().to_string()), "{msg}");
    assert!(msg.contains("line 2, column 14: not valid UTF-8"), "{msg}");
}

#[test]
fn droidbot_screenshot_names_from_outside_never_reach_outside_files() {
    let dir = tempfile::tempdir().expect("temp dir");
    let base = dir.path().join("run");
    std::fs::create_dir_all(base.join("shots")).expect("base");
    std::fs::write(dir.path().join("secret.png"), b"SECRET-OUTSIDE").expect("secret");
    std::fs::write(base.join("shots/0.png"), b"inside").expect("shot");
    let xml = r#"<hierarchy><node class="a" package="com.x" bounds="[0,0][10,10]"/></hierarchy>"#;
    let screen = Screen::parse(xml, ORIGIN).expect("screen");
    let mut g = UiGraph::new("com.x");
    for shot in [
        "shots/0.png",
        "../secret.png",
        dir.path().join("secret.png").to_str().expect("utf-8"),
    ] {
        g.add_screen(sage_graph::ScreenNode::new(
            screen.clone(),
            None,
            Some(shot.to_string()),
        ));
    }
    let out = dir.path().join("export");
    let report = sage_graph::export_droidbot(&g, &base, &out).expect("export");
    assert_eq!(report.screenshots, 1, "{report:?}");
    let mut stack = vec![out.clone()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("read dir").flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let bytes = std::fs::read(&p).expect("read");
                assert!(
                    !bytes.windows(7).any(|w| w == b"SECRET-"),
                    "an outside file was copied into {}",
                    p.display()
                );
            }
        }
    }

    // Importing: a utg.js `image` that climbs out is not taken as the screenshot.
    let run = dir.path().join("droidbot");
    std::fs::create_dir_all(run.join("events")).expect("events");
    std::fs::write(
        run.join("utg.js"),
        r#"var utg = {"app_package": "com.x", "nodes": [
            {"state_str": "a", "image": "../secret.png"},
            {"state_str": "b", "image": "/etc/hostname"}], "edges": []};"#,
    )
    .expect("utg");
    std::fs::write(
        run.join("events/event_1.json"),
        r#"{"event": {"event_type": "key", "name": "BACK"}, "start_state": "a", "stop_state": "b"}"#,
    )
    .expect("event");
    let mut deduper = sage_graph::ScreenDeduper::xml_only(0.9);
    let (g, _) = sage_graph::import_droidbot(&run, &mut deduper).expect("import");
    assert_eq!(g.screen_count(), 2);
    for (_, n) in g.screens() {
        assert_eq!(
            n.screenshot, None,
            "took an outside image: {:?}",
            n.screenshot
        );
    }
}
