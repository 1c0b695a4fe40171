//! Exploration throughput and the policy comparison.
//!
//! - `explore/<policy>`: one 600-step run of each policy on a generated app, measured
//!   in steps per second (every device action is a step; dedup, region annotation,
//!   planning and recording included).
//! - Before measuring, prints the comparison table (policies x apps, distinct truth
//!   screens and screens after dedup at 100/300/600 steps) on stderr; the full table
//!   with timing is `sage explore compare --apps N --steps 600`.
//!
//! Run: `cargo bench -p sage-benches --bench explore -- --warm-up-time 1 --measurement-time 3`

use std::hint::black_box;
use std::sync::Arc;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sage_explore::{Policy, SimRunSettings, explore_sim_in_memory, generate};

const STEPS: u64 = 600;
const TABLE_APPS: u64 = 3;

fn table() {
    eprintln!(
        "| app | policy | reachable | truth@100 | truth@300 | truth@600 | uniq@100 | uniq@300 | uniq@600 |"
    );
    eprintln!("|---|---|---|---|---|---|---|---|---|");
    for a in 1..=TABLE_APPS {
        let Ok(app) = generate(a, sage_explore::DEFAULT_SCREENS) else {
            continue;
        };
        let app = Arc::new(app);
        for p in Policy::ALL {
            let s = SimRunSettings::new(p, 1, STEPS);
            let Ok((_, r)) = explore_sim_in_memory(Arc::clone(&app), &s) else {
                continue;
            };
            let t: Vec<String> = r
                .marks
                .iter()
                .map(|m| m.truth_visited.to_string())
                .collect();
            let u: Vec<String> = r
                .marks
                .iter()
                .map(|m| m.unique_screens.to_string())
                .collect();
            eprintln!(
                "| {a} | {p} | {} | {} | {} |",
                r.truth_screens_total,
                t.join(" | "),
                u.join(" | ")
            );
        }
    }
}

fn bench(c: &mut Criterion) {
    table();
    let app = Arc::new(generate(1, sage_explore::DEFAULT_SCREENS).expect("generated app"));
    let mut g = c.benchmark_group("explore");
    g.throughput(Throughput::Elements(STEPS));
    g.sample_size(10);
    for p in Policy::ALL {
        g.bench_function(p.name(), |b| {
            b.iter(|| {
                let s = SimRunSettings::new(p, 1, STEPS);
                let r = explore_sim_in_memory(Arc::clone(&app), &s);
                black_box(r.map_or(0, |(_, r)| r.steps))
            });
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
