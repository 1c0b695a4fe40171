//! `sage graph`: parse and deduplicate dumps, import DroidBot runs, inspect and export
//! UI transition graphs. Glue only: the algorithms live in `sage-graph`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use clap::{Args, Subcommand, ValueEnum};
use rayon::prelude::*;
use sage_graph::{
    ControlPathSet, DEFAULT_TAU_XML, DedupConfig, PerceptualHashJudge, Screen, ScreenDeduper,
    UiGraph, VisualJudge,
};
use serde_json::json;

use crate::util::{Outcome, print_json, progress};

/// Arguments of `sage graph`.
#[derive(Debug, Args)]
#[command(
    long_about = "Parse, deduplicate, import, inspect and export UI transition graphs.\n\n\
A UI transition graph (graph.json) has one node per distinct screen and one edge per \
executed action. Screens are the same when they belong to the same app, their foreground \
activities agree (when known), their control-path sets overlap with Jaccard S_xml >= \
tau_xml, and the visual judge agrees.",
    after_help = "Examples:\n  sage graph dedup sage-graph/testdata/dumps\n  \
sage graph dedup --tau 0.8 --json dumps/ > groups.json\n  \
sage graph import-droidbot droidbot_out/ --out graph.json\n  \
sage graph stats graph.json\n  \
sage graph export graph.json --format dot --out graph.dot"
)]
pub struct GraphArgs {
    #[command(subcommand)]
    command: GraphCommand,
}

#[derive(Debug, Subcommand)]
enum GraphCommand {
    #[command(about = "Group uiautomator / Appium XML dumps into distinct screens (XML-only rule)")]
    Dedup(DedupArgs),
    #[command(about = "Import a DroidBot output folder (utg.js, states/, events/) into graph.json")]
    ImportDroidbot(ImportArgs),
    /// Print the size of a graph: screens, transitions, activities, components.
    Stats(StatsArgs),
    /// Export a graph as a DroidBot folder, Graphviz DOT or a self-contained HTML page.
    Export(ExportArgs),
    #[command(about = "Build a benchmark corpus of dumps from real ones (variants and recaptures)")]
    Corpus(CorpusArgs),
    #[command(about = "Measure the dedup index: insert latency at a given size and peak memory")]
    BenchIndex(BenchIndexArgs),
    #[command(about = "Compare two screenshots as the visual judges do: distances and verdicts")]
    Judge(JudgeArgs),
}

/// `sage graph judge`.
#[derive(Debug, Args)]
#[command(
    long_about = "Compare two screenshots as the visual judges do.

Prints the layout distance (neighbour pairs of the 18 x 32 grid whose sameness differs, of 1102), the perceptual-hash distance (of 256 bits) and the verdict of the `layout` judge (both within their thresholds) and of the `phash` judge, with the thresholds. Use it to see why two screens were merged or kept apart, or to calibrate thresholds on your own screenshots (docs/graph.md, \"The visual judge\").",
    after_help = "Examples:\n  sage graph judge run/screens/s3.png run/screens/s7.png\n  \
sage graph judge a.png b.jpg --json"
)]
struct JudgeArgs {
    /// The first screenshot (PNG or JPEG).
    a: PathBuf,
    /// The second screenshot.
    b: PathBuf,
    /// Print JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// `sage graph corpus`.
#[derive(Debug, Args)]
#[command(
    long_about = "Build a benchmark corpus of uiautomator dumps from real ones.\n\n\
The real dumps under --from are deduplicated; with --screens no larger than their number \
the corpus holds recaptures of them (parsing dominates dedup), beyond it distinct variants \
(a resource-id subtree renamed, so they are new screens) and their recaptures (text \
changed, structure kept). File i shows screen i mod --screens. Deterministic.",
    after_help = "Examples:\n  sage graph corpus --from ../shared/fixtures/dumps --out /tmp/c2000 --files 10000 --screens 2000\n  \
sage graph corpus --from ../shared/fixtures/dumps --out /tmp/c40 --files 10000 --screens 40"
)]
struct CorpusArgs {
    /// Folders or files of real dumps.
    #[arg(long, required = true)]
    from: Vec<PathBuf>,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Number of dumps to write.
    #[arg(long, default_value_t = 10_000)]
    files: usize,
    /// Number of distinct screens among them.
    #[arg(long, default_value_t = 2_000)]
    screens: usize,
    /// Grow base screens to at least this many control paths.
    #[arg(long, default_value_t = 0)]
    min_paths: usize,
    /// Share of a screen's nodes under the renamed subtree of a variant.
    #[arg(long, default_value_t = 0.4)]
    fraction: f64,
    /// tau_xml used to drop duplicate real screens.
    #[arg(long, default_value_t = DEFAULT_TAU_XML, value_parser = parse_tau)]
    tau: f64,
}

/// `sage graph bench-index`.
#[derive(Debug, Args)]
#[command(
    long_about = "Measure the dedup index on distinct variants of real screens.\n\n\
Inserts --screens distinct screens (grown to --paths control paths) into a DedupIndex, \
then times --probe further insert-or-match calls one by one and prints their p50/p90/p99, \
the index's heap size and the process's peak resident memory (VmHWM).",
    after_help = "Example:\n  sage graph bench-index --from ../shared/fixtures/dumps --screens 100000 --paths 300"
)]
struct BenchIndexArgs {
    /// Folders or files of real dumps.
    #[arg(long, required = true)]
    from: Vec<PathBuf>,
    /// Size of the index before probing.
    #[arg(long, default_value_t = 100_000)]
    screens: usize,
    /// Timed inserts after the index reached --screens.
    #[arg(long, default_value_t = 10_000)]
    probe: usize,
    /// Control paths per screen (base screens are grown to this).
    #[arg(long, default_value_t = 300)]
    paths: usize,
    /// Share of a screen's nodes under the renamed subtree of a variant.
    #[arg(long, default_value_t = 0.2)]
    fraction: f64,
    /// tau_xml.
    #[arg(long, default_value_t = DEFAULT_TAU_XML, value_parser = parse_tau)]
    tau: f64,
    /// Print JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// `sage graph dedup`.
#[derive(Debug, Args)]
#[command(
    long_about = "Group uiautomator / Appium XML dumps into distinct screens.\n\n\
Each PATH is an XML file or a folder searched recursively for *.xml and *.uix. Files are \
read and parsed on all cores, then grouped in path order: a dump joins the group whose \
first member (its representative) is the most similar one of the same package with \
S_xml >= tau, else it starts a new group. Files that do not parse are listed with the \
reason; the exit code is 0 when at least one file parsed.",
    after_help = "Examples:\n  sage graph dedup sage-graph/testdata/dumps\n  \
sage graph dedup --tau 0.9 --json a.xml b.xml"
)]
struct DedupArgs {
    /// tau_xml: the least control-path Jaccard similarity at which two dumps merge.
    #[arg(long, default_value_t = DEFAULT_TAU_XML, value_parser = parse_tau)]
    tau: f64,
    /// Print one JSON object {"screens", "groups", "errors", "seconds"} on stdout.
    #[arg(long)]
    json: bool,
    /// XML files or folders.
    #[arg(required = true, value_name = "PATH")]
    paths: Vec<PathBuf>,
}

fn parse_tau(s: &str) -> Result<f64, String> {
    let t: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if (0.0..=1.0).contains(&t) {
        Ok(t)
    } else {
        Err(format!("tau must be between 0 and 1, got {t}"))
    }
}

/// `sage graph import-droidbot`.
#[derive(Debug, Args)]
#[command(
    long_about = "Import a DroidBot output folder into graph.json.\n\n\
Reads states/state_*.json (view trees), events/event_*.json (executed events) and utg.js \
(DroidBot's graph; its `var utg =` prefix is skipped). DroidBot states are deduplicated \
with the sage rule (screenshots judged by perceptual hash unless --xml-only). Empty or \
broken files are reported and skipped.",
    after_help = "Example:\n  sage graph import-droidbot runs/qqmusic/output --out qqmusic.json"
)]
struct ImportArgs {
    /// The DroidBot output folder (or a folder containing it).
    dir: PathBuf,
    /// Where to write graph.json.
    #[arg(long)]
    out: PathBuf,
    /// tau_xml for merging DroidBot states.
    #[arg(long, default_value_t = DEFAULT_TAU_XML, value_parser = parse_tau)]
    tau: f64,
    /// Ignore screenshots: structure, package and activity decide.
    #[arg(long)]
    xml_only: bool,
    /// Print the import report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// `sage graph stats`.
#[derive(Debug, Args)]
struct StatsArgs {
    /// A graph.json file.
    graph: PathBuf,
    /// Print JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ExportFormat {
    /// A DroidBot output folder: utg.js + states/ (open with DroidBot's viewer).
    Droidbot,
    /// Graphviz DOT (render with `dot -Tsvg`).
    Dot,
    /// One self-contained HTML page: screen thumbnails, arrows, click for details.
    Html,
}

/// `sage graph export`.
#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  sage graph export graph.json --format dot --out graph.dot\n  \
sage graph export graph.json --format droidbot --out utg_folder/\n  \
sage graph export graph.json --format html --out graph.html"
)]
struct ExportArgs {
    /// A graph.json file.
    graph: PathBuf,
    /// Output format.
    #[arg(long, value_enum)]
    format: ExportFormat,
    /// Output file (dot) or folder (droidbot).
    #[arg(long)]
    out: PathBuf,
}

/// Runs `sage graph`.
pub fn run(args: GraphArgs) -> anyhow::Result<Outcome> {
    match args.command {
        GraphCommand::Dedup(a) => run_dedup(&a),
        GraphCommand::ImportDroidbot(a) => run_import(&a),
        GraphCommand::Stats(a) => run_stats(&a),
        GraphCommand::Export(a) => run_export(&a),
        GraphCommand::Corpus(a) => run_corpus(&a),
        GraphCommand::BenchIndex(a) => run_bench_index(&a),
        GraphCommand::Judge(a) => run_judge(&a),
    }
}

/// Every `*.xml` / `*.uix` under `paths` (files taken as given), sorted, deduplicated.
fn collect_dumps(paths: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in paths {
        if !p.is_dir() {
            // A file given by name is taken as given (a FIFO or device is refused by
            // the reader, naming it).
            if std::fs::symlink_metadata(p).is_err() {
                anyhow::bail!("{}: no such file or folder", p.display());
            }
            out.push(p.clone());
            continue;
        }
        // Each file once, no symlink loop followed (sage_graph::safe_io::walk_files).
        let is_dump = |q: &Path| {
            q.extension()
                .and_then(|x| x.to_str())
                .is_some_and(|x| x.eq_ignore_ascii_case("xml") || x.eq_ignore_ascii_case("uix"))
        };
        out.extend(sage_graph::safe_io::walk_files(p, &is_dump)?);
    }
    out.sort();
    out.dedup();
    Ok(out)
}

/// One worker's reusable state: the read buffer and the scanner's buffers.
#[derive(Default)]
struct ParseState {
    /// Read buffer, zero-filled once and reused: a file is read into its front.
    buf: Vec<u8>,
    scanner: sage_graph::PathScanner,
}

thread_local! {
    /// Each thread's [`ParseState`], kept for the whole run: rayon splits a chunk into
    /// many jobs, and a state per job would grow its buffers (and fault in their pages)
    /// again each time.
    static PARSE_STATE: std::cell::RefCell<ParseState> = std::cell::RefCell::default();
}

/// Reads and scans one dump into (package, P(s)) with this thread's buffers.
fn parse_file(p: &Path) -> Result<(String, ControlPathSet), String> {
    PARSE_STATE.with_borrow_mut(|st| parse_file_with(p, st))
}

/// Size the read buffer starts with: most dumps fit, so a file is one `read` and one
/// more that finds its end.
const READ_BUFFER: usize = 1 << 20;

/// Reads all of `file` into the front of `buf` (growing it, zero-filled, when the file
/// does not fit) and returns the length read; more than `limit` means "over the limit"
/// (a file found larger than that is not read to its end).
/// Plain `read` calls into the buffer: no `statx` for a size hint, and no reads in the
/// small steps that `read_to_end` starts with when it has no hint.
fn read_into(mut file: &std::fs::File, buf: &mut Vec<u8>, limit: usize) -> std::io::Result<usize> {
    use std::io::Read as _;
    if buf.len() < READ_BUFFER {
        buf.resize(READ_BUFFER, 0);
    }
    let mut n = 0;
    loop {
        if n == buf.len() {
            // A file larger than the buffer: its size says whether it is worth reading on
            // (the count still bounds one that grows while it is read).
            let too_big = n > limit
                || file
                    .metadata()
                    .is_ok_and(|m| m.len() > u64::try_from(limit).unwrap_or(u64::MAX));
            if too_big {
                return Ok(limit + 1);
            }
            buf.resize((2 * n).min(limit + 1).max(n + 1), 0);
        }
        match file.read(&mut buf[n..]) {
            Ok(0) => return Ok(n),
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
}

/// Reads and scans one dump into (package, P(s)), reusing `st`'s buffers.
fn parse_file_with(p: &Path, st: &mut ParseState) -> Result<(String, ControlPathSet), String> {
    let limit = sage_graph::ParseLimits::default().max_bytes;
    // Regular files only: a device or FIFO is refused by name, never opened.
    let read = sage_graph::safe_io::open_regular(p)
        .ok()
        .and_then(|f| read_into(&f, &mut st.buf, limit).ok());
    let out = match read.filter(|n| *n <= limit) {
        Some(len) => {
            // The file's name is needed only for an error message; borrowed when UTF-8.
            let origin = p.to_str().map_or_else(
                || std::borrow::Cow::Owned(p.display().to_string()),
                std::borrow::Cow::Borrowed,
            );
            st.scanner
                .scan(&st.buf[..len], &origin)
                .map_err(|e| e.to_string())
        }
        // Unreadable or over the size limit: the full reader explains which.
        None => Screen::parse_file(p)
            .map(|screen| (screen.package().to_string(), screen.control_paths()))
            .map_err(|e| e.to_string()),
    };
    // A rare huge dump should not keep its buffer alive for the rest of the run.
    if st.buf.len() > 8 << 20 {
        st.buf = Vec::new();
    }
    out
}

/// Files per pipeline step: large enough to spread over the cores, small enough that
/// grouping one chunk overlaps with parsing the next.
const DEDUP_CHUNK: usize = 256;

fn run_dedup(a: &DedupArgs) -> anyhow::Result<Outcome> {
    let files = collect_dumps(&a.paths)?;
    let start = Instant::now();
    let bar = progress(files.len() as u64, "deduplicating");
    // A pipeline over chunks of files: the pool parses chunk k + 1 (one read buffer and
    // scanner per worker) while one task groups chunk k in file order, so the answer is
    // that of a sequential run.
    let mut deduper = ScreenDeduper::xml_only(a.tau);
    let mut group_of: Vec<Option<u32>> = Vec::with_capacity(files.len());
    let mut errors: Vec<(usize, String)> = Vec::new();
    let parse_chunk = |k: usize| -> Vec<Result<(String, ControlPathSet), String>> {
        let lo = (k * DEDUP_CHUNK).min(files.len());
        let hi = ((k + 1) * DEDUP_CHUNK).min(files.len());
        // Jobs of a few files, so that a worker waits little at the end of a chunk.
        files[lo..hi]
            .par_iter()
            .with_max_len(4)
            .map(|p| parse_file(p))
            .collect()
    };
    let chunks = files.len().div_ceil(DEDUP_CHUNK);
    let mut current = parse_chunk(0);
    for k in 0..chunks {
        let (next, ()) = rayon::join(
            || {
                if k + 1 < chunks {
                    parse_chunk(k + 1)
                } else {
                    Vec::new()
                }
            },
            || {
                for (off, r) in current.drain(..).enumerate() {
                    let i = k * DEDUP_CHUNK + off;
                    match r {
                        Ok((package, paths)) => {
                            let obs = sage_graph::Observed {
                                paths: &paths,
                                screenshot: None,
                                package: &package,
                                activity: None,
                                // Structure only, as the Python baseline.
                                dialog: None,
                                title: None,
                            };
                            // The XML-only judge never fails, so neither does observe.
                            let g = deduper.observe(&obs).ok().map(|o| o.id().0);
                            group_of.push(g);
                        }
                        Err(e) => {
                            group_of.push(None);
                            errors.push((i, e));
                        }
                    }
                }
            },
        );
        current = next;
        bar.inc(DEDUP_CHUNK.min(files.len() - k * DEDUP_CHUNK) as u64);
    }
    bar.finish_and_clear();
    let ok: Vec<(usize, u32)> = group_of
        .iter()
        .enumerate()
        .filter_map(|(i, g)| g.map(|g| (i, g)))
        .collect();
    let seconds = start.elapsed().as_secs_f64();
    let ngroups = ok.iter().map(|(_, g)| *g as usize + 1).max().unwrap_or(0);
    let mut groups: Vec<Vec<String>> = vec![Vec::new(); ngroups];
    for (i, g) in &ok {
        groups[*g as usize].push(files[*i].display().to_string());
    }
    if a.json {
        print_json(&json!({
            "screens": ok.len(),
            "groups": groups,
            "errors": errors.iter().map(|(i, e)| json!({"path": files[*i].display().to_string(), "error": e})).collect::<Vec<_>>(),
            "seconds": seconds,
        }))?;
    } else {
        use std::io::Write as _;
        let mut out = std::io::stdout().lock();
        writeln!(
            out,
            "{} files: {} parsed into {} distinct screens (tau_xml = {}), {} failed, {:.3} s",
            files.len(),
            ok.len(),
            groups.len(),
            a.tau,
            errors.len(),
            seconds
        )?;
        for (g, members) in groups.iter().enumerate() {
            writeln!(out, "screen {g} ({} dumps):", members.len())?;
            for m in members {
                // File names from outside: escape codes printed escaped.
                writeln!(out, "  {}", sage_graph::safe_io::escape_control(m))?;
            }
        }
        for (i, e) in &errors {
            let _ = i;
            writeln!(out, "error: {e}")?;
        }
    }
    if ok.is_empty() {
        eprintln!("sage: error: none of the {} files parsed", files.len());
        return Ok(Outcome::Failed);
    }
    Ok(Outcome::Ok)
}

fn run_import(a: &ImportArgs) -> anyhow::Result<Outcome> {
    crate::outputs::refuse_input_as_output(
        "--out",
        &a.out,
        &[],
        &[(&a.dir, &["utg.js", "states", "events"])],
    )?;
    let judge: Box<dyn VisualJudge> = if a.xml_only {
        Box::new(sage_graph::AlwaysSame)
    } else {
        Box::new(PerceptualHashJudge::default())
    };
    let mut dedup = ScreenDeduper::new(
        DedupConfig {
            tau_xml: a.tau,
            ..DedupConfig::default()
        },
        judge,
    );
    let (mut graph, report) = sage_graph::import_droidbot(&a.dir, &mut dedup)
        .with_context(|| format!("cannot import {}", a.dir.display()))?;
    // Screenshot references are relative to the DroidBot folder; make them relative
    // to the folder of graph.json.
    let out_dir = a.out.parent().map(Path::to_path_buf).unwrap_or_default();
    let src_root = std::fs::canonicalize(&a.dir).unwrap_or_else(|_| a.dir.clone());
    rebase_screenshots(&mut graph, &src_root, &out_dir);
    if !out_dir.as_os_str().is_empty() {
        std::fs::create_dir_all(&out_dir)
            .with_context(|| format!("cannot create {}", out_dir.display()))?;
    }
    graph
        .save(&a.out)
        .with_context(|| format!("cannot write {}", a.out.display()))?;
    let stats = graph.stats();
    if a.json {
        print_json(&json!({
            "graph": a.out.display().to_string(),
            "states": report.states,
            "events": report.events,
            "utg_edges": report.utg_edges,
            "merged_states": report.merged_states,
            "screens": stats.screens,
            "transitions": stats.transitions,
            "problems": report.problems.iter().map(|(p, m)| json!({"path": p.display().to_string(), "problem": m})).collect::<Vec<_>>(),
        }))?;
    } else {
        for (p, m) in &report.problems {
            eprintln!(
                "warning: {}: {}",
                sage_graph::safe_io::shown(p),
                sage_graph::safe_io::escape_control(m)
            );
        }
        println!(
            "{}: {} states and {} events read ({} transitions from utg.js), {} states merged; {} screens, {} transitions; {} problems",
            a.out.display(),
            report.states,
            report.events,
            report.utg_edges,
            report.merged_states,
            stats.screens,
            stats.transitions,
            report.problems.len()
        );
    }
    Ok(Outcome::Ok)
}

/// Rewrites screenshot references (relative to the import folder `src`) so that they
/// are relative to `out_dir`, the folder of graph.json.
fn rebase_screenshots(graph: &mut UiGraph, src: &Path, out_dir: &Path) {
    let out_abs = std::fs::canonicalize(if out_dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        out_dir
    })
    .unwrap_or_else(|_| out_dir.to_path_buf());
    let ids: Vec<_> = graph.screens().map(|(id, _)| id).collect();
    for id in ids {
        let Some(n) = graph.screen_mut(id) else {
            continue;
        };
        let Some(rel) = n.screenshot.clone() else {
            continue;
        };
        n.screenshot = Some(relative_to(&src.join(rel), &out_abs));
    }
}

/// `path` relative to `base` (both absolute), with `..` as needed.
fn relative_to(path: &Path, base: &Path) -> String {
    let p: Vec<_> = path.components().collect();
    let b: Vec<_> = base.components().collect();
    let common = p.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut out = PathBuf::new();
    for _ in common..b.len() {
        out.push("..");
    }
    for c in &p[common..] {
        out.push(c.as_os_str());
    }
    out.to_string_lossy().into_owned()
}

fn run_stats(a: &StatsArgs) -> anyhow::Result<Outcome> {
    let g = UiGraph::load(&a.graph)?;
    let s = g.stats();
    if a.json {
        print_json(&serde_json::to_value(&s)?)?;
    } else {
        println!("graph:        {}", a.graph.display());
        println!(
            "app:          {}",
            if g.app.is_empty() { "?" } else { &g.app }
        );
        println!("screens:      {}", s.screens);
        println!("transitions:  {}", s.transitions);
        println!("activities:   {}", s.activities);
        println!("components:   {}", s.components);
        println!("observations: {}", s.observations);
        match g.root {
            Some(r) => println!(
                "root:         {r} ({} screens reachable)",
                s.reachable_from_root
            ),
            None => println!("root:         none"),
        }
    }
    Ok(Outcome::Ok)
}

fn run_export(a: &ExportArgs) -> anyhow::Result<Outcome> {
    crate::outputs::refuse_input_as_output("--out", &a.out, &[&a.graph], &[])?;
    crate::outputs::refuse_inputs_in_output_dir(
        "--out",
        &a.out,
        &["utg.js", "states"],
        &[&a.graph],
    )?;
    let g = UiGraph::load(&a.graph)?;
    let base = a.graph.parent().map(Path::to_path_buf).unwrap_or_default();
    match a.format {
        ExportFormat::Dot => {
            sage_graph::write_atomic(&a.out, g.to_dot().as_bytes())?;
            println!(
                "{}: {} screens, {} transitions",
                a.out.display(),
                g.screen_count(),
                g.transition_count()
            );
        }
        ExportFormat::Html => {
            sage_graph::write_atomic(&a.out, g.to_html(&base).as_bytes())?;
            println!(
                "{}: {} screens, {} transitions (open it in a browser)",
                a.out.display(),
                g.screen_count(),
                g.transition_count()
            );
        }
        ExportFormat::Droidbot => {
            let r = sage_graph::export_droidbot(&g, &base, &a.out)?;
            for m in &r.missing_screenshots {
                eprintln!(
                    "warning: screenshot {} is missing; state exported without it",
                    sage_graph::safe_io::shown(m)
                );
            }
            println!(
                "{}: utg.js and {} states ({} screenshots)",
                a.out.display(),
                r.states,
                r.screenshots
            );
        }
    }
    Ok(Outcome::Ok)
}

/// Reads every dump under `paths` that parses (in path order).
fn load_screens(paths: &[PathBuf]) -> anyhow::Result<Vec<Screen>> {
    let files = collect_dumps(paths)?;
    let screens: Vec<Screen> = files
        .par_iter()
        .filter_map(|p| Screen::parse_file(p).ok())
        .collect();
    anyhow::ensure!(!screens.is_empty(), "no dump under the given paths parses");
    Ok(screens)
}

fn run_corpus(a: &CorpusArgs) -> anyhow::Result<Outcome> {
    let screens = load_screens(&a.from)?;
    let src = sage_graph::corpus::VariantSource::new(&screens, a.tau, a.min_paths, a.fraction)
        .context("no usable base screen")?;
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    // With --screens at most the number of bases, the screens are the bases themselves
    // (recaptures of real screens); beyond, renamed-subtree variants.
    let distinct: Vec<Screen> = (0..a.screens as u64)
        .into_par_iter()
        .map(|k| {
            if (k as usize) < src.bases() && a.screens <= src.bases() {
                sage_graph::corpus::recapture(&src.screen(k), 0)
            } else {
                src.screen(k)
            }
        })
        .collect();
    let bar = progress(a.files as u64, "writing");
    (0..a.files)
        .into_par_iter()
        .try_for_each(|f| -> anyhow::Result<()> {
            let i = f % a.screens;
            let s = sage_graph::corpus::recapture(&distinct[i], (f / a.screens) as u32);
            let path = a.out.join(format!("s{i:05}_{f:06}.xml"));
            sage_graph::write_atomic(&path, s.to_xml().as_bytes())
                .with_context(|| format!("cannot write {}", path.display()))?;
            bar.inc(1);
            Ok(())
        })?;
    bar.finish_and_clear();
    println!(
        "{}: {} dumps of {} screens built from {} distinct real screens",
        a.out.display(),
        a.files,
        a.screens,
        src.bases()
    );
    Ok(Outcome::Ok)
}

/// Peak and current resident memory of this process, from /proc/self/status (Linux).
fn memory_kib() -> (Option<u64>, Option<u64>) {
    let Ok(status) = std::fs::read_to_string("/proc/self/status") else {
        return (None, None);
    };
    let field = |name: &str| {
        status
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse().ok())
    };
    (field("VmHWM:"), field("VmRSS:"))
}

fn run_bench_index(a: &BenchIndexArgs) -> anyhow::Result<Outcome> {
    let screens = load_screens(&a.from)?;
    let src = sage_graph::corpus::VariantSource::new(&screens, a.tau, a.paths, a.fraction)
        .context("no usable base screen")?;
    drop(screens);
    let (hwm0, _) = memory_kib();
    let mut index = sage_graph::DedupIndex::new(a.tau);
    let chunk = 2048usize;
    let total = a.screens + a.probe;
    let mut next = 0usize;
    let mut build_secs = 0.0;
    let mut probe_ns: Vec<u64> = Vec::with_capacity(a.probe);
    let mut path_total = 0usize;
    let mut matched = 0usize;
    let bar = progress(total as u64, "inserting");
    while next < total {
        let end = (next + chunk).min(total);
        // Generating variants is not part of the measured work.
        let sets: Vec<ControlPathSet> = (next..end)
            .into_par_iter()
            .map(|k| src.screen(k as u64).control_paths())
            .collect();
        for (k, set) in (next..end).zip(&sets) {
            path_total += set.len();
            let t = Instant::now();
            let hit = index.insert_or_match(sage_graph::ScreenId(k as u32), set);
            let dt = t.elapsed();
            matched += usize::from(hit.is_some());
            if k < a.screens {
                build_secs += dt.as_secs_f64();
            } else {
                probe_ns.push(dt.as_nanos() as u64);
            }
        }
        bar.inc((end - next) as u64);
        next = end;
    }
    bar.finish_and_clear();
    probe_ns.sort_unstable();
    let pct = |q: f64| -> f64 {
        if probe_ns.is_empty() {
            0.0
        } else {
            probe_ns[((probe_ns.len() - 1) as f64 * q).round() as usize] as f64 / 1000.0
        }
    };
    let (hwm, rss) = memory_kib();
    let report = json!({
        "bases": src.bases(),
        "screens_indexed": index.len(),
        "matched": matched,
        "avg_paths": path_total as f64 / total as f64,
        "distinct_paths": index.distinct_paths(),
        "build_seconds": build_secs,
        "insert_us_p50": pct(0.5),
        "insert_us_p90": pct(0.9),
        "insert_us_p99": pct(0.99),
        "index_heap_mib": index.heap_bytes() as f64 / 1_048_576.0,
        "peak_rss_mib": hwm.map(|k| k as f64 / 1024.0),
        "peak_rss_before_index_mib": hwm0.map(|k| k as f64 / 1024.0),
        "rss_mib": rss.map(|k| k as f64 / 1024.0),
    });
    if a.json {
        print_json(&report)?;
    } else {
        println!(
            "index of {} screens ({:.0} paths on average, {} distinct paths) built in {build_secs:.2} s",
            index.len(),
            path_total as f64 / total as f64,
            index.distinct_paths()
        );
        println!(
            "insert_or_match at {} screens: p50 {:.1} us, p90 {:.1} us, p99 {:.1} us ({} probes)",
            a.screens,
            pct(0.5),
            pct(0.9),
            pct(0.99),
            probe_ns.len()
        );
        println!(
            "index heap {:.0} MiB; process peak RSS {} MiB (before the index: {} MiB)",
            index.heap_bytes() as f64 / 1_048_576.0,
            hwm.map_or("?".into(), |k| (k / 1024).to_string()),
            hwm0.map_or("?".into(), |k| (k / 1024).to_string())
        );
    }
    Ok(Outcome::Ok)
}

fn run_judge(a: &JudgeArgs) -> anyhow::Result<Outcome> {
    let layout = sage_graph::LayoutJudge::default();
    let phash = PerceptualHashJudge::default();
    let (sa, sb) = (
        sage_graph::Screenshot::File(a.a.clone()),
        sage_graph::Screenshot::File(a.b.clone()),
    );
    let d_layout = layout
        .distance(&sa, &sb)
        .with_context(|| format!("cannot read {} or {}", a.a.display(), a.b.display()))?;
    let d_hash = layout.hash_distance(&sa, &sb)?;
    let reordered = layout.reordered(&sa, &sb)?;
    let same_layout = layout.same(Some(&sa), Some(&sb))?;
    let same_phash = phash.same(Some(&sa), Some(&sb))?;
    if a.json {
        print_json(&json!({
            "layout_distance": d_layout,
            "layout_max_distance": layout.max_distance(),
            "hash_distance": d_hash,
            "bands_reordered": reordered,
            "layout_max_hash_distance": layout.max_hash_distance(),
            "phash_max_distance": phash.max_distance(),
            "layout_same": same_layout,
            "phash_same": same_phash,
        }))?;
    } else {
        let verdict = |s: bool| {
            if s {
                "same screen"
            } else {
                "different screens"
            }
        };
        println!(
            "layout distance {d_layout} (at most {}), hash distance {d_hash} (layout backstop at most {}, phash at most {})",
            layout.max_distance(),
            layout.max_hash_distance(),
            phash.max_distance()
        );
        if reordered {
            println!("the full-width bands are the same in another order");
        }
        println!("layout judge: {}", verdict(same_layout));
        println!("phash judge: {}", verdict(same_phash));
    }
    Ok(Outcome::Ok)
}

#[cfg(test)]
mod tests {
    use super::{READ_BUFFER, read_into};
    use std::io::Write as _;

    /// A file of `len` bytes of a repeating pattern, opened for reading from its start.
    fn file_of(len: usize) -> (std::fs::File, Vec<u8>) {
        let bytes: Vec<u8> = (0..len).map(|i| (i % 251) as u8).collect();
        let mut f = tempfile::NamedTempFile::new().unwrap();
        f.write_all(&bytes).unwrap();
        (f.reopen().unwrap(), bytes)
    }

    #[test]
    fn read_into_reads_whole_files_around_the_buffer_size() {
        let mut buf = Vec::new();
        // Smaller, exactly as large as, and larger than the starting buffer; the buffer
        // is reused, so a long file followed by a short one must not leak old bytes.
        for len in [
            0,
            14_340,
            READ_BUFFER,
            READ_BUFFER + 1,
            3 * READ_BUFFER + 7,
            5,
        ] {
            let (f, bytes) = file_of(len);
            let n = read_into(&f, &mut buf, 64 << 20).unwrap();
            assert_eq!(n, len);
            assert!(buf[..n] == bytes[..], "content of a {len}-byte file");
        }
    }

    #[test]
    fn read_into_stops_past_the_limit() {
        let mut buf = Vec::new();
        // Over the limit but within the first buffer: read, and reported as over.
        let (f, _) = file_of(1000);
        assert_eq!(read_into(&f, &mut buf, 999).unwrap(), 1000);
        // Over the limit and larger than the buffer: its size stops the read.
        let (f, _) = file_of(READ_BUFFER + 10);
        assert_eq!(
            read_into(&f, &mut buf, READ_BUFFER + 9).unwrap(),
            READ_BUFFER + 10
        );
        assert_eq!(
            buf.len(),
            READ_BUFFER,
            "the buffer did not grow for a file it skips"
        );
        // At the limit exactly: read whole.
        let (f, bytes) = file_of(READ_BUFFER + 10);
        let n = read_into(&f, &mut buf, READ_BUFFER + 10).unwrap();
        assert_eq!(n, READ_BUFFER + 10);
        assert!(buf[..n] == bytes[..]);
    }
}
