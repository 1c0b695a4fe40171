//! Training, determinism, save/load and the response format of the learned agent.

use sage_eval::{CoordSystem, PromptPrior, ToolAction, parse_response};
use sage_learn::{
    Answer, Element, Example, LearnedAgent, Model, Record, Regime, TrainConfig, mean_loss, prepare,
    train,
};
use sage_perturb::Reliability;

const WORDS: [&str; 12] = [
    "Wi-Fi", "Display", "Sound", "Battery", "Privacy", "Storage", "Accounts", "Language",
    "Updates", "Network", "Profile", "Help",
];

fn element(label: &str, y: i32) -> Element {
    Element {
        class: "Button".into(),
        label: label.into(),
        x: 540,
        y,
        clickable: true,
        long_clickable: false,
        scrollable: false,
        editable: false,
        checked: false,
        selected: false,
    }
}

/// Small steps whose target is the element the prior's next step names when the prior
/// is for this goal (FOLLOW) and the element the goal names otherwise (IGNORE).
fn records(n: usize) -> Vec<Record> {
    (0..n)
        .map(|i| {
            let target = WORDS[i % WORDS.len()];
            let other = WORDS[(i * 7 + 3) % WORDS.len()];
            let elements: Vec<Element> = (0..6)
                .map(|j| element(WORDS[(i + j * 5) % WORDS.len()], 200 + 150 * j as i32))
                .collect();
            let pos = elements.iter().position(|e| e.label == target);
            let mut elements = elements;
            if pos.is_none() {
                elements[3] = element(target, 650);
            }
            let follow = i % 2 == 0;
            let prior_goal = if follow {
                format!("Open {target} in Settings")
            } else {
                format!("Open {other} in Settings")
            };
            let next = if follow { target } else { other };
            let ex = Example {
                goal: format!("Open {target} in Settings"),
                history: vec![],
                prior: Some(PromptPrior {
                    goal: prior_goal,
                    steps: vec![format!("tap \"{next}\"")],
                }),
                elements: elements.clone(),
                coords: CoordSystem::Abs,
                width: 1080,
                height: 2400,
            };
            let t = elements.iter().find(|e| e.label == target).unwrap();
            Record {
                example: ex,
                answer: Answer {
                    tool: ToolAction::Click {
                        coordinate: [t.x, t.y],
                    },
                    decision: Some(if follow {
                        Reliability::Follow
                    } else {
                        Reliability::Ignore
                    }),
                    trusted: vec![],
                },
            }
        })
        .collect()
}

fn small() -> TrainConfig {
    TrainConfig {
        epochs: 8,
        batch: 8,
        hidden: 16,
        rel_hidden: 8,
        seed: 3,
        ..TrainConfig::default()
    }
}

#[test]
fn training_reduces_the_loss() {
    let (ex, st) = prepare(&records(48), Regime::Sage);
    assert_eq!(st.kept, 48);
    let cfg = small();
    let fresh = Model::new(sage_learn::ModelConfig {
        format_version: sage_learn::MODEL_FORMAT_VERSION,
        regime: Regime::Sage,
        cand_dim: sage_learn::CAND_DIM,
        ctx_dim: sage_learn::CTX_DIM,
        step_dim: sage_learn::STEP_DIM,
        hidden: cfg.hidden,
        rel_hidden: cfg.rel_hidden,
        seed: cfg.seed,
        trained_on: 0,
        epochs: 0,
        final_loss: f32::NAN,
    })
    .unwrap();
    let before = mean_loss(&fresh, &ex, 1.0).unwrap();
    let (model, report) = train(&ex, &cfg, |_| {}).unwrap();
    let after = mean_loss(&model, &ex, 1.0).unwrap();
    assert!(after < 0.5 * before, "loss {before} -> {after}");
    assert!(report.epoch_loss.last() < report.epoch_loss.first());
    // The trained model picks the target on most training steps.
    let hits = ex
        .iter()
        .filter(|e| e.positives.contains(&model.predict(&e.features).unwrap().0))
        .count();
    assert!(hits * 10 >= ex.len() * 8, "{hits} of {}", ex.len());
}

#[test]
fn same_seed_same_weights_other_seed_other_weights() {
    let (ex, _) = prepare(&records(24), Regime::Sage);
    let cfg = TrainConfig {
        epochs: 2,
        ..small()
    };
    let (a, ra) = train(&ex, &cfg, |_| {}).unwrap();
    let (b, rb) = train(&ex, &cfg, |_| {}).unwrap();
    assert_eq!(a.flat_weights().unwrap(), b.flat_weights().unwrap());
    assert_eq!(ra.epoch_loss, rb.epoch_loss);
    let two = TrainConfig {
        threads: 2,
        ..cfg.clone()
    };
    let (c, _) = train(&ex, &two, |_| {}).unwrap();
    assert_eq!(a.flat_weights().unwrap(), c.flat_weights().unwrap());
    let other = TrainConfig { seed: 4, ..cfg };
    let (d, _) = train(&ex, &other, |_| {}).unwrap();
    assert_ne!(a.flat_weights().unwrap(), d.flat_weights().unwrap());
}

#[test]
fn save_load_round_trip_answers_the_same() {
    let recs = records(24);
    let (ex, _) = prepare(&recs, Regime::Sage);
    let (model, _) = train(
        &ex,
        &TrainConfig {
            epochs: 2,
            ..small()
        },
        |_| {},
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    model.save(dir.path()).unwrap();
    let back = Model::load(dir.path()).unwrap();
    assert_eq!(back.config, model.config);
    assert_eq!(back.flat_weights().unwrap(), model.flat_weights().unwrap());
    let a = LearnedAgent::new(std::sync::Arc::new(model));
    let b = LearnedAgent::new(std::sync::Arc::new(back));
    for r in &recs {
        assert_eq!(a.answer(&r.example).unwrap(), b.answer(&r.example).unwrap());
    }
    // Saving twice writes the same bytes.
    let dir2 = tempfile::tempdir().unwrap();
    Model::load(dir.path()).unwrap().save(dir2.path()).unwrap();
    assert_eq!(
        std::fs::read(dir.path().join(sage_learn::WEIGHTS_FILE)).unwrap(),
        std::fs::read(dir2.path().join(sage_learn::WEIGHTS_FILE)).unwrap()
    );
}

#[test]
fn broken_model_folders_are_refused_with_the_file() {
    let recs = records(8);
    let (ex, _) = prepare(&recs, Regime::NoPrior);
    let (model, _) = train(
        &ex,
        &TrainConfig {
            epochs: 1,
            ..small()
        },
        |_| {},
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    model.save(dir.path()).unwrap();
    let cfg = dir.path().join(sage_learn::CONFIG_FILE);
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(&cfg, text.replace("\"hidden\": 16", "\"hidden\": 17")).unwrap();
    let e = Model::load(dir.path()).unwrap_err().to_string();
    assert!(
        e.contains("model.safetensors") && e.contains("cand1.weight"),
        "{e}"
    );
    std::fs::write(
        dir.path().join(sage_learn::WEIGHTS_FILE),
        b"not safetensors",
    )
    .unwrap();
    std::fs::write(&cfg, text).unwrap();
    let e = Model::load(dir.path()).unwrap_err().to_string();
    assert!(e.contains("not a safetensors file"), "{e}");
    std::fs::remove_file(&cfg).unwrap();
    let e = Model::load(dir.path()).unwrap_err().to_string();
    assert!(e.contains("model.json"), "{e}");
}

#[test]
fn answers_parse_with_the_standard_parser() {
    let recs = records(16);
    for regime in Regime::ALL {
        let (ex, _) = prepare(&recs, regime);
        let (model, _) = train(
            &ex,
            &TrainConfig {
                epochs: 1,
                regime,
                ..small()
            },
            |_| {},
        )
        .unwrap();
        let agent = LearnedAgent::new(std::sync::Arc::new(model));
        for r in &recs {
            let text = agent.answer(&r.example).unwrap();
            let p = parse_response(&text);
            assert!(p.tool.is_some(), "{regime}: {text}");
            assert!(p.action_text.is_some(), "{regime}: {text}");
            assert_eq!(p.reliability.is_some(), regime == Regime::Sage, "{text}");
        }
        let mut no_prior = recs[0].example.clone();
        no_prior.prior = None;
        let p = parse_response(&agent.answer(&no_prior).unwrap());
        assert!(p.tool.is_some() && p.reliability.is_none());
    }
}

#[test]
fn regimes_select_their_data() {
    let recs = records(10);
    let (np, _) = prepare(&recs, Regime::NoPrior);
    assert!(
        np.iter()
            .all(|e| e.decision.is_none() && e.features.ctx[0] == 0.0)
    );
    let (sft, st) = prepare(&recs, Regime::SftClean);
    assert_eq!((sft.len(), st.not_in_regime), (5, 5));
    assert!(sft.iter().all(|e| e.decision.is_none()));
    let (sage, _) = prepare(&recs, Regime::Sage);
    assert_eq!(sage.iter().filter(|e| e.decision == Some(0)).count(), 5);
    assert_eq!(sage.iter().filter(|e| e.decision == Some(2)).count(), 5);
}

/// End to end on a generated app: explore, export a dataset, read its training file
/// back, train, answer its test samples and score them with the standard scorer.
#[test]
fn exported_datasets_train_and_score() {
    let cfg = sage_learn::CompareConfig {
        train_apps: 1,
        test_apps: 0,
        screens: 40,
        steps: 120,
        seed: 2,
    };
    let app = sage_learn::build_app_data(1, &cfg)
        .unwrap()
        .expect("priors");
    let mut builder = sage_eval::DatasetBuilder::new(sage_eval::DatasetConfig {
        test_fraction: 0.3,
        seed: 2,
        ..sage_eval::DatasetConfig::default()
    });
    let dir = tempfile::tempdir().unwrap();
    builder.add_graph(&app.graph, dir.path().to_path_buf());
    builder.add_perturbed(app.perturbed.clone()).unwrap();
    let ds = builder.build().unwrap();
    sage_eval::write_dataset(&ds, dir.path(), &sage_eval::TemplateTeacher).unwrap();
    let recs = sage_learn::read_training_records(dir.path()).unwrap();
    assert_eq!(recs.len(), ds.train.len());
    // The prompts parse back to what the builder put in them.
    for (r, s) in recs.iter().zip(&ds.train) {
        assert_eq!(r.example.goal, s.input.goal);
        assert_eq!(r.example.history, s.input.history);
        assert_eq!(r.example.prior, s.input.prior);
        assert_eq!(r.answer.decision, s.truth.label);
    }
    let (ex, st) = prepare(&recs, Regime::Sage);
    assert!(st.no_candidate * 10 <= st.records, "{st:?}");
    let (model, _) = train(
        &ex,
        &TrainConfig {
            epochs: 3,
            ..small()
        },
        |_| {},
    )
    .unwrap();
    let samples = sage_eval::read_test_samples(&dir.path().join("test_samples.jsonl")).unwrap();
    let mut agent = LearnedAgent::new(std::sync::Arc::new(model));
    let preds = sage_eval::run_agent(&mut agent, &samples, dir.path(), |_| {}).unwrap();
    let scored =
        sage_eval::score(&samples, &preds, sage_eval::MatcherPreset::AndroidControl).unwrap();
    assert!(scored.steps.iter().all(|s| s.parsed));
    assert!(
        scored
            .steps
            .iter()
            .all(|s| (s.condition == "none") == s.predicted.is_none())
    );
    let acc = scored.steps.iter().filter(|s| s.correct).count() as f64 / scored.steps.len() as f64;
    assert!(acc > 0.3, "accuracy {acc}");
}

/// PARTIAL steps whose trusted steps are the ones whose control is on the screen: the
/// trust head learns to list them, and the answer states them.
#[test]
fn partial_answers_list_the_steps_the_trust_head_keeps() {
    let recs: Vec<Record> = (0..64)
        .map(|i| {
            let on: Vec<&str> = (0..4).map(|j| WORDS[(i + j * 5) % WORDS.len()]).collect();
            let off = WORDS[(i + 21) % WORDS.len()];
            let elements: Vec<Element> = on
                .iter()
                .enumerate()
                .map(|(j, l)| element(l, 200 + 150 * j as i32))
                .collect();
            // The missing step sits at a position that changes with i.
            let gap = i % 3;
            let mut steps: Vec<String> = vec![
                format!("tap \"{}\"", on[0]),
                format!("tap \"{}\"", on[1]),
                format!("tap \"{}\"", on[2]),
            ];
            steps[gap] = format!("tap \"{off}\"");
            let trusted: Vec<usize> = (0..3).filter(|&j| j != gap).collect();
            let target = &elements[usize::from(gap == 0)];
            Record {
                example: Example {
                    goal: format!("Open {} in Settings", on[2]),
                    history: vec![],
                    prior: Some(PromptPrior {
                        goal: format!("Open {} in Settings", on[2]),
                        steps,
                    }),
                    elements: elements.clone(),
                    coords: CoordSystem::Abs,
                    width: 1080,
                    height: 2400,
                },
                answer: Answer {
                    tool: ToolAction::Click {
                        coordinate: [target.x, target.y],
                    },
                    decision: Some(Reliability::Partial),
                    trusted,
                },
            }
        })
        .collect();
    let (ex, _) = prepare(&recs[..48], Regime::Sage);
    assert!(
        ex.iter()
            .all(|e| e.trusted.as_ref().is_some_and(|t| t.len() == 3))
    );
    let cfg = TrainConfig {
        epochs: 30,
        ..small()
    };
    let (model, _) = train(&ex, &cfg, |_| {}).unwrap();
    let agent = LearnedAgent::new(std::sync::Arc::new(model));
    let mut right = 0;
    for r in &recs[48..] {
        let parsed = parse_response(&agent.answer(&r.example).unwrap());
        assert_eq!(parsed.reliability, Some(Reliability::Partial));
        right += usize::from(parsed.trusted.as_deref() == Some(r.answer.trusted.as_slice()));
    }
    assert!(
        right >= 14,
        "{right} of 16 held-out PARTIAL answers list the right steps"
    );
}

/// The model reads positions relative to the screenshot: a screen exported at another
/// size (the exports' resized 560x1008 against a 1080x1920 device online) gives the same
/// features, and the answer's point lands on the same element in that screen's pixels.
#[test]
fn features_do_not_depend_on_the_screenshot_size() {
    let r = &records(1)[0];
    let mut small_ex = r.example.clone();
    small_ex.width /= 2;
    small_ex.height /= 2;
    for e in &mut small_ex.elements {
        e.x /= 2;
        e.y /= 2;
    }
    let (a, b) = (
        sage_learn::featurize(&r.example),
        sage_learn::featurize(&small_ex),
    );
    assert_eq!(a.candidates, b.candidates);
    assert_eq!(a.ctx, b.ctx);
    let close = a
        .cand
        .iter()
        .zip(&b.cand)
        .all(|(x, y)| (x - y).abs() < 1e-2);
    assert!(close, "candidate features change with the screenshot size");
}

/// A row whose only name in the list is its resource id (`row settings`, later an
/// obfuscated `d31z`) is still found by the title the list shows inside it: the
/// shown-words features of the candidate that taps it are the same in both versions.
#[test]
fn a_row_is_found_by_its_shown_title_when_its_id_changes() {
    let text = |label: &str, x: i32, y: i32| Element {
        class: "TextView".into(),
        clickable: false,
        x,
        ..element(label, y)
    };
    let screen = |a: &str, b: &str| Example {
        goal: "Open Downloads in Settings".into(),
        history: vec!["tap \"Profile\"".into()],
        prior: Some(PromptPrior {
            goal: "Open Downloads in Settings".into(),
            steps: vec![
                "On the Home screen; tap \"Profile\"; the Profile screen opens".into(),
                "On the Profile screen; tap \"row settings\"; the Settings screen opens".into(),
            ],
        }),
        elements: vec![
            element(a, 400),
            text("Settings", 200, 400),
            element(b, 560),
            text("About", 200, 560),
        ],
        coords: CoordSystem::Abs,
        width: 1080,
        height: 1920,
    };
    // Index 43: all the words shown on the element are in the next step's label.
    let shown = |ex: &Example| {
        let f = sage_learn::featurize(ex);
        f.candidates
            .iter()
            .enumerate()
            .filter(|(_, c)| matches!(c, sage_learn::Candidate::Tap(_)))
            .map(|(r, c)| (c.clone(), f.cand[r * sage_learn::CAND_DIM + 43]))
            .collect::<Vec<_>>()
    };
    let readable = shown(&screen("row settings", "row about"));
    let obfuscated = shown(&screen("d31z", "k2p9"));
    assert_eq!(readable, obfuscated);
    assert_eq!(readable[0], (sage_learn::Candidate::Tap(0), 1.0));
    assert!(readable[1..].iter().all(|(_, v)| *v == 0.0), "{readable:?}");
}
