//! sage-graph benchmarks: XML -> control paths for a 300-node dump (full parser and the
//! fast scanner of `sage graph dedup`), and the dedup index
//! insert at 1e5 screens. Real dumps from `../shared/fixtures/dumps` are used when present,
//! else the project's `sage-graph/testdata/dumps`.
//!
//! The other figures of docs/graph.md come from commands that print them:
//! `sage graph bench-index` (insert percentiles and peak RSS at 1e5) and
//! `benches/python/compare_dedup.sh` (`sage graph dedup` vs plain Python on 10,000 dumps).

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sage_graph::corpus::{VariantSource, grow_to};
use sage_graph::{ControlPathSet, DEFAULT_TAU_XML, DedupIndex, PathScanner, Screen, ScreenId};

fn dump_dir() -> PathBuf {
    let real = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/fixtures/dumps"
    ));
    if real.is_dir() {
        real
    } else {
        eprintln!(
            "note: {} is absent; benchmarking the project's own dumps",
            real.display()
        );
        PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../sage-graph/testdata/dumps"
        ))
    }
}

fn screens(dir: &Path) -> Vec<Screen> {
    let mut files = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "xml" || x == "uix") {
                files.push(p);
            }
        }
    }
    files.sort();
    files
        .iter()
        .filter_map(|p| Screen::parse_file(p).ok())
        .collect()
}

fn bench_parse(c: &mut Criterion) {
    let all = screens(&dump_dir());
    // The largest real dump, grown to 300 nodes of distinct rows.
    let Some(big) = all.iter().max_by_key(|s| s.nodes.len()) else {
        return;
    };
    let mut s = big.clone();
    while s.nodes.len() < 300 {
        s = grow_to(&s, s.control_paths().len() + 20);
    }
    let xml = s.to_xml();
    let mut g = c.benchmark_group("parse");
    g.throughput(Throughput::Bytes(xml.len() as u64));
    g.bench_function(
        format!("xml_to_control_paths_{}_nodes", s.nodes.len()),
        |b| {
            b.iter(|| {
                let screen = Screen::parse(black_box(&xml), "bench").unwrap_or_default();
                black_box(screen.control_paths())
            });
        },
    );
    // The scanner `sage graph dedup` uses: bytes -> (package, P(s)), buffers reused.
    let bytes = xml.as_bytes();
    let mut scanner = PathScanner::new();
    assert_eq!(
        scanner.scan(bytes, "bench").ok().map(|r| r.1),
        Some(s.control_paths()),
        "the fast scan must agree with the full parser"
    );
    g.bench_function(
        format!("fast_scan_control_paths_{}_nodes", s.nodes.len()),
        |b| {
            b.iter(|| black_box(scanner.scan(black_box(bytes), "bench").ok()));
        },
    );
    // The same on this thread's CPU clock: what one core does, whatever the load.
    g.bench_function(
        format!("fast_scan_control_paths_{}_nodes_cpu_time", s.nodes.len()),
        |b| {
            b.iter_custom(|iters| {
                let t = cpu_time::ThreadTime::now();
                for _ in 0..iters {
                    black_box(scanner.scan(black_box(bytes), "bench").ok());
                }
                t.elapsed()
            });
        },
    );
    g.finish();
}

fn bench_index(c: &mut Criterion) {
    let all = screens(&dump_dir());
    let Some(src) = VariantSource::new(&all, DEFAULT_TAU_XML, 300, 0.2) else {
        return;
    };
    const N: usize = 100_000;
    let sets = |from: usize, to: usize| -> Vec<ControlPathSet> {
        (from..to)
            .map(|k| src.screen(k as u64).control_paths())
            .collect()
    };
    let mut index = DedupIndex::new(DEFAULT_TAU_XML);
    for (k, s) in sets(0, N).iter().enumerate() {
        index.insert_or_match(ScreenId(k as u32), s);
    }
    // Freeze the token order at 1e5 (the next automatic re-freeze is at 2e5, out of
    // reach of the timed inserts).
    index.refreeze();
    // Every timed call inserts a screen the index has never seen (made before the timed
    // calls): a repeat would only match. The index grows as the bench runs, so
    // this group runs briefly (a few thousand calls: the index stays near 1e5 screens,
    // far from the re-freeze at 2e5). Criterion reports the mean, which also
    // holds the rare calls that grow a shard of the token map; `sage graph bench-index`
    // prints the percentiles.
    let mut next = 0usize;
    let mut g = c.benchmark_group("dedup_index");
    g.throughput(Throughput::Elements(1))
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(1));
    g.bench_function("insert_or_match_300_paths_into_1e5", |b| {
        b.iter_custom(|iters| {
            // Made on another thread, so that freeing the variants' parse trees does not
            // leave this thread's allocator with work the timed calls would pay for.
            let from = next;
            let batch: Vec<ControlPathSet> = std::thread::scope(|sc| {
                sc.spawn(|| {
                    (from..from + iters as usize)
                        .map(|k| src.screen((N + k) as u64).control_paths())
                        .collect()
                })
                .join()
                .expect("variant generation")
            });
            let mut total = Duration::ZERO;
            for s in &batch {
                let t = Instant::now();
                black_box(index.insert_or_match(ScreenId((N + next) as u32), s));
                total += t.elapsed();
                next += 1;
            }
            total
        });
    });
    g.finish();
    eprintln!(
        "dedup_index: {} screens indexed after the insert bench",
        index.len()
    );
    let mut g = c.benchmark_group("dedup_index");
    // Query only (a recapture of an indexed screen: found, nothing inserted).
    let known = sets(N / 2, N / 2 + 1000);
    g.bench_function("match_known_300_paths_in_1e5", |b| {
        let mut k = 0usize;
        b.iter(|| {
            k += 1;
            black_box(index.best(&known[k % known.len()]))
        });
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench_parse, bench_index
}
criterion_main!(benches);
