//! The cost of hostile input: how long the readers take on inputs built to be expensive.
//! These are figures of docs/reliability.md, not speed targets.
//!
//! - `parse_response` on a response of N unbalanced `{` (a model stuck repeating a brace),
//!   and of N/2 `{"` (braces that alternate inside and outside strings): the brace
//!   matcher is one pass, so this grows with N (it grew with N squared before);
//! - `Screen::parse` on 1,000,000 nested elements (rejected by the depth limit) and on the
//!   same nesting hidden behind closing tags in comments (rejected by the tree walk).

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sage_eval::parse_response;
use sage_graph::Screen;

fn braces(c: &mut Criterion) {
    let mut g = c.benchmark_group("parse_response/unbalanced_braces");
    g.sample_size(10);
    for n in [2_500usize, 5_000, 10_000, 20_000, 1_000_000] {
        let text = "{".repeat(n);
        g.throughput(Throughput::Bytes(n as u64));
        g.bench_function(format!("{n}"), |b| {
            b.iter(|| black_box(parse_response(black_box(&text))));
        });
    }
    g.finish();
    let mut g = c.benchmark_group("parse_response/braces_and_quotes");
    g.sample_size(10);
    let n = 1_000_000usize;
    let text = "{\"".repeat(n / 2);
    g.throughput(Throughput::Bytes(n as u64));
    g.bench_function(format!("{n}"), |b| {
        b.iter(|| black_box(parse_response(black_box(&text))));
    });
    g.finish();
}

fn deep_xml(c: &mut Criterion) {
    let mut g = c.benchmark_group("parse_xml/hostile_nesting");
    g.sample_size(10);
    let depth = 1_000_000;
    let plain = format!(
        "<hierarchy>{}{}</hierarchy>",
        "<node>".repeat(depth),
        "</node>".repeat(depth)
    );
    g.throughput(Throughput::Bytes(plain.len() as u64));
    g.bench_function("1e6_deep", |b| {
        b.iter(|| black_box(Screen::parse(black_box(&plain), "<bench>").is_err()));
    });
    let round = format!("{}<!--{}-->", "<node>".repeat(8), "</node>".repeat(8));
    let rounds = 12_500;
    let hidden = format!(
        "<hierarchy>{}{}</hierarchy>",
        round.repeat(rounds),
        "</node>".repeat(8 * rounds)
    );
    g.throughput(Throughput::Bytes(hidden.len() as u64));
    g.bench_function("1e5_deep_hidden_in_comments", |b| {
        b.iter(|| black_box(Screen::parse(black_box(&hidden), "<bench>").is_err()));
    });
    g.finish();
}

criterion_group!(benches, braces, deep_xml);
criterion_main!(benches);
