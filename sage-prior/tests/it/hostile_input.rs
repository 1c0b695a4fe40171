//! Hostile and broken `priors.jsonl` input: every rejection names the file and the line
//! (and the field when there is one); nothing panics or overflows the stack. Crashes found
//! by the fuzz target `prior_jsonl` (`fuzz/`) are kept here as regression tests.

use sage_graph::{Action, ScreenId};
use sage_prior::{Prior, PriorStep, read_priors_from};

const ORIGIN: &str = "run/priors.jsonl";

fn prior(id: &str, goal: &str) -> Prior {
    let step = |edge, from, to| PriorStep {
        edge,
        from: ScreenId(from),
        to: ScreenId(to),
        action: Action::Back,
        pre: "On the Done screen".into(),
        act: "press Back".into(),
        post: "the Main screen opens".into(),
        overlays: Vec::new(),
    };
    Prior::new(
        id.into(),
        goal.into(),
        vec![step(0, 1, 0), step(1, 0, 1)],
        "com.example".into(),
        "graph.json".into(),
    )
}

fn line(p: &Prior) -> String {
    serde_json::to_string(p).expect("serialise")
}

/// The rejection of `bytes`, asserting that it names the file and `line N`.
fn rejection(bytes: &[u8], line_no: usize) -> String {
    let err = read_priors_from(bytes, ORIGIN).expect_err("hostile input accepted");
    let msg = err.to_string();
    assert!(msg.starts_with(ORIGIN), "no file in: {msg}");
    assert!(
        msg.contains(&format!("line {line_no}")),
        "no `line {line_no}` in: {msg}"
    );
    msg
}

#[test]
fn a_good_file_reads() {
    let text = format!("{}\n\n{}\n", line(&prior("a", "g")), line(&prior("b", "h")));
    assert_eq!(
        read_priors_from(text.as_bytes(), ORIGIN)
            .expect("good")
            .len(),
        2
    );
}

#[test]
fn non_utf8_bytes_are_rejected_with_the_line() {
    let mut bytes = format!("{}\n", line(&prior("a", "g"))).into_bytes();
    let second = line(&prior("b", "caf\u{e9}"));
    bytes.extend_from_slice(second.replace('\u{e9}', "\u{1}").as_bytes());
    // Latin-1 é in place of the control character placeholder.
    let at = bytes.iter().rposition(|b| *b == 1).expect("placeholder");
    bytes[at] = 0xe9;
    bytes.push(b'\n');
    let msg = rejection(&bytes, 2);
    assert!(msg.to_lowercase().contains("utf-8"), "{msg}");
}

#[test]
fn deeply_nested_json_is_rejected_without_overflowing_the_stack() {
    let deep = format!(
        "{}\n{}{}\n",
        line(&prior("a", "g")),
        "[".repeat(1_000_000),
        "]".repeat(1_000_000)
    );
    rejection(deep.as_bytes(), 2);
    let deep_field = line(&prior("b", "g")).replace(
        "\"goal\":\"g\"",
        &format!(
            "\"goal\":{}{}",
            "{\"a\":".repeat(100_000),
            "}".repeat(100_000)
        ),
    );
    rejection(format!("\n\n{deep_field}\n").as_bytes(), 3);
}

#[test]
fn wrong_types_and_ranges_name_the_field() {
    let good = line(&prior("a", "g"));
    for (from, to, field) in [
        ("\"edge\":0", "\"edge\":4294967296", "edge"),
        ("\"edge\":0", "\"edge\":-1", "edge"),
        ("\"edge\":0", "\"edge\":1e400", ""),
        ("\"goal\":\"g\"", "\"goal\":7", "goal"),
        (
            "\"format_version\":1",
            "\"format_version\":\"1\"",
            "format_version",
        ),
        (
            "\"format_version\":1",
            "\"format_version\":99",
            "format_version",
        ),
    ] {
        assert!(good.contains(from), "{from} not in {good}");
        let bad = good.replacen(from, to, 1);
        let msg = rejection(format!("{bad}\n").as_bytes(), 1);
        assert!(msg.contains(field), "{to}: no `{field}` in {msg}");
    }
}

#[test]
fn raw_control_characters_and_truncated_lines_are_rejected() {
    let good = line(&prior("a", "g"));
    let with_nul = good.replacen("\"g\"", "\"g\u{0}\"", 1);
    rejection(format!("{with_nul}\n").as_bytes(), 1);
    let truncated = &good[..good.len() / 2];
    rejection(format!("{good}\n{truncated}\n").as_bytes(), 2);
    rejection(b"\x00\x00\x00\n", 1);
}

#[test]
fn long_strings_are_kept_whole() {
    let goal = "\u{4e2d}".repeat(1_000_000);
    let p = prior("a", &goal);
    let text = format!("{}\n", line(&p));
    let read = read_priors_from(text.as_bytes(), ORIGIN).expect("long goal");
    assert_eq!(read[0].goal, goal);
}

#[test]
fn lines_over_the_line_limit_are_rejected_at_their_line_without_reading_further() {
    let good = line(&prior("a", "g"));
    let limits = sage_prior::JsonlLimits {
        max_file_bytes: sage_prior::MAX_JSONL_FILE_BYTES,
        max_line_bytes: good.len(),
    };
    let read = |text: &str| {
        sage_prior::jsonl::read_records_with_limits(
            text.as_bytes(),
            ORIGIN,
            sage_prior::PRIOR_FORMAT_VERSION,
            limits,
            sage_prior::jsonl::check_prior,
        )
    };
    // Exactly the limit (with `\n` or `\r\n` after it, or at the end) is read.
    let b = line(&prior("b", "h"));
    assert_eq!(
        read(&format!("{good}\r\n{good}"))
            .expect("at the limit")
            .len(),
        2
    );
    // One byte more is refused at its line, naming the file and the limit.
    let longer = line(&prior("b", "gg"));
    let msg = read(&format!("{good}\n\n{longer}\n{b}\n"))
        .expect_err("too long")
        .to_string();
    assert!(msg.starts_with(ORIGIN), "{msg}");
    assert!(
        msg.contains(&format!(
            "line 3: line longer than the limit of {} bytes",
            good.len()
        )),
        "{msg}"
    );
    // A line break that never comes: the reader stops at the limit.
    let endless = std::io::Read::chain(good.as_bytes(), std::io::repeat(b' '));
    let msg = sage_prior::jsonl::read_records_with_limits(
        std::io::BufReader::new(endless),
        ORIGIN,
        sage_prior::PRIOR_FORMAT_VERSION,
        limits,
        sage_prior::jsonl::check_prior,
    )
    .expect_err("endless line")
    .to_string();
    assert!(msg.contains("line 1: line longer than the limit"), "{msg}");
}

#[test]
fn files_over_the_file_limit_are_refused_before_reading_or_at_the_line_that_crosses_it() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("priors.jsonl");
    let good = format!("{}\n", line(&prior("a", "g")));
    std::fs::write(&path, format!("{good}{}\n", line(&prior("b", "h")))).expect("write");
    let size = std::fs::metadata(&path).expect("size").len();
    let limits = |max_file_bytes| sage_prior::JsonlLimits {
        max_file_bytes,
        max_line_bytes: sage_prior::MAX_JSONL_LINE_BYTES,
    };
    assert_eq!(
        sage_prior::read_priors_with_limits(&path, limits(size))
            .expect("at the limit")
            .len(),
        2
    );
    let msg = sage_prior::read_priors_with_limits(&path, limits(size - 1))
        .expect_err("over the limit")
        .to_string();
    assert!(msg.starts_with(&path.display().to_string()), "{msg}");
    assert!(
        msg.contains(&format!(
            "file is {size} bytes, more than the limit of {}",
            size - 1
        )),
        "{msg}"
    );
    // From a reader (no metadata): at the line that crosses the limit.
    let msg = read_priors_from_limited(format!("{good}{good}").as_bytes(), good.len() as u64);
    assert!(msg.contains("line 2: file longer than the limit"), "{msg}");
    // A sparse file one byte over the default limit: refused from its metadata, without
    // reading gigabytes.
    let huge = dir.path().join("huge.jsonl");
    std::fs::File::create(&huge)
        .and_then(|f| f.set_len(sage_prior::MAX_JSONL_FILE_BYTES + 1))
        .expect("sparse file");
    let msg = sage_prior::read_priors(&huge)
        .expect_err("huge")
        .to_string();
    assert!(msg.starts_with(&huge.display().to_string()), "{msg}");
    assert!(msg.contains("more than the limit"), "{msg}");
}

fn read_priors_from_limited(bytes: &[u8], max_file_bytes: u64) -> String {
    sage_prior::jsonl::read_records_with_limits(
        bytes,
        ORIGIN,
        sage_prior::PRIOR_FORMAT_VERSION,
        sage_prior::JsonlLimits {
            max_file_bytes,
            max_line_bytes: sage_prior::MAX_JSONL_LINE_BYTES,
        },
        sage_prior::jsonl::check_prior,
    )
    .map(|v: Vec<Prior>| v.len())
    .expect_err("over the limit")
    .to_string()
}
