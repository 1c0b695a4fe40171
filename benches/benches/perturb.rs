//! Throughput of the drift operators: perturbed priors per second on one core, for the
//! mixture D_Pi and for each operator T0..T5 (target: >= 200,000 per second).
//!
//! Each group runs twice: `perturb-cpu/...` measures the benchmark thread's own CPU time,
//! which is what "on one core" means and stays true on a loaded machine;
//! `perturb-wall/...` is criterion's usual wall-clock time.
//!
//! `cargo bench -p sage-benches --bench perturb -- --warm-up-time 1 --measurement-time 3`

use std::hint::black_box;
use std::path::PathBuf;

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sage_graph::UiGraph;
use sage_perturb::{DriftOperator, PerturbConfig, Perturber, Weights};
use sage_prior::synth::{SynthConfig, synthetic_app};
use sage_prior::{BuildConfig, Prior, XmlDescriber, build_priors};

/// CPU time of the calling thread (`CLOCK_THREAD_CPUTIME_ID` through `cpu-time`), in
/// nanoseconds.
#[derive(Debug)]
struct ThreadCpuTime;

impl ThreadCpuTime {
    fn now_ns() -> f64 {
        cpu_time::ThreadTime::now().as_duration().as_nanos() as f64
    }
}

impl Measurement for ThreadCpuTime {
    type Intermediate = f64;
    type Value = f64;

    fn start(&self) -> f64 {
        Self::now_ns()
    }
    fn end(&self, start: f64) -> f64 {
        Self::now_ns() - start
    }
    fn add(&self, a: &f64, b: &f64) -> f64 {
        a + b
    }
    fn zero(&self) -> f64 {
        0.0
    }
    fn to_f64(&self, v: &f64) -> f64 {
        *v
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &NanosFormatter
    }
}

/// Formats nanoseconds (of CPU time) like criterion's wall-time formatter.
struct NanosFormatter;

impl ValueFormatter for NanosFormatter {
    fn scale_values(&self, typical: f64, values: &mut [f64]) -> &'static str {
        let (div, unit) = if typical < 1e3 {
            (1.0, "ns")
        } else if typical < 1e6 {
            (1e3, "µs")
        } else if typical < 1e9 {
            (1e6, "ms")
        } else {
            (1e9, "s")
        };
        for v in values {
            *v /= div;
        }
        unit
    }

    fn scale_throughputs(
        &self,
        typical: f64,
        throughput: &Throughput,
        values: &mut [f64],
    ) -> &'static str {
        let per_iter = match *throughput {
            Throughput::Elements(n)
            | Throughput::Bytes(n)
            | Throughput::BytesDecimal(n)
            | Throughput::Bits(n) => n as f64,
            Throughput::ElementsAndBytes { elements, .. } => elements as f64,
        };
        let rate = per_iter * 1e9 / typical;
        let (div, unit) = if rate < 1e3 {
            (1.0, " elem/s")
        } else if rate < 1e6 {
            (1e3, "Kelem/s")
        } else {
            (1e6, "Melem/s")
        };
        for v in values {
            *v = per_iter * 1e9 / *v / div;
        }
        unit
    }

    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

fn graphs() -> Vec<(String, UiGraph)> {
    let mut out = vec![(
        "synthetic".to_string(),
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
        Ok((g, _)) => out.push(("colorbench".to_string(), g)),
        Err(_) => {
            eprintln!("SKIP: ColorBench graph not found; benchmarking the synthetic graph only");
        }
    }
    out
}

fn bench_with<M: Measurement>(c: &mut Criterion<M>, clock: &str) {
    for (name, graph) in graphs() {
        let priors: Vec<Prior> =
            build_priors(&graph, &XmlDescriber, &BuildConfig::default()).expect("priors");
        let perturber =
            Perturber::new(&graph, &priors, PerturbConfig::default()).expect("perturber");
        let weights = Weights::default();
        let steps: usize = priors.iter().map(|p| p.steps.len()).sum();
        eprintln!(
            "{name}: {} priors, mean {:.2} steps",
            priors.len(),
            steps as f64 / priors.len().max(1) as f64
        );
        let mut group = c.benchmark_group(format!("perturb-{clock}/{name}"));
        group.throughput(Throughput::Elements(priors.len() as u64));
        group.bench_function("mixture", |b| {
            let mut seed = 0u64;
            b.iter(|| {
                seed += 1;
                for p in &priors {
                    let _ = black_box(perturber.sample(p, seed, &weights));
                }
            });
        });
        for op in DriftOperator::ALL {
            group.bench_function(format!("t{}", op.k()), |b| {
                let mut seed = 0u64;
                b.iter(|| {
                    seed += 1;
                    for p in &priors {
                        let _ = black_box(perturber.apply(p, op, seed));
                    }
                });
            });
        }
        group.finish();
    }
}

fn cpu(c: &mut Criterion<ThreadCpuTime>) {
    bench_with(c, "cpu");
}

fn wall(c: &mut Criterion) {
    bench_with(c, "wall");
}

criterion_group! {
    name = cpu_benches;
    config = Criterion::default().with_measurement(ThreadCpuTime);
    targets = cpu
}
criterion_group!(wall_benches, wall);
criterion_main!(cpu_benches, wall_benches);
