//! Integration tests of scoring, bootstrap, reports and reference agents, on test sets
//! written by hand from the shared types.

// Hand-written test tables are clearer as nested tuples than as named types.
#![allow(clippy::type_complexity)]

use std::fmt::Write as _;
use std::path::Path;

use proptest::prelude::*;
use sage_eval::{
    Agent, BootstrapConfig, CompareReport, CoordSystem, MatcherPreset, ModelInput, OfflineReport,
    Prediction, PromptPrior, ReferenceAgent, Resample, SAMPLE_FORMAT_VERSION, ScreenRef, StepScore,
    TestSample, ToolAction, Truth, actions_match, delta_intervals, difference_intervals,
    parse_response, read_predictions, read_test_samples, run_agent, score,
};
use sage_graph::Bounds;
use sage_perturb::Reliability;

/// A uiautomator dump with one clickable button per label, stacked vertically, each
/// 1080x200 device pixels starting at y = 200.
fn screen_xml(labels: &[&str]) -> String {
    let mut s = String::from(
        "<?xml version='1.0' encoding='UTF-8' standalone='yes' ?><hierarchy rotation=\"0\">\
         <node index=\"0\" text=\"\" resource-id=\"\" class=\"android.widget.FrameLayout\" package=\"com.example\" \
         content-desc=\"\" clickable=\"false\" enabled=\"true\" bounds=\"[0,0][1080,2400]\">",
    );
    for (i, l) in labels.iter().enumerate() {
        let top = 200 + 200 * i as i32;
        let _ = write!(
            s,
            "<node index=\"{i}\" text=\"{l}\" resource-id=\"com.example:id/b{i}\" class=\"android.widget.Button\" \
             package=\"com.example\" content-desc=\"\" clickable=\"true\" enabled=\"true\" \
             bounds=\"[0,{top}][1080,{}]\"/>",
            top + 200
        );
    }
    s.push_str("</node></hierarchy>");
    s
}

fn button_bounds(i: usize) -> Bounds {
    let top = 200 + 200 * i as i32;
    Bounds::new(0, top, 1080, top + 200)
}

fn screen_ref(xml: &str) -> ScreenRef {
    ScreenRef {
        xml: xml.into(),
        image: None,
        width: 540,
        height: 1200,
        device_width: 1080,
        device_height: 2400,
    }
}

/// Click at the centre of button `i`, in screenshot pixels (half the device size).
fn click_button(i: usize) -> ToolAction {
    let b = button_bounds(i);
    ToolAction::Click {
        coordinate: [(b.left + b.right) / 4, (b.top + b.bottom) / 4],
    }
}

/// The screens of a tiny app: Home -> Settings -> Advanced -> Notifications, and
/// Settings -> About.
const SCREENS: &[(&str, &[&str])] = &[
    ("Home", &["Search", "Settings", "Profile"]),
    ("Settings", &["Display", "Advanced", "About"]),
    ("Advanced", &["Notifications", "Storage"]),
    ("Notifications", &["Sound", "Vibrate"]),
    ("About", &["Licenses", "Version"]),
];

fn labels_of(screen: &str) -> &'static [&'static str] {
    SCREENS
        .iter()
        .find(|(n, _)| *n == screen)
        .map_or(&[], |(_, l)| *l)
}

/// Two tasks: (id, goal, screens visited with the label tapped on each).
const TASKS: &[(&str, &str, &[(&str, &str)])] = &[
    (
        "notif",
        "Open Notifications in Settings",
        &[
            ("Home", "Settings"),
            ("Settings", "Advanced"),
            ("Advanced", "Notifications"),
        ],
    ),
    (
        "about",
        "Open About in Settings",
        &[("Home", "Settings"), ("Settings", "About")],
    ),
];

fn prior_line(screen: &str, label: &str) -> String {
    format!("On the {screen} screen; tap \"{label}\"; the {label} screen opens")
}

/// The priors shown under each condition for a task, with labels and trusted indices
/// (what a perturbation stage would produce).
fn priors(
    goal: &str,
    path: &[(&str, &str)],
) -> Vec<(&'static str, PromptPrior, Reliability, Vec<usize>)> {
    let clean: Vec<String> = path.iter().map(|(s, l)| prior_line(s, l)).collect();
    let n = clean.len();
    let (last_screen, _) = path[n - 1];
    let mut omitted = clean.clone();
    omitted.remove(n - 2);
    let mut noisy = clean.clone();
    noisy.insert(
        1,
        format!(
            "On the {} screen; tap \"Close ad\"; the {} screen updates",
            path[1].0, path[1].0
        ),
    );
    let mut local = clean.clone();
    let other_label = labels_of(last_screen)
        .iter()
        .find(|l| **l != path[n - 1].1)
        .copied()
        .unwrap_or("X");
    local[n - 1] = prior_line(last_screen, other_label);
    vec![
        (
            "correct",
            PromptPrior {
                goal: goal.into(),
                steps: clean.clone(),
            },
            Reliability::Follow,
            (0..n).collect(),
        ),
        (
            "rewrite",
            PromptPrior {
                goal: goal.replace("Settings", "Preferences"),
                steps: clean
                    .iter()
                    .map(|s| {
                        s.replacen("tap", "select", 1)
                            .replace("Settings", "Preferences")
                    })
                    .collect(),
            },
            Reliability::Follow,
            (0..n).collect(),
        ),
        (
            "omit",
            PromptPrior {
                goal: goal.into(),
                steps: omitted,
            },
            Reliability::Partial,
            (0..n - 1).collect(),
        ),
        (
            "noise",
            PromptPrior {
                goal: goal.into(),
                steps: noisy,
            },
            Reliability::Partial,
            (0..=n).filter(|i| *i != 1).collect(),
        ),
        (
            "local",
            PromptPrior {
                goal: goal.into(),
                steps: local,
            },
            Reliability::Partial,
            (0..n - 1).collect(),
        ),
        (
            "other",
            PromptPrior {
                goal: "Open Profile in Home".into(),
                steps: vec![prior_line("Home", "Profile")],
            },
            Reliability::Ignore,
            vec![],
        ),
    ]
}

/// Writes the screens into `dir` and returns the test set.
fn write_test_set(dir: &Path) -> Vec<TestSample> {
    std::fs::create_dir_all(dir.join("screens")).unwrap();
    for (name, labels) in SCREENS {
        std::fs::write(dir.join(format!("screens/{name}.xml")), screen_xml(labels)).unwrap();
    }
    let mut samples = Vec::new();
    for (task, goal, path) in TASKS {
        let mut history: Vec<String> = Vec::new();
        let final_screen = path[path.len() - 1].1;
        let steps: Vec<(&str, Option<&str>)> = path
            .iter()
            .map(|(s, l)| (*s, Some(*l)))
            .chain(std::iter::once((final_screen, None)))
            .collect();
        for (t, (screen, label)) in steps.iter().enumerate() {
            let target = label.and_then(|l| labels_of(screen).iter().position(|x| *x == l));
            let tool = target.map_or(
                ToolAction::Terminate {
                    status: "success".into(),
                },
                click_button,
            );
            let text = label.map_or_else(
                || "stop: the task is complete".to_string(),
                |l| format!("tap \"{l}\""),
            );
            let mut conds: Vec<(&str, Option<PromptPrior>, Option<Reliability>, Vec<usize>)> =
                vec![("none", None, None, vec![])];
            for (c, p, l, tr) in priors(goal, path) {
                conds.push((c, Some(p), Some(l), tr));
            }
            for (cond, prior, rel, trusted) in conds {
                samples.push(TestSample {
                    format_version: SAMPLE_FORMAT_VERSION,
                    id: format!("{task}/{t}/{cond}"),
                    task: (*task).into(),
                    step: t,
                    condition: cond.into(),
                    input: ModelInput {
                        goal: (*goal).into(),
                        history: history.clone(),
                        prior,
                        screen: screen_ref(&format!("screens/{screen}.xml")),
                        coords: CoordSystem::Abs,
                    },
                    truth: Truth {
                        tool: tool.clone(),
                        action_text: text.clone(),
                        bounds: target.map(button_bounds),
                        label: rel,
                        trusted,
                    },
                });
            }
            history.push(text);
        }
    }
    let mut jsonl = String::new();
    for s in &samples {
        jsonl.push_str(&serde_json::to_string(s).unwrap());
        jsonl.push('\n');
    }
    std::fs::write(dir.join("test_samples.jsonl"), jsonl).unwrap();
    samples
}

fn run(agent: ReferenceAgent, samples: &[TestSample], dir: &Path) -> Vec<Prediction> {
    let mut a = agent.build(samples);
    run_agent(a.as_mut(), samples, dir, |_| {}).unwrap()
}

fn no_b() -> BootstrapConfig {
    BootstrapConfig {
        b: 0,
        ..BootstrapConfig::default()
    }
}

#[test]
fn oracle_scores_everything_and_states_the_labels() {
    let dir = tempfile::tempdir().unwrap();
    let samples = write_test_set(dir.path());
    let read = read_test_samples(&dir.path().join("test_samples.jsonl")).unwrap();
    assert_eq!(read, samples);
    let preds = run(ReferenceAgent::Oracle, &samples, dir.path());
    for preset in MatcherPreset::ALL {
        let scored = score(&samples, &preds, preset).unwrap();
        let r = OfflineReport::new("oracle", &scored, &no_b());
        assert!(
            r.accuracy.values().all(|a| *a == 1.0),
            "{preset}: {:?}",
            r.accuracy
        );
        assert_eq!(r.reliability.macro_f1, 1.0);
        assert_eq!(r.unparsed.count, 0);
    }
}

#[test]
fn reference_agents_on_a_hand_written_app() {
    let dir = tempfile::tempdir().unwrap();
    let samples = write_test_set(dir.path());
    let report = |a: ReferenceAgent| {
        let scored = score(
            &samples,
            &run(a, &samples, dir.path()),
            MatcherPreset::AndroidControl,
        )
        .unwrap();
        OfflineReport::new(a.as_str(), &scored, &no_b())
    };
    let none = report(ReferenceAgent::NoPrior);
    let blind = report(ReferenceAgent::BlindFollow);
    let gated = report(ReferenceAgent::Gated);
    // No prior: on `notif` it stops on Settings (nothing there names the goal), so 3 of
    // 4 steps; `about` is named all the way, 3 of 3.
    assert_eq!(none.accuracy["none"], 6.0 / 7.0, "{:?}", none.accuracy);
    // Without a prior, all agents act alike.
    assert_eq!(blind.accuracy["none"], 6.0 / 7.0);
    assert_eq!(gated.accuracy["none"], 6.0 / 7.0);
    // Blind following: helped by correct priors, hurt by the other-goal prior.
    assert!(blind.delta["correct"] > 0.0);
    assert!(blind.delta["other"] < 0.0, "{:?}", blind.delta);
    // Gated: gains on correct and rewrite, never below no prior elsewhere.
    assert!(gated.delta["correct"] > 0.0);
    assert!(gated.delta["rewrite"] > 0.0);
    for c in ["omit", "noise", "local", "other"] {
        assert!(gated.delta[c] >= 0.0, "{c}: {:?}", gated.delta);
    }
    assert_eq!(gated.delta["other"], 0.0);
    assert_eq!(gated.harm["other"], 0.0);
    // Its decisions on this set: FOLLOW for correct and rewrite, IGNORE for other.
    assert!(gated.reliability.per_class["IGNORE"].recall == 1.0);
    assert!(gated.reliability.per_class["FOLLOW"].recall > 0.5);
}

#[test]
fn agents_never_read_the_truth() {
    // Same input, different truths: the non-oracle agents must answer identically.
    let dir = tempfile::tempdir().unwrap();
    let samples = write_test_set(dir.path());
    let mut changed = samples.clone();
    for s in &mut changed {
        s.truth.tool = ToolAction::SystemButton {
            button: "Home".into(),
        };
        s.truth.label = Some(Reliability::Ignore);
        s.truth.trusted = vec![7];
        s.condition = "none".into();
    }
    for a in [
        ReferenceAgent::NoPrior,
        ReferenceAgent::BlindFollow,
        ReferenceAgent::Gated,
    ] {
        assert_eq!(
            run(a, &samples, dir.path()),
            run(a, &changed, dir.path()),
            "{a}"
        );
    }
}

fn st(task: &str, step: usize, cond: &str, correct: bool) -> StepScore {
    StepScore {
        id: format!("{task}/{step}/{cond}"),
        task: task.into(),
        step,
        condition: cond.into(),
        correct,
        parsed: true,
        label: None,
        predicted: None,
    }
}

#[test]
fn scoring_by_hand_with_an_unparsed_and_a_missing_response() {
    let mut samples = Vec::new();
    let screen = screen_ref("s.xml");
    for (id, cond, label) in [
        ("t/0/none", "none", None),
        ("t/0/correct", "correct", Some(Reliability::Follow)),
        ("t/0/other", "other", Some(Reliability::Ignore)),
        ("u/0/none", "none", None),
        ("u/0/correct", "correct", Some(Reliability::Follow)),
        ("u/0/other", "other", Some(Reliability::Ignore)),
    ] {
        let task = &id[..1];
        samples.push(TestSample {
            format_version: SAMPLE_FORMAT_VERSION,
            id: id.into(),
            task: task.into(),
            step: 0,
            condition: cond.into(),
            input: ModelInput {
                goal: "g".into(),
                history: vec![],
                prior: None,
                screen: screen.clone(),
                coords: CoordSystem::Abs,
            },
            truth: Truth {
                tool: click_button(0),
                action_text: "tap".into(),
                bounds: Some(button_bounds(0)),
                label,
                trusted: vec![],
            },
        });
    }
    let right = "Decision: FOLLOW; trusted steps: [0]\nAction: tap\n<tool_call>\n{\"name\": \"mobile_use\", \
                 \"arguments\": {\"action\": \"click\", \"coordinate\": [270, 150]}}\n</tool_call>";
    let wrong = "Decision: FOLLOW\nclick(point='<point>270 1100</point>')";
    let p = |id: &str, r: &str| Prediction {
        format_version: 1,
        id: id.into(),
        response: r.into(),
    };
    let preds = vec![
        p("t/0/none", wrong),
        p("t/0/correct", right),
        p("t/0/other", "Decision: IGNORE\nI would tap somewhere."),
        p("u/0/none", right),
        p("u/0/correct", right),
        // u/0/other has no prediction.
    ];
    let scored = score(&samples, &preds, MatcherPreset::AndroidControl).unwrap();
    let r = OfflineReport::new("hand", &scored, &no_b());
    assert_eq!(r.accuracy["none"], 0.5);
    assert_eq!(r.accuracy["correct"], 1.0);
    assert_eq!(r.accuracy["other"], 0.0);
    assert_eq!(r.delta["correct"], 0.5);
    assert_eq!(r.delta["other"], -0.5);
    assert_eq!(r.harm["correct"], 0.0);
    assert_eq!(r.harm["other"], 1.0);
    assert_eq!(r.avg_delta, Some(0.0));
    assert_eq!(r.unparsed.count, 2);
    assert_eq!(r.unparsed.examples[0].id, "t/0/other");
    assert_eq!(
        r.unparsed.examples[1].problem,
        "no prediction for this sample"
    );
    // Reliability: FOLLOW 2 of 2 (precision 1), IGNORE 1 of 2 (one stated, one missing).
    assert_eq!(
        r.reliability.confusion,
        [[2, 0, 0, 0], [0, 0, 0, 0], [0, 0, 1, 1]]
    );
    assert_eq!(r.reliability.per_class["FOLLOW"].f1, 1.0);
    assert!((r.reliability.per_class["IGNORE"].f1 - 2.0 / 3.0).abs() < 1e-12);
    assert_eq!(r.reliability.per_class["PARTIAL"].f1, 0.0);
    assert!((r.reliability.macro_f1 - 5.0 / 9.0).abs() < 1e-12);
    // The JSON keys the command line promises.
    let j = r.to_json();
    for key in [
        "accuracy",
        "delta",
        "harm",
        "avg_delta",
        "reliability",
        "unparsed",
    ] {
        assert!(j.get(key).is_some(), "{key}");
    }
    assert!(j["reliability"].get("per_class").is_some());
    assert!(j["reliability"].get("macro_f1").is_some());
    // A prediction for a sample that is not in the test set is an error.
    let err = score(&samples, &[p("zzz", right)], MatcherPreset::AndroidControl).unwrap_err();
    assert!(err.to_string().contains("zzz"));
}

#[test]
fn bootstrap_intervals_by_hand() {
    // Two paired steps with differences {0, 1}: replicate means are 0, 0.5 or 1 with
    // probabilities 1/4, 1/2, 1/4, so with B = 5000 the 2.5 % and 97.5 % percentiles
    // are 0 and 1.
    let s = vec![
        st("a", 0, "none", true),
        st("a", 0, "correct", true),
        st("b", 0, "none", false),
        st("b", 0, "correct", true),
    ];
    let iv = delta_intervals(
        &s,
        &BootstrapConfig {
            b: 5000,
            seed: 7,
            resample: Resample::Steps,
        },
    );
    let c = iv.per_condition["correct"];
    assert_eq!((c.estimate, c.lo, c.hi), (0.5, 0.0, 1.0));
    // Four steps with differences {1, 0, 0, 0}: P(mean = 0) = 0.316 > 2.5 %, so lo = 0;
    // P(mean >= 0.75) = 0.0508 > 2.5 % but P(mean = 1) = 0.0039 < 2.5 %, so hi = 0.75.
    let mut s = vec![st("a", 0, "none", false), st("a", 0, "noise", true)];
    for t in ["b", "c", "d"] {
        s.push(st(t, 0, "none", true));
        s.push(st(t, 0, "noise", true));
    }
    let iv = delta_intervals(
        &s,
        &BootstrapConfig {
            b: 5000,
            seed: 1,
            resample: Resample::Steps,
        },
    );
    let n = iv.per_condition["noise"];
    assert_eq!((n.estimate, n.lo, n.hi), (0.25, 0.0, 0.75));
    // Same seed, same interval; the average over conditions has one column here.
    let again = delta_intervals(
        &s,
        &BootstrapConfig {
            b: 5000,
            seed: 1,
            resample: Resample::Steps,
        },
    );
    assert_eq!(iv, again);
    assert_eq!(iv.avg.map(|a| (a.lo, a.hi)), Some((0.0, 0.75)));
    // Episodes: one episode holding all four steps can only resample to itself.
    let mut s = vec![st("a", 0, "none", false), st("a", 0, "noise", true)];
    for k in 1..4 {
        s.push(st("a", k, "none", true));
        s.push(st("a", k, "noise", true));
    }
    let iv = delta_intervals(
        &s,
        &BootstrapConfig {
            b: 100,
            seed: 1,
            resample: Resample::Episodes,
        },
    );
    let n = iv.per_condition["noise"];
    assert_eq!((n.estimate, n.lo, n.hi), (0.25, 0.25, 0.25));
}

#[test]
fn delta_difference_of_a_system_with_itself_is_zero() {
    let mut s = Vec::new();
    for (t, a, b) in [("a", true, false), ("b", false, true), ("c", true, true)] {
        s.push(st(t, 0, "none", a));
        s.push(st(t, 0, "other", b));
    }
    let d = difference_intervals(&s, &s, &BootstrapConfig::default());
    let o = d.per_condition["other"];
    assert_eq!((o.estimate, o.lo, o.hi), (0.0, 0.0, 0.0));
    // A beats B by exactly one step of three on `other`: difference 1/3.
    let mut b = s.clone();
    b[1].correct = false;
    b[3].correct = false;
    let d = difference_intervals(
        &s,
        &b,
        &BootstrapConfig {
            b: 5000,
            seed: 3,
            resample: Resample::Steps,
        },
    );
    let o = d.per_condition["other"];
    assert!((o.estimate - 1.0 / 3.0).abs() < 1e-12);
    // Per-step differences {0, 1, 0}: replicate means lie in {0, 1/3, 2/3, 1};
    // P(0) = (2/3)^3 = 0.296, P(1) = 1/27 = 0.037 > 2.5 %: the interval is [0, 1].
    assert_eq!((o.lo, o.hi), (0.0, 1.0));
}

#[test]
fn compare_report_and_its_tables() {
    let mut a = Vec::new();
    for (t, x, y) in [("a", false, true), ("b", true, true)] {
        a.push(st(t, 0, "none", x));
        a.push(st(t, 0, "correct", y));
    }
    let mut b = a.clone();
    b[1].correct = false;
    let sa = sage_eval::Scored {
        matcher: "androidcontrol".into(),
        steps: a,
        unparsed: sage_eval::UnparsedSummary::default(),
        verdicts: Vec::new(),
    };
    let sb = sage_eval::Scored {
        matcher: "androidcontrol".into(),
        steps: b,
        unparsed: sage_eval::UnparsedSummary::default(),
        verdicts: Vec::new(),
    };
    let r = CompareReport::new(("ours", &sa), ("sft", &sb), &no_b()).unwrap();
    assert_eq!(r.delta_difference["correct"], 0.5);
    let md = r.to_markdown();
    assert!(md.contains("| ours - sft | 50.0 |"), "{md}");
    assert!(r.to_latex().contains("ours - sft & 50.0"));
}

#[test]
fn predictions_file_errors_name_the_line_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("preds.jsonl");
    std::fs::write(
        &p,
        "{\"id\": \"a\", \"response\": \"x\"}\n\n{\"id\": \"b\"}\n",
    )
    .unwrap();
    let e = read_predictions(&p).unwrap_err().to_string();
    assert!(e.contains("line 3") && e.contains("response"), "{e}");
    std::fs::write(&p, "{\"id\": \"a\", \"response\": \"x\", \"extra\": 1}\n{\"id\": \"a\", \"response\": \"y\"}\n")
        .unwrap();
    let e = read_predictions(&p).unwrap_err().to_string();
    assert!(e.contains("line 2") && e.contains("appears twice"), "{e}");
    std::fs::write(
        &p,
        "{\"format_version\": 9, \"id\": \"a\", \"response\": \"x\"}\n",
    )
    .unwrap();
    let e = read_predictions(&p).unwrap_err().to_string();
    assert!(e.contains("format_version"), "{e}");
}

#[test]
fn agents_answer_on_real_dumps() {
    let fixtures = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/fixtures/dumps"
    ));
    if !fixtures.is_dir() {
        eprintln!(
            "skipping agents_answer_on_real_dumps: {} is absent",
            fixtures.display()
        );
        return;
    }
    let mut dumps = Vec::new();
    let mut stack = vec![fixtures.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "xml") {
                dumps.push(p);
            }
        }
    }
    dumps.sort();
    let mut answered = 0;
    for p in dumps.iter().take(40) {
        let text = std::fs::read_to_string(p).unwrap_or_default();
        let Ok(screen) = sage_graph::Screen::parse(&text, &p.display().to_string()) else {
            continue;
        };
        let input = ModelInput {
            goal: "Open Settings".into(),
            history: vec![],
            prior: Some(PromptPrior {
                goal: "Open Settings".into(),
                steps: vec![
                    "On the Home screen; tap \"Settings\"; the Settings screen opens".into(),
                ],
            }),
            screen: ScreenRef {
                xml: "x.xml".into(),
                image: None,
                width: 1080,
                height: 2400,
                device_width: 1080,
                device_height: 2400,
            },
            coords: CoordSystem::Rel999,
        };
        for a in [
            ReferenceAgent::NoPrior,
            ReferenceAgent::BlindFollow,
            ReferenceAgent::Gated,
        ] {
            let mut agent = a.build(&[]);
            let r = agent.respond(&input, &screen).unwrap();
            let parsed = parse_response(&r);
            assert!(parsed.is_parsed(), "{a} on {}: {r}", p.display());
            if let Some(ToolAction::Click { coordinate: [x, y] }) = parsed.tool {
                assert!((0..=999).contains(&x) && (0..=999).contains(&y), "{r}");
            }
        }
        answered += 1;
    }
    assert!(answered > 10, "only {answered} dumps parsed");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn parser_never_panics(s in "\\PC{0,200}") {
        let r = parse_response(&s);
        prop_assert_eq!(r.tool.is_none(), r.problem.is_some());
    }

    #[test]
    fn a_click_at_the_target_centre_always_matches(
        l in 0i32..1000, t in 0i32..2000, w in 20i32..400, h in 20i32..300,
        coords in prop::sample::select(vec![CoordSystem::Abs, CoordSystem::Rel999, CoordSystem::Rel1000]),
    ) {
        let screen = screen_ref("s.xml");
        let b = Bounds::new(l, t, (l + w).min(1080), (t + h).min(2400));
        let c = b.center();
        let p = sage_eval::device_point_to_coords(&screen, coords, c.x, c.y);
        let tool = ToolAction::Click { coordinate: p };
        for preset in MatcherPreset::ALL {
            prop_assert!(actions_match(preset, &tool, &tool, Some(&b), &screen, coords));
        }
    }

    #[test]
    fn intervals_are_ordered_and_deterministic(bits in prop::collection::vec(any::<(bool, bool)>(), 1..30), seed in 0u64..1000) {
        let mut s = Vec::new();
        for (i, (a, b)) in bits.iter().enumerate() {
            s.push(st(&format!("t{i}"), 0, "none", *a));
            s.push(st(&format!("t{i}"), 0, "local", *b));
        }
        let cfg = BootstrapConfig { b: 200, seed, resample: Resample::Steps };
        let iv = delta_intervals(&s, &cfg);
        let x = iv.per_condition["local"];
        prop_assert!(x.lo <= x.hi);
        prop_assert!((-1.0..=1.0).contains(&x.lo) && (-1.0..=1.0).contains(&x.hi));
        prop_assert_eq!(iv, delta_intervals(&s, &cfg));
    }
}

/// Explores generated app 7 (v1) for 400 steps, drifts it into v2, and runs the online
/// evaluation of two reference agents on it.
#[test]
fn online_evaluation_on_a_drifted_generated_app() {
    use std::sync::Arc;

    use sage_eval::{NoPriorAgent, OnlineConfig, evaluate_online};
    use sage_explore::{
        DriftSettings, Policy, SimRunSettings, drift, explore_sim_in_memory, generate,
    };

    let v1 = Arc::new(generate(7, sage_explore::DEFAULT_SCREENS).unwrap());
    let (v2, _log) = drift(&v1, 1, &DriftSettings::default()).unwrap();
    let v2 = Arc::new(v2);
    let settings = SimRunSettings::new(Policy::Sage, 1, 400);
    let (ex, _) = explore_sim_in_memory(Arc::clone(&v1), &settings).unwrap();
    let graph = ex.session().graph.clone();
    let priors = sage_prior::build_priors(
        &graph,
        &sage_prior::XmlDescriber,
        &sage_prior::BuildConfig::default(),
    )
    .unwrap();
    let perturber =
        sage_perturb::Perturber::new(&graph, &priors, sage_perturb::PerturbConfig::default())
            .unwrap();
    let cfg = OnlineConfig {
        tasks: 12,
        step_limit: 15,
        seed: 3,
        bootstrap: BootstrapConfig {
            b: 500,
            ..Default::default()
        },
    };
    let setup = sage_eval::OnlineSetup {
        app_v2: &v2,
        graph_v1: &graph,
        priors: &priors,
        perturber: &perturber,
        describer: &sage_prior::XmlDescriber,
    };
    let evaluate = |make: &mut dyn FnMut() -> Box<dyn Agent>| {
        evaluate_online(&setup, make, &cfg, |_, _| {}).unwrap()
    };
    let run = |gated: bool| {
        evaluate(&mut || -> Box<dyn Agent> {
            if gated {
                ReferenceAgent::Gated.build(&[])
            } else {
                Box::new(NoPriorAgent)
            }
        })
    };
    let gated = run(true);
    let none = run(false);
    assert!(!gated.tasks.is_empty());
    assert_eq!(gated.tasks, none.tasks);
    // Every task runs without a prior, under the conditions whose operator applies, and
    // with the retrieved prior.
    let n = gated.tasks.len();
    assert_eq!(
        gated
            .episodes
            .iter()
            .filter(|e| e.condition == "none")
            .count(),
        n
    );
    assert!(gated.episodes.iter().all(|e| e.steps <= cfg.step_limit));
    // Success is terminating on the target.
    for e in &gated.episodes {
        let target = &gated.tasks.iter().find(|t| t.id == e.task).unwrap().target;
        assert_eq!(e.success, e.terminated && &e.end == target, "{e:?}");
    }
    // The no-prior agent ignores priors: every condition scores like `none`.
    for g in none.gain.values() {
        assert_eq!(*g, 0.0);
    }
    // Gated ignores other-goal priors: the same actions as without a prior, on the same
    // device seed, so the same outcome.
    assert_eq!(gated.gain.get("other").copied(), Some(0.0));
    // Same inputs and seed, same report.
    assert_eq!(gated, run(true));
    // An agent that reads screenshots gets a PNG at every step, and taking them does
    // not change the app: acting as no-prior, it scores exactly as no-prior.
    struct Looking {
        inner: NoPriorAgent,
        shots: std::rc::Rc<std::cell::Cell<(usize, usize)>>,
    }
    impl Agent for Looking {
        fn name(&self) -> &'static str {
            "looking"
        }
        fn respond(
            &mut self,
            _: &sage_eval::ModelInput,
            _: &sage_graph::Screen,
        ) -> sage_eval::Result<String> {
            unreachable!("online episodes call respond_seen")
        }
        fn wants_screenshots(&self) -> bool {
            true
        }
        fn respond_seen(
            &mut self,
            input: &sage_eval::ModelInput,
            screen: &sage_graph::Screen,
            shot: Option<&[u8]>,
        ) -> sage_eval::Result<String> {
            let (steps, pngs) = self.shots.get();
            let png = shot.is_some_and(|b| b.starts_with(b"\x89PNG\r\n\x1a\n"));
            self.shots.set((steps + 1, pngs + usize::from(png)));
            self.inner.respond(input, screen)
        }
    }
    let shots = std::rc::Rc::new(std::cell::Cell::new((0, 0)));
    let mut make = || -> Box<dyn Agent> {
        Box::new(Looking {
            inner: NoPriorAgent,
            shots: std::rc::Rc::clone(&shots),
        })
    };
    let looking = evaluate(&mut make);
    let (steps, pngs) = shots.get();
    assert!(steps > 0);
    assert_eq!(pngs, steps, "a screenshot at every step");
    assert_eq!(looking.episodes, none.episodes);
}

/// A bottom bar of tabs (the first selected) and a drawer button, 1080 px wide.
fn tab_bar_xml(tabs: &[&str]) -> String {
    let mut s = String::from(
        "<?xml version='1.0' encoding='UTF-8' standalone='yes' ?><hierarchy rotation=\"0\">\
         <node index=\"0\" text=\"\" resource-id=\"\" class=\"android.widget.FrameLayout\" package=\"com.example\" \
         content-desc=\"\" clickable=\"false\" enabled=\"true\" bounds=\"[0,0][1080,2400]\">",
    );
    let w = 1080 / tabs.len() as i32;
    for (i, t) in tabs.iter().enumerate() {
        let left = w * i as i32;
        let _ = write!(
            s,
            "<node index=\"{i}\" text=\"\" resource-id=\"com.example:id/tab{i}\" class=\"android.widget.FrameLayout\" \
             package=\"com.example\" content-desc=\"{t}\" clickable=\"true\" enabled=\"true\" selected=\"{}\" \
             bounds=\"[{left},2200][{},2400]\"/>",
            i == 0,
            left + w
        );
    }
    s.push_str("</node></hierarchy>");
    s
}

fn no_prior_action(tabs: &[&str], goal: &str) -> String {
    let xml = tab_bar_xml(tabs);
    let screen = sage_graph::Screen::parse(&xml, "tabs.xml").unwrap();
    let input = ModelInput {
        goal: goal.into(),
        history: vec![],
        prior: None,
        screen: screen_ref("tabs.xml"),
        coords: CoordSystem::Abs,
    };
    let r = ReferenceAgent::NoPrior
        .build(&[])
        .respond(&input, &screen)
        .unwrap();
    let line = r.lines().find(|l| l.starts_with("Action: ")).unwrap();
    line.trim_start_matches("Action: ").to_string()
}

#[test]
fn no_prior_goes_where_apps_keep_things_when_nothing_names_the_goal() {
    let goal = "Open Cookies in Downloads";
    // Settings first, then the profile hub, then a menu; never the tab already shown.
    assert_eq!(
        no_prior_action(
            &[
                "Home",
                "Explore",
                "Open navigation drawer",
                "Profile",
                "Settings"
            ],
            goal
        ),
        "tap \"Settings\""
    );
    assert_eq!(
        no_prior_action(&["Home", "Explore", "Open navigation drawer", "Me"], goal),
        "tap \"Me\""
    );
    assert_eq!(
        no_prior_action(&["Home", "Explore", "More"], goal),
        "tap \"More\""
    );
    assert_eq!(
        no_prior_action(&["Home", "Explore", "Library"], goal),
        "tap \"Explore\""
    );
    // A control that names the goal still wins.
    assert_eq!(
        no_prior_action(&["Home", "Downloads", "Settings"], goal),
        "tap \"Downloads\""
    );
}
