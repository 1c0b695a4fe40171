//! Prior building and retrieval: enumeration + description throughput, BM25 query
//! throughput, and (printed before the timings) the retrieval-under-rephrasing figures:
//! how often a T1-rephrased goal ranks its prior first on 20 generated apps, strictly,
//! tie-aware and at the goal level (target: >= 90%; see docs/priors.md).
//!
//! `cargo bench -p sage-benches --bench prior -- --warm-up-time 1 --measurement-time 3`

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sage_perturb::{RetrievalReport, RuleRephraser, measure_retrieval};
use sage_prior::synth::{SynthConfig, synthetic_app};
use sage_prior::{BuildConfig, Retriever, RetrieverConfig, XmlDescriber, build_priors};

fn report_retrieval() {
    let rephraser = RuleRephraser::default();
    let (mut with, mut without) = (RetrievalReport::default(), RetrievalReport::default());
    let mut per_app = Vec::new();
    for app in 0..20 {
        let g = synthetic_app(app, &SynthConfig::default());
        let priors = build_priors(&g, &XmlDescriber, &BuildConfig::default()).expect("priors");
        let r = measure_retrieval(&priors, &Retriever::new(&priors), &rephraser, 0, 5);
        with.merge(&r);
        per_app.push(r);
        let plain = Retriever::with_config(
            &priors,
            RetrieverConfig {
                synonyms: false,
                ..RetrieverConfig::default()
            },
        );
        without.merge(&measure_retrieval(&priors, &plain, &rephraser, 0, 5));
    }
    for (name, r) in [("BM25 + synonyms", &with), ("plain BM25", &without)] {
        println!(
            "retrieval under rephrasing, {name}: {} queries ({} goals), top-1 strict {:.1}%, tie-aware {:.1}%, goal-level {:.1}%, MRR {:.3}",
            r.queries,
            r.goals,
            100.0 * r.top1_exact_rate(),
            100.0 * r.top1_tied_rate(),
            100.0 * r.top1_rate(),
            r.mrr
        );
    }
    let n = per_app.len() as f64;
    let mean = |f: fn(&RetrievalReport) -> f64| 100.0 * per_app.iter().map(f).sum::<f64>() / n;
    println!(
        "retrieval under rephrasing, BM25 + synonyms, mean over 20 apps: strict {:.1}%, tie-aware {:.1}%, goal-level {:.1}% (target >= 90%)",
        mean(RetrievalReport::top1_exact_rate),
        mean(RetrievalReport::top1_tied_rate),
        mean(RetrievalReport::top1_rate)
    );
}

fn bench(c: &mut Criterion) {
    report_retrieval();
    let mut graphs = vec![(
        "synthetic",
        synthetic_app(
            1,
            &SynthConfig {
                features: 60,
                ..SynthConfig::default()
            },
        ),
    )];
    let cb = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/fixtures/datasets/colorbench/data/graph.json"
    ));
    match sage_prior::read_colorbench(&cb) {
        Ok((g, _)) => graphs.push(("colorbench", g)),
        Err(_) => {
            eprintln!("SKIP: ColorBench graph not found; benchmarking the synthetic graph only");
        }
    }
    for (name, g) in &graphs {
        let priors = build_priors(g, &XmlDescriber, &BuildConfig::default()).expect("priors");
        let mut group = c.benchmark_group(format!("prior/{name}"));
        group.throughput(Throughput::Elements(priors.len() as u64));
        group.bench_function("build_priors", |b| {
            b.iter(|| black_box(build_priors(g, &XmlDescriber, &BuildConfig::default())));
        });
        let retriever = Retriever::new(&priors);
        group.bench_function("retrieve_top5_all_goals", |b| {
            b.iter(|| {
                for p in &priors {
                    black_box(retriever.search(&p.goal, 5));
                }
            });
        });
        group.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
