//! The pipeline after exploration (priors, perturbation, dataset, offline scoring) on
//! degenerate graphs: each stage gives a working result or says what the graph lacks.

use std::fmt::Write as _;

use sage_eval::{
    BootstrapConfig, CoordSystem, DatasetBuilder, DatasetConfig, ExportFormat, MatcherPreset,
    OfflineReport, PromptVariant, ReferenceAgent, SplitBy, TemplateTeacher, read_test_samples,
    run_agent, score, write_dataset,
};
use sage_graph::{Action, Screen, ScreenId, ScreenNode, Target, Transition, UiGraph};
use sage_perturb::{DriftOperator, PerturbConfig, PerturbError, Perturber};
use sage_prior::{BuildConfig, XmlDescriber, build_priors, why_no_priors};

const APP: &str = "com.example.small";

fn node(pkg: &str, title: &str, buttons: &[(&str, &str)]) -> ScreenNode {
    let mut xml = format!(
        "<hierarchy rotation=\"0\"><node class=\"android.widget.FrameLayout\" package=\"{pkg}\" \
         resource-id=\"\" bounds=\"[0,0][1080,1920]\"><node class=\"android.widget.TextView\" \
         text=\"{title}\" package=\"{pkg}\" resource-id=\"{pkg}:id/title\" bounds=\"[0,0][1080,150]\"/>"
    );
    for (i, (id, b)) in buttons.iter().enumerate() {
        let top = 200 + i as i32 * 200;
        let _ = write!(
            xml,
            "<node class=\"android.widget.Button\" text=\"{b}\" clickable=\"true\" package=\"{pkg}\" \
             resource-id=\"{pkg}:id/{id}\" bounds=\"[100,{top}][980,{}]\"/>",
            top + 150
        );
    }
    xml.push_str("</node></hierarchy>");
    ScreenNode::new(Screen::parse(&xml, "<test>").unwrap(), None, None)
}

fn edge(action: Action) -> Transition {
    Transition {
        action,
        region: None,
        seen: 1,
        executed: true,
        verified: true,
    }
}

fn tap(g: &UiGraph, on: ScreenId, label: &str) -> Action {
    let s = &g.screen(on).unwrap().screen;
    let n = s.nodes.iter().find(|n| n.text == label).unwrap();
    Action::Tap {
        target: Target::of(s, n),
    }
}

/// A hub and `leaves` screens one tap away (every path has one step); with `promo`, the
/// first leaf was reached through a promo overlay dismissed by BACK.
fn star(leaves: usize, promo: bool) -> UiGraph {
    let mut g = UiGraph::new(APP);
    let names: Vec<String> = (0..leaves).map(|i| format!("Feature {i}")).collect();
    let buttons: Vec<(String, String)> = names
        .iter()
        .enumerate()
        .map(|(i, n)| (format!("b{i}"), n.clone()))
        .collect();
    let refs: Vec<(&str, &str)> = buttons
        .iter()
        .map(|(a, b)| (a.as_str(), b.as_str()))
        .collect();
    let hub = g.add_screen(node(APP, "Home", &refs));
    let offer = promo.then(|| {
        g.add_screen(node(
            APP,
            "Limited offer",
            &[("promo_cta", "Get offer"), ("promo_dismiss", "No thanks")],
        ))
    });
    for (i, name) in names.iter().enumerate() {
        let leaf = g.add_screen(node(APP, name, &[("ok", "Save"), ("x", "Reset")]));
        let a = tap(&g, hub, name);
        match offer {
            Some(p) if i == 0 => {
                g.add_transition(hub, p, edge(a));
                g.add_transition(p, leaf, edge(Action::Back));
            }
            _ => {
                g.add_transition(hub, leaf, edge(a));
            }
        }
        g.add_transition(leaf, hub, edge(Action::Back));
    }
    g
}

/// Priors, the six operators, both dataset formats and the reference agents' offline
/// scores on `g`; returns (priors, perturbed, samples, reasons T2 gave).
fn pipeline(g: &UiGraph) -> (usize, usize, usize, Vec<String>) {
    let priors = build_priors(g, &XmlDescriber, &BuildConfig::default()).expect("priors");
    assert!(!priors.is_empty(), "{}", why_no_priors(g));
    let perturber = Perturber::new(g, &priors, PerturbConfig::default()).expect("perturber");
    let mut perturbed = Vec::new();
    let mut t2 = Vec::new();
    for p in &priors {
        for (op, r) in DriftOperator::ALL.iter().zip(perturber.apply_all(p, 7)) {
            match r {
                Ok(pp) => perturbed.push(pp),
                Err(PerturbError::NotApplicable { reason, .. }) => {
                    if *op == DriftOperator::SubPathDeletion {
                        t2.push(reason);
                    }
                }
                Err(e) => panic!("{e}"),
            }
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let mut samples = 0;
    for format in [ExportFormat::Sharegpt, ExportFormat::Swift] {
        let config = DatasetConfig {
            variant: PromptVariant::FullCot,
            format,
            coords: CoordSystem::Abs,
            test_fraction: 0.3,
            seed: 7,
            split_by: SplitBy::Task,
            weights: [1.0; 6],
            max_pixels: None,
            tool_format: sage_eval::ToolFormat::Text,
        };
        let mut builder = DatasetBuilder::new(config);
        builder.add_graph(g, dir.path());
        builder.add_perturbed(perturbed.clone()).expect("records");
        let ds = builder.build().expect("dataset");
        let out = dir.path().join(format.as_str());
        let st = write_dataset(&ds, &out, &TemplateTeacher).expect("written");
        samples = st.train.samples + st.test.samples;
        if format == ExportFormat::Sharegpt {
            let test = read_test_samples(&out.join("test_samples.jsonl")).expect("test samples");
            for agent in ReferenceAgent::ALL {
                let mut a = agent.build(&test);
                let preds = run_agent(a.as_mut(), &test, &out, |_| {}).expect("predictions");
                let scored = score(&test, &preds, MatcherPreset::AndroidControl).expect("scored");
                let boot = BootstrapConfig {
                    b: 20,
                    seed: 7,
                    ..BootstrapConfig::default()
                };
                let _ = OfflineReport::new(agent.as_str(), &scored, &boot);
            }
        }
    }
    (priors.len(), perturbed.len(), samples, t2)
}

#[test]
fn a_graph_whose_every_path_has_one_step_still_goes_through() {
    let (priors, perturbed, samples, t2) = pipeline(&star(4, false));
    assert_eq!(priors, 4);
    // T2 has nothing to delete in a one-step prior, and says so; the other five apply.
    assert_eq!(t2.len(), 4, "{t2:?}");
    assert!(t2.iter().all(|r| r.contains("one-step prior")), "{t2:?}");
    assert!(perturbed >= 4 * 4, "{perturbed}");
    assert!(samples > 0);
}

#[test]
fn a_graph_with_one_prior_goes_through() {
    let (priors, perturbed, samples, _) = pipeline(&star(1, false));
    assert_eq!(priors, 1);
    assert!(perturbed >= 2, "{perturbed}");
    assert!(samples >= 2, "{samples}");
}

#[test]
fn a_step_through_a_promo_becomes_samples_of_the_screens_around_it() {
    // The dataset builder checks the step's edge against its first overlay and the
    // recorded dismissal against its target.
    let g = star(3, true);
    let (priors, _, samples, _) = pipeline(&g);
    assert_eq!(priors, 3);
    assert!(samples > 0);
}

#[test]
fn a_graph_with_one_screen_says_what_it_lacks() {
    let mut g = UiGraph::new(APP);
    g.add_screen(node(APP, "Home", &[("a", "Search"), ("b", "Library")]));
    assert!(
        build_priors(&g, &XmlDescriber, &BuildConfig::default())
            .unwrap()
            .is_empty()
    );
    let why = why_no_priors(&g);
    assert!(why.contains("one screen"), "{why}");
}

#[test]
fn an_app_with_no_drift_changes_is_evaluated_online_as_it_is() {
    use std::sync::Arc;

    use sage_eval::{OnlineConfig, evaluate_online};
    use sage_explore::{
        DriftSettings, Policy, SimRunSettings, drift, explore_sim_in_memory, generate,
    };

    let v1 = Arc::new(generate(3, 40).unwrap());
    let none = DriftSettings {
        renames: 0,
        moves: 0,
        added_steps: 0,
        removed_steps: 0,
        detours: 0,
        reobfuscate: false,
    };
    let (v2, log) = drift(&v1, 1, &none).unwrap();
    assert!(log.changes.is_empty(), "{:?}", log.changes);
    let v2 = Arc::new(v2);
    let settings = SimRunSettings::new(Policy::Sage, 1, 200);
    let (ex, _) = explore_sim_in_memory(Arc::clone(&v1), &settings).unwrap();
    let graph = ex.session().graph.clone();
    let priors = build_priors(&graph, &XmlDescriber, &BuildConfig::default()).unwrap();
    assert!(!priors.is_empty(), "{}", why_no_priors(&graph));
    let perturber = Perturber::new(&graph, &priors, PerturbConfig::default()).unwrap();
    let cfg = OnlineConfig {
        tasks: 4,
        step_limit: 12,
        seed: 3,
        bootstrap: BootstrapConfig {
            b: 50,
            ..Default::default()
        },
    };
    let setup = sage_eval::OnlineSetup {
        app_v2: &v2,
        graph_v1: &graph,
        priors: &priors,
        perturber: &perturber,
        describer: &XmlDescriber,
    };
    let report = evaluate_online(
        &setup,
        &mut || ReferenceAgent::BlindFollow.build(&[]),
        &cfg,
        |_, _| {},
    )
    .unwrap();
    assert!(!report.tasks.is_empty());
    // On an unchanged app the identity prior leads a follower to its target.
    let identity = report.success.get("correct").copied().unwrap_or(0.0);
    assert!(identity > 0.0, "{:?}", report.success);
}
