//! Integration tests of sage-perturb: the operator invariants of the paper's table on
//! random synthetic graphs and on the real ColorBench graph, determinism, the mixture's
//! frequencies and the `perturbed.jsonl` format.

use std::collections::HashSet;
use std::path::PathBuf;

use proptest::prelude::*;
use sage_graph::UiGraph;
use sage_perturb::{
    DriftOperator, PerturbConfig, PerturbError, PerturbedPrior, Perturber, Reliability, Weights,
    read_perturbed, read_perturbed_from, write_perturbed,
};
use sage_prior::synth::{SynthConfig, synthetic_app};
use sage_prior::{BuildConfig, Prior, XmlDescriber, build_priors, read_colorbench};

fn colorbench() -> Option<UiGraph> {
    let p = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/fixtures/datasets/colorbench/data/graph.json"
    ));
    if !p.is_file() {
        eprintln!(
            "SKIP: ../shared/fixtures/datasets/colorbench not found; real-graph tests skipped"
        );
        return None;
    }
    Some(read_colorbench(&p).expect("ColorBench imports").0)
}

fn priors_of(g: &UiGraph) -> Vec<Prior> {
    build_priors(g, &XmlDescriber, &BuildConfig::default()).unwrap()
}

/// Every invariant of one perturbed record, against its source and the graph.
fn check(perturber: &Perturber<'_>, src: &Prior, r: &PerturbedPrior) {
    let op = r.operator;
    assert_eq!(r.k, op.k());
    assert_eq!(r.label, op.label(), "labels follow the table");
    assert_eq!(&*r.source, src);
    assert_eq!(r.id, format!("{}/t{}", src.id, op.k()));
    let out = &*r.prior;
    let src_edges: Vec<u32> = src.edges().collect();
    let out_edges: Vec<u32> = out.edges().collect();
    assert!(!out.steps.is_empty());
    assert_eq!(out.path, Prior::path_of(&out.steps));
    assert_eq!(out.text, Prior::join_steps(&out.steps));
    for s in &out.steps {
        assert!(
            perturber.is_edge(s.edge, s.from, s.to),
            "step {} is a real edge",
            s.edge
        );
    }
    // Trusted indices point at steps of the original.
    for &t in &r.trusted {
        assert!(t < out.steps.len());
        if op == DriftOperator::Rephrase {
            assert_eq!(
                out.steps[t].edge, src.steps[t].edge,
                "trusted step {t} is the original's edge"
            );
        } else {
            assert!(
                src.steps.contains(&out.steps[t]),
                "trusted step {t} is in the original"
            );
        }
    }
    assert!(r.trusted.windows(2).all(|w| w[0] < w[1]));
    sage_perturb::check_perturbed(r).unwrap();
    match op {
        DriftOperator::Identity => {
            assert_eq!(out, src, "T0 returns its input");
            assert_eq!(r.trusted, (0..src.steps.len()).collect::<Vec<_>>());
        }
        DriftOperator::Rephrase => {
            assert_eq!(out_edges, src_edges, "T1 keeps the edge sequence");
            assert_ne!(out.text, src.text, "T1 changes the text");
            assert_ne!(out.goal, src.goal, "T1 rewords the goal");
            assert_eq!(r.trusted.len(), src.steps.len());
        }
        DriftOperator::SubPathDeletion => {
            assert!(out_edges.len() < src_edges.len(), "proper");
            assert_eq!(out_edges.last(), src_edges.last(), "last step kept");
            let mut it = src_edges.iter();
            assert!(
                out_edges.iter().all(|e| it.any(|s| s == e)),
                "a subsequence"
            );
        }
        DriftOperator::SuffixBranchReplacement => {
            let c = r.trusted.len();
            assert!(c >= 1, "non-empty prefix");
            assert_eq!(r.trusted, (0..c).collect::<Vec<_>>());
            assert_eq!(out.steps[..c], src.steps[..c], "shares the prefix");
            assert!(out.steps.len() > c, "then goes on");
            if c < src.steps.len() {
                assert_ne!(out.steps[c].edge, src.steps[c].edge, "and diverges");
            }
            for w in out.steps.windows(2) {
                assert_eq!(w[0].to, w[1].from, "along connected real edges");
            }
            assert!(r.donor.is_some());
        }
        DriftOperator::IrrelevantInsertion => {
            let kept: Vec<u32> = r.trusted.iter().map(|t| out.steps[*t].edge).collect();
            assert_eq!(
                kept, src_edges,
                "the input is a subsequence, at the trusted positions"
            );
            assert!(out_edges.len() > src_edges.len());
            let own: HashSet<u32> = src_edges.iter().copied().collect();
            assert!(
                out_edges.iter().any(|e| !own.contains(e)),
                "at least one foreign step"
            );
        }
        DriftOperator::OtherGoal => {
            assert_ne!(out.endpoint(), src.endpoint(), "another endpoint");
            assert_ne!(out.goal, src.goal, "another goal");
            let shared = src_edges
                .iter()
                .zip(&out_edges)
                .take_while(|(a, b)| a == b)
                .count();
            assert!(
                shared < src_edges.len().min(out_edges.len()),
                "the donor leaves the original path (neither is a prefix of the other)"
            );
            let (end, donor_end) = (src.endpoint().unwrap(), out.endpoint().unwrap());
            assert!(
                !src.path.contains(&donor_end) && !out.path.contains(&end),
                "neither path visits the other's endpoint"
            );
            assert!(r.trusted.is_empty());
            assert_eq!(r.label, Reliability::Ignore);
        }
    }
}

fn check_all(g: &UiGraph, priors: &[Prior], every: usize, seed: u64) -> [usize; 6] {
    let perturber = Perturber::new(g, priors, PerturbConfig::default()).unwrap();
    let mut applied = [0usize; 6];
    for p in priors.iter().step_by(every.max(1)) {
        for (k, r) in perturber.apply_all(p, seed).into_iter().enumerate() {
            match r {
                Ok(r) => {
                    check(&perturber, p, &r);
                    applied[k] += 1;
                }
                Err(PerturbError::NotApplicable { .. }) => {
                    // Only T2 on one-step priors may be refused on these graphs.
                    assert!(
                        k == 2 && p.steps.len() == 1 || k == 3 || k == 5,
                        "T{k} refused on {}",
                        p.id
                    );
                }
                Err(e) => panic!("{e}"),
            }
        }
    }
    applied
}

#[test]
fn synthetic_graphs_hold_every_operator_invariant() {
    for seed in 0..6 {
        let g = synthetic_app(seed, &SynthConfig::default());
        let priors = priors_of(&g);
        let applied = check_all(&g, &priors, 1, seed);
        assert_eq!(applied[0], priors.len());
        assert_eq!(applied[1], priors.len());
        assert_eq!(applied[4], priors.len());
        assert!(
            applied[3] > priors.len() / 2 && applied[5] > priors.len() / 2,
            "{applied:?}"
        );
    }
}

#[test]
fn colorbench_holds_every_operator_invariant() {
    let Some(g) = colorbench() else { return };
    let priors = priors_of(&g);
    let applied = check_all(&g, &priors, 5, 11);
    eprintln!(
        "ColorBench: applied per operator {applied:?} over {} priors",
        priors.len().div_ceil(5)
    );
    assert!(applied.iter().all(|n| *n > 100), "{applied:?}");
}

#[test]
fn same_seed_same_bytes_other_seed_differs() {
    let g = synthetic_app(9, &SynthConfig::default());
    let priors = priors_of(&g);
    let perturber = Perturber::new(&g, &priors, PerturbConfig::default()).unwrap();
    for op in &DriftOperator::ALL[1..] {
        let mut differs = false;
        for p in &priors {
            let (Ok(a), Ok(b), Ok(c)) = (
                perturber.apply(p, *op, 1),
                perturber.apply(p, *op, 1),
                perturber.apply(p, *op, 2),
            ) else {
                continue;
            };
            assert_eq!(
                serde_json::to_string(&a).unwrap(),
                serde_json::to_string(&b).unwrap()
            );
            differs |= a.prior != c.prior;
        }
        assert!(differs, "{op:?}: another seed changes some output");
    }
    // Independent of iteration order: reversed order gives the same records.
    let w = Weights::default();
    let forward: Vec<_> = priors
        .iter()
        .map(|p| perturber.sample(p, 5, &w).unwrap())
        .collect();
    let mut backward: Vec<_> = priors
        .iter()
        .rev()
        .map(|p| perturber.sample(p, 5, &w).unwrap())
        .collect();
    backward.reverse();
    assert_eq!(forward, backward);
}

#[test]
fn mixture_frequencies_match_the_weights() {
    let g = synthetic_app(
        21,
        &SynthConfig {
            features: 45,
            ..SynthConfig::default()
        },
    );
    let priors = priors_of(&g);
    let perturber = Perturber::new(&g, &priors, PerturbConfig::default()).unwrap();
    // Priors to which all six operators apply, so no weight is redistributed.
    let eligible: Vec<&Prior> = priors
        .iter()
        .filter(|p| perturber.apply_all(p, 0).iter().all(Result::is_ok))
        .collect();
    assert!(eligible.len() > 50, "{}", eligible.len());
    let weights: Weights = "1,2,3,1,2,1".parse().unwrap();
    let expect = weights.normalized();
    let mut counts = [0usize; 6];
    let mut total = 0usize;
    for seed in 0..40u64 {
        for p in &eligible {
            counts[perturber.sample(p, seed, &weights).unwrap().k as usize] += 1;
            total += 1;
        }
    }
    for k in 0..6 {
        let f = counts[k] as f64 / total as f64;
        // Binomial standard error is below 0.006 here; allow 4 of them.
        assert!(
            (f - expect[k]).abs() < 0.025,
            "T{k}: {f:.3} vs {:.3} ({counts:?})",
            expect[k]
        );
    }
    // A zero weight is never drawn.
    let only_t2: Weights = "0,0,1,0,0,0".parse().unwrap();
    for p in &eligible {
        assert_eq!(
            perturber.sample(p, 3, &only_t2).unwrap().operator,
            DriftOperator::SubPathDeletion
        );
    }
}

#[test]
fn inapplicable_operators_are_skipped_by_the_mixture() {
    let g = synthetic_app(4, &SynthConfig::default());
    let priors = priors_of(&g);
    let perturber = Perturber::new(&g, &priors, PerturbConfig::default()).unwrap();
    let one_step = priors
        .iter()
        .find(|p| p.steps.len() == 1)
        .expect("a one-step prior");
    assert!(matches!(
        perturber.apply(one_step, DriftOperator::SubPathDeletion, 0),
        Err(PerturbError::NotApplicable { .. })
    ));
    let w: Weights = "1,0,1,0,0,0".parse().unwrap();
    for seed in 0..20 {
        assert_eq!(
            perturber.sample(one_step, seed, &w).unwrap().operator,
            DriftOperator::Identity
        );
    }
}

#[test]
fn hardness_one_picks_the_closest_other_goal() {
    let g = synthetic_app(8, &SynthConfig::default());
    let priors = priors_of(&g);
    let hard = Perturber::new(
        &g,
        &priors,
        PerturbConfig {
            hardness: 1.0,
            ..PerturbConfig::default()
        },
    )
    .unwrap();
    let easy = Perturber::new(
        &g,
        &priors,
        PerturbConfig {
            hardness: 0.0,
            ..PerturbConfig::default()
        },
    )
    .unwrap();
    let shared =
        |a: &Prior, b: &Prior| a.edges().zip(b.edges()).take_while(|(x, y)| x == y).count();
    let (mut hard_total, mut easy_total) = (0usize, 0usize);
    for p in &priors {
        let (Ok(a), Ok(b)) = (
            hard.apply(p, DriftOperator::OtherGoal, 1),
            easy.apply(p, DriftOperator::OtherGoal, 1),
        ) else {
            continue;
        };
        hard_total += shared(p, &a.prior);
        easy_total += shared(p, &b.prior);
    }
    assert!(
        hard_total > easy_total,
        "hard negatives share longer prefixes: {hard_total} vs {easy_total}"
    );
    assert!(
        Perturber::new(
            &g,
            &priors,
            PerturbConfig {
                hardness: 1.5,
                ..PerturbConfig::default()
            }
        )
        .is_err()
    );
}

#[test]
fn perturbed_jsonl_round_trips_and_rejects_bad_records() {
    let g = synthetic_app(6, &SynthConfig::default());
    let priors = priors_of(&g);
    let perturber = Perturber::new(&g, &priors, PerturbConfig::default()).unwrap();
    let recs: Vec<PerturbedPrior> = priors
        .iter()
        .flat_map(|p| perturber.apply_all(p, 3))
        .filter_map(Result::ok)
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("perturbed.jsonl");
    write_perturbed(&path, &recs).unwrap();
    assert_eq!(read_perturbed(&path).unwrap(), recs);
    let text = std::fs::read_to_string(&path).unwrap();
    let first = text.lines().next().unwrap();
    let bad = first.replace("\"label\":\"FOLLOW\"", "\"label\":\"IGNORE\"");
    let e = read_perturbed_from(bad.as_bytes(), "x.jsonl")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("x.jsonl: line 1: field `label`"), "{e}");
    let bad = first.replace("\"label\":\"FOLLOW\"", "\"label\":\"MAYBE\"");
    let e = read_perturbed_from(bad.as_bytes(), "x.jsonl")
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("x.jsonl: line 1: field `label`") && e.contains("MAYBE"),
        "{e}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn random_graphs_priors_and_seeds_hold_the_invariants(
        app in 0u64..5_000,
        features in 2usize..40,
        cross in 0u32..80,
        pick in any::<prop::sample::Index>(),
        seed in any::<u64>(),
        hardness in 0.0f64..=1.0,
    ) {
        let g = synthetic_app(app, &SynthConfig { features, cross_link_percent: cross, ..SynthConfig::default() });
        let priors = priors_of(&g);
        prop_assume!(!priors.is_empty());
        let perturber = Perturber::new(&g, &priors, PerturbConfig { hardness, ..PerturbConfig::default() }).unwrap();
        let p = &priors[pick.index(priors.len())];
        for r in perturber.apply_all(p, seed) {
            match r {
                Ok(r) => check(&perturber, p, &r),
                Err(PerturbError::NotApplicable { .. }) => {}
                Err(e) => panic!("{e}"),
            }
        }
    }
}
