//! `sage dataset`: step-level training and test datasets.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, Subcommand, ValueEnum};
use sage_eval::{
    CoordSystem, DatasetBuilder, DatasetConfig, DatasetStats, ExportFormat, PromptVariant, SplitBy,
    Teacher, TemplateTeacher, import_aitz, read_perturbed, write_dataset,
};
use sage_graph::UiGraph;

use crate::util::{Outcome, print_json};

/// Arguments of `sage dataset`.
#[derive(Debug, Args)]
pub struct DatasetArgs {
    #[command(subcommand)]
    command: DatasetCommand,
}

#[derive(Debug, Subcommand)]
enum DatasetCommand {
    /// Build training and test sets from perturbed priors and their graph.
    #[command(long_about = BUILD_LONG)]
    Build(BuildArgs),
    /// Convert public AitZ (Android-in-the-Zoo) episodes into the same training and test sets.
    #[command(long_about = IMPORT_LONG)]
    ImportAitz(ImportArgs),
    /// Convert public AndroidControl episodes (the smolagents record form) into the same sets.
    #[command(long_about = IMPORT_ANDROIDCONTROL_LONG)]
    ImportAndroidcontrol(ImportAndroidControlArgs),
}

const BUILD_LONG: &str =
    "Build step-level training and test sets from perturbed priors and their graph.

Every (goal, trajectory) of L steps gives L+1 step samples: the screen before step t, the \
goal, the actions so far and the target action; the last target is STOP (terminate \
success). Tasks are split into training and test (by task, or by app with --split-by app), \
deterministically per --seed. A training sample carries the prior of one operator T_k drawn \
k ~ Cat(w); a test step appears under all six conditions (correct, rewrite, omit, local, \
noise, other) and none.

Writes into DIR:
  train.json / test.json     ShareGPT/OpenAI messages + images + meta (both frameworks load it)
  train.jsonl / test.jsonl   the same as JSON lines (--format swift)
  dataset_info.json          LLaMA-Factory's registry of sage_train and sage_test
  llamafactory_sft.yaml      LLaMA-Factory recipe (`llamafactory-cli train`, run from DIR)
  swift_sft.sh               the matching `swift sft` command, with ROOT_IMAGE_DIR set to DIR
  README.md                  image sizes, coordinates, how to train
  test_samples.jsonl         one line per test step and condition, for `sage eval`
  screens/, images/          the screens' XML and screenshots (relative paths)
  stats.json                 counts per split, condition, label and action

Screenshots are resized by default to a size Qwen2-VL-family processors keep unchanged \
(at most --max-pixels 589824, sides multiples of 28; 1080x1920 becomes 560x1008), and \
absolute coordinates are pixels of that image. test.json holds one record per test step \
and distinct prompt (the conditions that share it in meta.conditions); test_samples.jsonl \
keeps every condition for `sage eval`.

The Thought of each training sample (its goal, history and UI grounding checks) is written \
by the template teacher, or with --teacher vlm by a model (the template writes what the model \
cannot). The decision (label and trusted steps) is never the teacher's: it is the operator's, \
on Full-CoT's separate Decision: line.

Examples:
  sage dataset build --perturbed perturbed.jsonl --graph out/graph.json --out ds
  sage dataset build --perturbed perturbed.jsonl --graph out/graph.json --out ds \\
      --variant partcot --format swift --coords rel999 --test-fraction 0.3 --seed 7
  sage dataset build --perturbed perturbed.jsonl --graph out/graph.json --out ds \\
      --teacher vlm --vlm-url http://localhost:8000/v1 --vlm-model qwen2.5-vl";

const IMPORT_LONG: &str = "Convert public AitZ (Android-in-the-Zoo) episodes into the same \
training and test sets as `sage dataset build` (condition none only: public episodes have no \
priors).

PATH is an episode file (<episode>.json with its screenshots next to it) or a folder \
searched recursively for such files.

Example:
  sage dataset import-aitz --input ../shared/fixtures/datasets/aitz_coat --out ds-aitz --coords rel1000";

const IMPORT_ANDROIDCONTROL_LONG: &str = "Convert public AndroidControl episodes into the \
same training and test sets as `sage dataset build` (condition none only).

The input is the record form of the smolagents/android-control conversion: one JSON object \
per episode with episode_id, goal, screenshots_b64 (base64 images, one per action plus \
optionally the final screen, which becomes the STOP sample) and actions (action_type click, \
long_press, scroll, input_text, open_app, navigate_back, navigate_home, wait, with x, y, \
direction, text, app_name). A file holds one object, a JSON array of them, or JSON lines; \
PATH is such a file (.json, .jsonl) or a folder searched recursively. The form has no \
accessibility tree: prompts list no elements, and taps target the recorded point.

Example:
  sage dataset import-androidcontrol --input episodes.jsonl --out ds-ac --coords rel1000";

/// Output settings shared by both subcommands.
#[derive(Debug, Args)]
struct OutputArgs {
    /// Output folder (created when missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Prompt variant.
    #[arg(long, value_enum, default_value = "fullcot")]
    variant: VariantArg,
    /// File format of train.* and test.*.
    #[arg(long, value_enum, default_value = "sharegpt")]
    format: FormatArg,
    /// Fraction of tasks (or apps) in the test split.
    #[arg(long, value_name = "F", default_value_t = 0.2)]
    test_fraction: f64,
    /// Coordinate convention of tool calls: absolute pixels, relative 0-999 (Qwen3-VL), relative 0-1000.
    #[arg(long, value_enum, default_value = "abs")]
    coords: CoordsArg,
    /// How the tool and its calls are written: `text` (the default, the paper's form: the
    /// tool described in the system message, the call as text at the end of the answer)
    /// or `qwen` (Qwen's published mobile_use function-call format exactly: qwen-agent's
    /// `# Tools` block with the screen size, calls as json.dumps writes them) or
    /// `framework` (each framework's own tool columns: a `tools` column, and
    /// LLaMA-Factory's `function_call` turn in ShareGPT files, ms-swift's `tool_call`
    /// turn in `--format swift` files; each file then loads in its own framework only).
    #[arg(long, value_enum, default_value = "text")]
    tool_format: ToolFormatArg,
    /// Run seed (split and training draws).
    #[arg(long, value_name = "S", default_value_t = 0)]
    seed: u64,
    /// Split unit.
    #[arg(long, value_enum, default_value = "task")]
    split_by: SplitArg,
    /// Resize every screenshot with Qwen2-VL's smart_resize to at most N pixels, sides
    /// multiples of 28; absolute coordinates are pixels of the resized image. The default,
    /// 589824 (768x768, LLaMA-Factory's default image_max_pixels), is a size LLaMA-Factory
    /// and ms-swift feed Qwen2-VL-family models unchanged (1080x1920 becomes 560x1008).
    #[arg(long, value_name = "N", default_value_t = sage_eval::DEFAULT_MAX_PIXELS)]
    max_pixels: u64,
    /// Keep the screenshots at their original size (the frameworks then resize them
    /// before the model sees them, and absolute coordinates can be off by the rounding).
    #[arg(long, conflicts_with = "max_pixels")]
    original_size: bool,
    /// Who writes the Thought of training samples: `template` (from the known checks)
    /// or `vlm` (a model through the --vlm-* flags; the template answers whenever the
    /// model cannot). The model's answers are cached under DIR/.sage-cache/vlm, so a
    /// rerun writes the same bytes; fallbacks are logged in DIR/vlm_log.jsonl. The
    /// --vlm-* flags are read only with `vlm`.
    #[arg(long, value_enum, default_value = "template")]
    teacher: TeacherArg,
    #[command(flatten)]
    vlm: crate::vlm::VlmArgs,
    /// Print the statistics as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// The teachers `sage dataset` can use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum TeacherArg {
    /// Thoughts filled in from the known checks.
    Template,
    /// Thoughts written by a model, the template as fallback.
    Vlm,
}

/// The model behind `--teacher vlm` (its cache and run log in the output folder).
fn teacher_model(o: &OutputArgs) -> anyhow::Result<Option<Arc<crate::vlm::Vlm>>> {
    Ok(match o.teacher {
        TeacherArg::Template => None,
        TeacherArg::Vlm => Some(Arc::new(o.vlm.build_in(&o.out, "--teacher vlm")?)),
    })
}

#[derive(Debug, Args)]
struct BuildArgs {
    /// perturbed.jsonl written by `sage perturb`.
    #[arg(long, value_name = "FILE")]
    perturbed: PathBuf,
    /// The graph (graph.json, or its folder); repeat for several apps (matched by package).
    #[arg(long, value_name = "GRAPH", required = true)]
    graph: Vec<PathBuf>,
    /// Operator weights w0..w5 of the training draw, comma-separated.
    #[arg(long, value_name = "W0,..,W5", default_value = "1,1,1,1,1,1")]
    weights: String,
    #[command(flatten)]
    output: OutputArgs,
}

#[derive(Debug, Args)]
struct ImportArgs {
    /// AitZ episode file or folder; repeatable.
    #[arg(long, value_name = "PATH", required = true)]
    input: Vec<PathBuf>,
    #[command(flatten)]
    output: OutputArgs,
}

#[derive(Debug, Args)]
struct ImportAndroidControlArgs {
    /// AndroidControl episode file (.json, .jsonl) or folder; repeatable.
    #[arg(long, value_name = "PATH", required = true)]
    input: Vec<PathBuf>,
    #[command(flatten)]
    output: OutputArgs,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum VariantArg {
    Direct,
    Nocot,
    Fullcot,
    Partcot,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum FormatArg {
    Sharegpt,
    Swift,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum CoordsArg {
    Abs,
    Rel999,
    Rel1000,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ToolFormatArg {
    Text,
    Qwen,
    Framework,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum SplitArg {
    Task,
    App,
}

fn config(o: &OutputArgs, weights: [f64; 6]) -> DatasetConfig {
    DatasetConfig {
        variant: match o.variant {
            VariantArg::Direct => PromptVariant::Direct,
            VariantArg::Nocot => PromptVariant::NoCot,
            VariantArg::Fullcot => PromptVariant::FullCot,
            VariantArg::Partcot => PromptVariant::PartCot,
        },
        format: match o.format {
            FormatArg::Sharegpt => ExportFormat::Sharegpt,
            FormatArg::Swift => ExportFormat::Swift,
        },
        coords: match o.coords {
            CoordsArg::Abs => CoordSystem::Abs,
            CoordsArg::Rel999 => CoordSystem::Rel999,
            CoordsArg::Rel1000 => CoordSystem::Rel1000,
        },
        test_fraction: o.test_fraction,
        seed: o.seed,
        split_by: match o.split_by {
            SplitArg::Task => SplitBy::Task,
            SplitArg::App => SplitBy::App,
        },
        weights,
        max_pixels: (!o.original_size).then_some(o.max_pixels),
        tool_format: match o.tool_format {
            ToolFormatArg::Text => sage_eval::ToolFormat::Text,
            ToolFormatArg::Qwen => sage_eval::ToolFormat::Qwen,
            ToolFormatArg::Framework => sage_eval::ToolFormat::Framework,
        },
    }
}

fn parse_weights(s: &str) -> anyhow::Result<[f64; 6]> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    anyhow::ensure!(
        parts.len() == 6,
        "--weights {s:?}: expected 6 comma-separated numbers, found {}",
        parts.len()
    );
    let mut w = [0.0; 6];
    for (i, p) in parts.iter().enumerate() {
        w[i] = p
            .parse()
            .with_context(|| format!("--weights {s:?}: w{i} = {p:?} is not a number"))?;
    }
    Ok(w)
}

/// Runs `sage dataset`.
pub fn run(args: DatasetArgs) -> anyhow::Result<Outcome> {
    match args.command {
        DatasetCommand::Build(a) => build(&a),
        DatasetCommand::ImportAitz(a) => import(&a),
        DatasetCommand::ImportAndroidcontrol(a) => import_androidcontrol(&a),
    }
}

fn graph_file(p: &Path) -> PathBuf {
    if p.is_dir() {
        p.join("graph.json")
    } else {
        p.to_path_buf()
    }
}

fn build(a: &BuildArgs) -> anyhow::Result<Outcome> {
    let mut inputs: Vec<&Path> = vec![&a.perturbed];
    inputs.extend(a.graph.iter().map(PathBuf::as_path));
    crate::outputs::refuse_inputs_in_output_dir(
        "--out",
        &a.output.out,
        &[
            "train.json",
            "train.jsonl",
            "test.json",
            "test.jsonl",
            "test_samples.jsonl",
            "dataset_info.json",
            "stats.json",
            "screens",
            "images",
        ],
        &inputs,
    )?;
    let cfg = config(&a.output, parse_weights(&a.weights)?);
    let owned = crate::owned::OwnedDir::open(&a.output.out, OWNER, "--out")?;
    let model = teacher_model(&a.output)?;
    let start = Instant::now();
    let records = read_perturbed(&a.perturbed)?;
    let mut graphs = Vec::new();
    for g in &a.graph {
        let file = graph_file(g);
        let graph = UiGraph::load(&file)
            .with_context(|| format!("loading the graph {}", file.display()))?;
        let dir = file
            .parent()
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        graphs.push((graph, dir));
    }
    let mut builder = DatasetBuilder::new(cfg);
    for (g, dir) in &graphs {
        builder.add_graph(g, dir.clone());
    }
    builder.add_perturbed(records)?;
    finish(builder, &a.output, model.as_ref(), start, owned)
}

fn import(a: &ImportArgs) -> anyhow::Result<Outcome> {
    let cfg = config(&a.output, [1.0; 6]);
    let owned = crate::owned::OwnedDir::open(&a.output.out, OWNER, "--out")?;
    let model = teacher_model(&a.output)?;
    let start = Instant::now();
    let files = input_files(&a.input, &["json"], "AitZ")?;
    let mut builder = DatasetBuilder::new(cfg);
    for f in &files {
        builder.add_episode(import_aitz(f)?);
    }
    finish(builder, &a.output, model.as_ref(), start, owned)
}

/// A folder removed when dropped (the decoded AndroidControl screenshots, which the
/// export copies or resizes into `DIR/images/`).
struct StagingDir(PathBuf);

impl Drop for StagingDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn import_androidcontrol(a: &ImportAndroidControlArgs) -> anyhow::Result<Outcome> {
    let cfg = config(&a.output, [1.0; 6]);
    let owned = crate::owned::OwnedDir::open(&a.output.out, OWNER, "--out")?;
    let model = teacher_model(&a.output)?;
    let start = Instant::now();
    let files = input_files(&a.input, &["json", "jsonl"], "AndroidControl")?;
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let staging = StagingDir(std::env::temp_dir().join(format!(
        "sage-androidcontrol-{}-{nanos}",
        std::process::id()
    )));
    let mut builder = DatasetBuilder::new(cfg);
    for (i, f) in files.iter().enumerate() {
        for ep in sage_eval::import_androidcontrol(f, &staging.0.join(i.to_string()))? {
            builder.add_episode(ep);
        }
    }
    let out = finish(builder, &a.output, model.as_ref(), start, owned);
    drop(staging);
    out
}

/// The episode files of `inputs` (files, or folders walked by [`episode_files`]); an
/// error naming the `format` and the extensions when there are none.
fn input_files(inputs: &[PathBuf], exts: &[&str], format: &str) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for p in inputs {
        episode_files(p, exts, &mut files)?;
    }
    let pattern: Vec<String> = exts.iter().map(|e| format!("*.{e}")).collect();
    anyhow::ensure!(
        !files.is_empty(),
        "no {format} episode files ({}) under the given --input paths",
        pattern.join(", ")
    );
    Ok(files)
}

/// Files under `p` (itself when a file) whose extension is one of `exts`, sorted.
fn episode_files(p: &Path, exts: &[&str], out: &mut Vec<PathBuf>) -> anyhow::Result<()> {
    if p.is_file() {
        out.push(p.to_path_buf());
        return Ok(());
    }
    let mut entries: Vec<PathBuf> = std::fs::read_dir(p)
        .with_context(|| format!("reading {}", p.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    entries.sort();
    for e in entries {
        let meta =
            std::fs::symlink_metadata(&e).with_context(|| format!("reading {}", e.display()))?;
        if meta.is_dir() {
            episode_files(&e, exts, out)?;
        } else if meta.is_file()
            && e.extension()
                .and_then(|x| x.to_str())
                .is_some_and(|x| exts.contains(&x))
        {
            out.push(e);
        }
    }
    Ok(())
}

/// The owner of a dataset folder in its manifest (`sage dataset build` and `import`
/// write the same kind of folder).
const OWNER: &str = "dataset";

fn finish(
    builder: DatasetBuilder<'_>,
    o: &OutputArgs,
    model: Option<&Arc<crate::vlm::Vlm>>,
    start: Instant,
    owned: crate::owned::OwnedDir,
) -> anyhow::Result<Outcome> {
    let ds = builder.build()?;
    let teacher: Box<dyn Teacher> = match model {
        Some(vlm) => Box::new(crate::vlm::VlmTeacher::new(
            Arc::clone(vlm),
            o.vlm.vlm_prompts.as_deref(),
        )?),
        None => Box::new(TemplateTeacher),
    };
    let stats: DatasetStats = write_dataset(&ds, &o.out, teacher.as_ref())
        .with_context(|| format!("writing the dataset into {}", o.out.display()))?;
    let stale = owned.finish()?;
    if !stale.is_empty() {
        eprintln!(
            "removed {} stale files of an earlier export from {} (e.g. {})",
            stale.len(),
            o.out.display(),
            sage_graph::safe_io::escape_control(&stale[0])
        );
    }
    let secs = start.elapsed().as_secs_f64();
    if o.json {
        let mut v = serde_json::to_value(&stats)?;
        if let (Some(obj), Some(m)) = (v.as_object_mut(), model) {
            obj.insert("teacher".into(), m.summary());
        }
        print_json(&v)?;
    }
    let total = stats.train.samples + stats.test.samples;
    eprintln!(
        "wrote {} training and {} test samples ({} distinct test records; {} and {} tasks, {} screens, {} images) into {} in {:.2}s ({:.0} samples/s)",
        stats.train.samples,
        stats.test.samples,
        stats.test.records,
        stats.train.tasks,
        stats.test.tasks,
        stats.screens,
        stats.images,
        o.out.display(),
        secs,
        total as f64 / secs.max(1e-9)
    );
    if let Some(m) = model {
        eprintln!("{}", m.summary_line("teacher", "the template"));
    }
    Ok(Outcome::Ok)
}
