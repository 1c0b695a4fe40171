//! Integration tests of sage-prior: enumeration invariants on random and real graphs,
//! the describer, JSONL round trips and the retriever.

use std::collections::{HashMap, HashSet};
use std::path::PathBuf;
use std::sync::Arc;

use proptest::prelude::*;
use sage_explore::{
    DEFAULT_SCREENS, Policy, Section, SimApp, SimRunSettings, TextContent, explore_sim_in_memory,
    generate,
};
use sage_graph::{Action, Region, ScreenId, UiGraph};
use sage_prior::synth::{SynthConfig, synthetic_app};
use sage_prior::{
    BuildConfig, EnumerateConfig, Prior, Retriever, XmlDescriber, build_priors, enumerate_paths,
    read_colorbench, read_priors, read_priors_from, write_priors,
};

fn fixtures() -> Option<PathBuf> {
    let p = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/fixtures"
    ));
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("SKIP: ../shared/fixtures not found; real-data tests skipped");
        None
    }
}

fn colorbench() -> Option<UiGraph> {
    let p = fixtures()?.join("datasets/colorbench/data/graph.json");
    let (g, stats) = read_colorbench(&p).expect("ColorBench graph imports");
    assert_eq!(stats.screens, 1987);
    Some(g)
}

/// The invariants every enumerated path must satisfy.
fn check_paths(g: &UiGraph, cfg: &EnumerateConfig) -> usize {
    let paths = enumerate_paths(g, cfg).unwrap();
    let pg = g.petgraph();
    let mut per_end: HashMap<ScreenId, usize> = HashMap::new();
    let mut seen = HashSet::new();
    for p in &paths {
        assert!(!p.edges.is_empty());
        assert!(p.edges.len() <= cfg.max_len, "bounded length");
        assert_eq!(p.screens.len(), p.edges.len() + 1);
        assert_eq!(Some(p.screens[0]), g.root, "starts at the entry screen");
        let uniq: HashSet<_> = p.screens.iter().collect();
        assert_eq!(uniq.len(), p.screens.len(), "no cycles");
        for (i, e) in p.edges.iter().enumerate() {
            let idx = petgraph::graph::EdgeIndex::new(*e as usize);
            let (a, b) = pg.edge_endpoints(idx).expect("a real edge");
            assert_eq!(
                (a.index() as u32, b.index() as u32),
                (p.screens[i].0, p.screens[i + 1].0)
            );
            let t = &pg[idx];
            assert_ne!(t.region, Some(Region::Distraction), "no distraction edges");
            assert!(!matches!(t.action, Action::Back | Action::Home));
        }
        for s in &p.screens {
            assert!(!sage_prior::is_foreign(g, *s) && !sage_prior::is_dead_end(g, *s));
        }
        // No detours: no screen reaches a later one of the path, past the next, by a
        // forward edge.
        for (i, a) in p.screens.iter().enumerate() {
            for b in p.screens.iter().skip(i + 2) {
                assert!(
                    !g.outgoing(*a)
                        .into_iter()
                        .any(|(to, t)| to == *b && sage_prior::is_forward_edge(g, *a, to, t)),
                    "path {:?} has a shortcut {a:?} -> {b:?}",
                    p.screens
                );
            }
        }
        assert!(
            seen.insert(p.screens.clone()),
            "deduplicated by screen sequence"
        );
        *per_end.entry(p.screens[p.screens.len() - 1]).or_default() += 1;
    }
    assert!(per_end.values().all(|n| *n <= cfg.paths_per_endpoint));
    paths.len()
}

#[test]
fn synthetic_apps_give_bounded_distinct_paths_with_several_per_endpoint() {
    let cfg = EnumerateConfig::default();
    for seed in 0..10 {
        let g = synthetic_app(seed, &SynthConfig::default());
        let n = check_paths(&g, &cfg);
        assert!(n >= 30, "seed {seed}: only {n} paths");
        let paths = enumerate_paths(&g, &cfg).unwrap();
        let mut per_end: HashMap<ScreenId, usize> = HashMap::new();
        for p in &paths {
            *per_end.entry(*p.screens.last().unwrap()).or_default() += 1;
        }
        assert!(
            per_end.values().any(|n| *n >= 2),
            "seed {seed}: some endpoint has several paths"
        );
        // The ad's store screen is never reached.
        let store = g
            .screens()
            .find(|(_, n)| n.package == "com.android.vending")
            .map(|(id, _)| id)
            .unwrap();
        assert!(paths.iter().all(|p| !p.screens.contains(&store)));
    }
}

#[test]
fn max_len_bounds_paths() {
    let g = synthetic_app(
        1,
        &SynthConfig {
            features: 60,
            ..SynthConfig::default()
        },
    );
    for l in 1..5 {
        let cfg = EnumerateConfig {
            max_len: l,
            ..EnumerateConfig::default()
        };
        check_paths(&g, &cfg);
    }
    assert!(
        enumerate_paths(
            &g,
            &EnumerateConfig {
                max_len: 0,
                ..EnumerateConfig::default()
            }
        )
        .is_err()
    );
}

#[test]
fn describer_names_screens_from_toolbar_and_goals_from_endpoints() {
    let g = synthetic_app(2, &SynthConfig::default());
    let priors = build_priors(&g, &XmlDescriber, &BuildConfig::default()).unwrap();
    for p in &priors {
        let last = p.steps.last().unwrap();
        assert!(last.post.ends_with("opens"), "{}", last.post);
        assert!(p.goal.starts_with("Open "), "{}", p.goal);
        for s in &p.steps {
            assert!(s.pre.starts_with("On the "));
            assert!(s.act.starts_with("tap \""), "{}", s.act);
        }
        assert_eq!(p.path, Prior::path_of(&p.steps));
        assert_eq!(p.text.lines().count(), p.steps.len());
    }
    let first = &priors[0];
    let root_title =
        sage_prior::XmlDescriber::toolbar_title(&g.screen(g.root.unwrap()).unwrap().screen)
            .unwrap();
    assert!(first.steps[0].pre.contains(&root_title));
}

/// Short resource-ids whose texts the simulator changes between visits or between
/// the items of a list (the truth, read from the app model): feed cards and their ads,
/// counters, clocks and the item content of detail pages.
fn dynamic_ids(app: &SimApp) -> HashSet<String> {
    let mut ids = HashSet::new();
    for screen in &app.screens {
        for section in &screen.sections {
            match section {
                Section::List {
                    item,
                    feed: true,
                    ads_every,
                    ..
                } => {
                    ids.insert(item.id.clone());
                    if *ads_every > 0 {
                        ids.insert("ad_card".to_string());
                    }
                }
                Section::Text { id, content, .. } if *content != TextContent::Static => {
                    ids.insert(id.clone());
                    if *content == TextContent::Item {
                        ids.insert("detail_header".to_string());
                    }
                }
                _ => {}
            }
        }
    }
    ids
}

/// Every text shown under a node with one of `ids` on the screens of `graph`.
fn texts_under(graph: &UiGraph, ids: &HashSet<String>) -> HashSet<String> {
    let mut out = HashSet::new();
    for (_, node) in graph.screens() {
        let screen = &node.screen;
        for (i, n) in screen.nodes.iter().enumerate() {
            let short = n.resource_id.rsplit('/').next().unwrap_or("");
            if !ids.contains(short) {
                continue;
            }
            let mut stack = vec![i];
            while let Some(j) = stack.pop() {
                let m = &screen.nodes[j];
                let t = m.text.trim();
                if t.chars().count() >= 4 {
                    out.insert(t.to_string());
                }
                stack.extend(m.children.iter().map(|c| *c as usize));
            }
        }
    }
    out
}

#[test]
fn goals_on_explored_simulated_apps_never_name_dynamic_content() {
    for seed in 1..=3 {
        let app = Arc::new(generate(seed, DEFAULT_SCREENS).unwrap());
        let settings = SimRunSettings::new(Policy::Sage, 1, 600);
        let (explorer, _) = explore_sim_in_memory(Arc::clone(&app), &settings).unwrap();
        let graph = &explorer.session().graph;
        let dynamic = texts_under(graph, &dynamic_ids(&app));
        assert!(
            dynamic.len() >= 10,
            "app {seed}: the explored screens show feed items and counters ({dynamic:?})"
        );
        let priors = build_priors(graph, &XmlDescriber, &BuildConfig::default()).unwrap();
        assert!(priors.len() >= 50, "app {seed}: {} priors", priors.len());
        assert_eq!(
            priors,
            build_priors(graph, &XmlDescriber, &BuildConfig::default()).unwrap(),
            "deterministic"
        );
        // A goal through a detail template still names it (its toolbar title).
        assert!(
            priors.iter().any(|p| {
                let end = p.steps.last().unwrap();
                let t = graph.petgraph()[petgraph::graph::EdgeIndex::new(end.edge as usize)].region;
                t == Some(Region::Homogeneous)
            }),
            "app {seed}: some prior ends on a list item"
        );
        for p in &priors {
            for d in &dynamic {
                assert!(
                    !p.goal.contains(d.as_str()),
                    "app {seed}: goal {:?} of {} names the dynamic text {d:?}",
                    p.goal,
                    p.id
                );
            }
            for step in &p.steps {
                for d in &dynamic {
                    assert!(
                        !step.pre.contains(d.as_str()) && !step.post.contains(d.as_str()),
                        "app {seed}: screen name in {:?} / {:?} of {} is the dynamic text {d:?}",
                        step.pre,
                        step.post,
                        p.id
                    );
                }
            }
        }
    }
}

#[test]
fn jsonl_round_trip_is_byte_identical_and_deterministic() {
    let g = synthetic_app(5, &SynthConfig::default());
    let cfg = BuildConfig {
        graph_name: "synth5".into(),
        ..BuildConfig::default()
    };
    let a = build_priors(&g, &XmlDescriber, &cfg).unwrap();
    let b = build_priors(&g, &XmlDescriber, &cfg).unwrap();
    assert_eq!(a, b);
    let dir = tempfile::tempdir().unwrap();
    let p1 = dir.path().join("a.jsonl");
    let p2 = dir.path().join("b.jsonl");
    write_priors(&p1, &a).unwrap();
    let back = read_priors(&p1).unwrap();
    assert_eq!(back, a);
    write_priors(&p2, &back).unwrap();
    assert_eq!(std::fs::read(&p1).unwrap(), std::fs::read(&p2).unwrap());
    let e = read_priors(&dir.path().join("missing.jsonl"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.jsonl"), "{e}");
    let text = std::fs::read_to_string(&p1).unwrap();
    let broken = text.replacen("\"goal\":", "\"goal\":7,\"x\":", 1);
    let e = read_priors_from(broken.as_bytes(), "b.jsonl")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("b.jsonl: line 1: field `goal`"), "{e}");
}

#[test]
fn retriever_finds_each_prior_by_its_goal() {
    let g = synthetic_app(7, &SynthConfig::default());
    let priors = build_priors(&g, &XmlDescriber, &BuildConfig::default()).unwrap();
    let r = Retriever::new(&priors);
    let mut first = 0;
    for p in &priors {
        let hits = r.search(&p.goal, 3);
        assert!(hits.len() <= 3);
        assert!(hits.windows(2).all(|w| w[0].score >= w[1].score));
        if hits.first().is_some_and(|h| priors[h.index].goal == p.goal) {
            first += 1;
        }
    }
    assert_eq!(
        first,
        priors.len(),
        "the exact goal always ranks a prior of that goal first"
    );
}

#[test]
fn colorbench_paths_hold_the_invariants_at_scale() {
    let Some(g) = colorbench() else { return };
    let cfg = EnumerateConfig::default();
    let n = check_paths(&g, &cfg);
    eprintln!("ColorBench: {n} paths from {} screens", g.screen_count());
    assert!(n > 1000, "{n}");
    let priors = build_priors(&g, &XmlDescriber, &BuildConfig::default()).unwrap();
    assert_eq!(priors.len(), n);
    let ids: HashSet<_> = priors.iter().map(|p| &p.id).collect();
    assert_eq!(ids.len(), priors.len(), "unique ids");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn random_synthetic_graphs_hold_the_invariants(
        seed in 0u64..10_000,
        tabs in 2usize..6,
        features in 1usize..50,
        cross in 0u32..80,
        max_len in 1usize..9,
        k in 1usize..5,
    ) {
        let g = synthetic_app(seed, &SynthConfig { tabs, features, cross_link_percent: cross });
        let cfg = EnumerateConfig { max_len, paths_per_endpoint: k, ..EnumerateConfig::default() };
        check_paths(&g, &cfg);
    }
}
