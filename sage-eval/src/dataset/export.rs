//! Writing a [`Dataset`] to a folder: training and test files (LLaMA-Factory ShareGPT
//! JSON or ms-swift JSONL), `test_samples.jsonl`, screens, screenshots, `stats.json`.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::io::Write;

use sage_graph::safe_io::{AtomicFile, into_io_error};
use std::path::{Component, Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::EvalError;

use super::{
    Dataset, DatasetConfig, DatasetResult, ExportFormat, NO_PRIOR, StepSample, ToolFormat, err,
    safe_relative,
};
use crate::prompt::{
    ChatMessage, Response, assistant_message, build_prompt, framework_system_prompt,
    framework_tools, qwen_system_prompt, render_response, render_tool_call, render_tool_call_qwen,
    tool_call_json,
};
use crate::sample::{SAMPLE_FORMAT_VERSION, TestSample};
use crate::teacher::{Teacher, TeacherContext};

/// Version of the `stats.json` format.
pub const STATS_FORMAT_VERSION: u32 = 1;

/// The LLaMA-Factory registry file written next to ShareGPT data.
pub const DATASET_INFO_FILE: &str = "dataset_info.json";

/// Counts of one split (the dataset-statistics table).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SplitStats {
    /// Step samples (steps x conditions), as `test_samples.jsonl` lists them.
    pub samples: usize,
    /// Records of the split's framework file (`train.json`, `test.json`, ...): the test
    /// file holds one record per distinct (step, prompt, answer), with the conditions
    /// that share it in its `meta.conditions` ([`write_dataset`] counts them; 0 when
    /// only [`compute_stats`] ran).
    #[serde(default)]
    pub records: usize,
    /// Distinct tasks.
    pub tasks: usize,
    /// Distinct (task, step) pairs.
    pub steps: usize,
    /// Records per condition (`correct` ... `other`, `none`).
    pub by_condition: BTreeMap<String, usize>,
    /// Records per label (`FOLLOW`, `PARTIAL`, `IGNORE`, `none` without prior).
    pub by_label: BTreeMap<String, usize>,
    /// Records per target action kind (`click`, `swipe`, ..., `terminate`).
    pub by_action: BTreeMap<String, usize>,
}

/// `stats.json`: the settings and the counts per split, condition and label.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetStats {
    /// Format version ([`STATS_FORMAT_VERSION`]).
    pub format_version: u32,
    /// The settings.
    pub config: DatasetConfig,
    /// Screens written (XML files).
    pub screens: usize,
    /// Screenshots written.
    pub images: usize,
    /// Training split.
    pub train: SplitStats,
    /// Test split.
    pub test: SplitStats,
}

fn split_stats(samples: &[StepSample]) -> SplitStats {
    let mut s = SplitStats {
        samples: samples.len(),
        ..SplitStats::default()
    };
    let mut tasks = BTreeSet::new();
    let mut steps = BTreeSet::new();
    for x in samples {
        tasks.insert(x.task.as_str());
        steps.insert((x.task.as_str(), x.step));
        *s.by_condition.entry(x.condition.to_string()).or_default() += 1;
        let label = x.truth.label.map_or(NO_PRIOR, |l| l.as_str());
        *s.by_label.entry(label.to_string()).or_default() += 1;
        let kind = serde_json::to_value(&x.truth.tool)
            .ok()
            .and_then(|v| v.get("action").and_then(|a| a.as_str()).map(str::to_string))
            .unwrap_or_default();
        *s.by_action.entry(kind).or_default() += 1;
    }
    s.tasks = tasks.len();
    s.steps = steps.len();
    s
}

/// The statistics of a dataset.
pub fn compute_stats(ds: &Dataset) -> DatasetStats {
    DatasetStats {
        format_version: STATS_FORMAT_VERSION,
        config: ds.config.clone(),
        screens: ds.screens.len(),
        images: ds
            .screens
            .iter()
            .filter(|s| s.screen_ref.image.is_some())
            .count(),
        train: split_stats(&ds.train),
        test: split_stats(&ds.test),
    }
}

#[derive(Serialize)]
struct Record<'a> {
    messages: &'a [ChatMessage],
    images: &'a [String],
    /// `--tool-format framework`: the tool list (a JSON string), for the framework's
    /// template to render.
    #[serde(skip_serializing_if = "Option::is_none")]
    tools: Option<&'a str>,
    meta: RecordMeta<'a>,
}

/// The `meta` column of a record: which step it is, under which conditions, and the
/// size of its image. Both frameworks drop columns they do not know (ms-swift's
/// `RowPreprocessor.remove_useless_columns`, LLaMA-Factory's `align_dataset`), so it
/// never reaches the model.
#[derive(Serialize)]
struct RecordMeta<'a> {
    task: &'a str,
    step: usize,
    /// Every condition whose record is identical to this one (one for training records).
    conditions: Vec<&'static str>,
    /// Size of the image the record shows (the exported screenshot), in pixels.
    image_width: u32,
    image_height: u32,
    coords: &'static str,
}

fn teacher_thought(
    ds: &Dataset,
    s: &StepSample,
    teacher: &dyn Teacher,
) -> DatasetResult<Option<String>> {
    if !ds.config.variant.has_thought() {
        return Ok(None);
    }
    let id = format!("{}/{}", s.task, s.step);
    let ctx = TeacherContext {
        sample: &id,
        goal: &s.input.goal,
        history: &s.input.history,
        prior: s.input.prior.as_ref(),
        checks: s.checks.as_ref(),
        label: s.truth.label,
        trusted: &s.truth.trusted,
        action_text: &s.truth.action_text,
    };
    teacher.thought(&ctx).map(Some)
}

/// One record to write: the sample it came from, its messages and the conditions it
/// stands for.
struct Rendered<'a> {
    sample: &'a StepSample,
    prompt: crate::prompt::Prompt,
    tools: Option<String>,
    conditions: Vec<&'static str>,
}

/// Tokens the frameworks' chat templates add beyond the record's own text: the role
/// markers of every turn (`<|im_start|>assistant\n` ... `<|im_end|>\n`), and the
/// prompt LLaMA-Factory's `QwenToolUtils` or ms-swift's hermes agent template wraps a
/// `tools` column in (about 600 bytes with 0.9.5 and 4.6.0).
const TEMPLATE_TOKENS_PER_TURN: usize = 8;
const TEMPLATE_TOKENS_TOOLS: usize = 1024;

/// The training recipes' `cutoff_len` / `max_length` when every record is short: the
/// common 4096; longer records raise it (see [`cutoff_for`]).
pub(crate) const MIN_CUTOFF_LEN: usize = 4096;

/// An upper bound of a record's length in tokens for a Qwen2-VL-family model: every
/// image's `<|image_pad|>` tokens at the size the processors can feed at most (each
/// side rounded up to a multiple of 28, one token per 28x28 pixels, plus
/// `<|vision_start|>`/`<|vision_end|>`), the UTF-8 bytes of the text (a byte-level BPE
/// token, as Qwen2's, is never shorter than one byte), and the chat template's own
/// tokens.
fn token_bound(r: &Rendered<'_>) -> usize {
    let screen = &r.sample.input.screen;
    let side = |v: u32| (v as usize).div_ceil(28);
    let image = side(screen.width) * side(screen.height) + 2;
    let text: usize = r
        .prompt
        .messages
        .iter()
        .map(|m| m.content.len() + m.role.len() + TEMPLATE_TOKENS_PER_TURN)
        .sum();
    let tools = r
        .tools
        .as_ref()
        .map_or(0, |t| t.len() + TEMPLATE_TOKENS_TOOLS);
    r.prompt.images.len() * image + text + tools + TEMPLATE_TOKENS_PER_TURN
}

/// The recipes' `cutoff_len` / `max_length` for records of at most `longest` tokens
/// ([`token_bound`]): [`MIN_CUTOFF_LEN`], or `longest` rounded up to a multiple of 1024,
/// so that neither framework truncates a record (LLaMA-Factory) or drops it (ms-swift's
/// default `truncation_strategy: delete`).
pub(crate) fn cutoff_for(longest: usize) -> usize {
    longest
        .div_ceil(1024)
        .saturating_mul(1024)
        .max(MIN_CUTOFF_LEN)
}

/// Renders one split's records. With `merge`, records of the same (task, step) whose
/// messages and images are identical (the prompt does not show the prior, or two
/// conditions happen to give the same prompt and answer) become one record listing all
/// their conditions, in first-seen order.
fn render_split<'a>(
    ds: &Dataset,
    samples: &'a [StepSample],
    teacher: &dyn Teacher,
    merge: bool,
) -> DatasetResult<Vec<Rendered<'a>>> {
    let variant = ds.config.variant;
    let mut out: Vec<Rendered<'a>> = Vec::with_capacity(samples.len());
    // (task, step) -> indices in `out`; samples of one step are adjacent in practice,
    // but the map does not rely on it.
    let mut by_step: HashMap<(&str, usize), Vec<usize>> = HashMap::new();
    for s in samples {
        let digest = ds.screens.get(s.screen).map(|a| a.digest.as_str());
        let mut prompt = build_prompt(&s.input, variant, digest);
        let thought = teacher_thought(ds, s, teacher)?;
        let answer = render_response(
            variant,
            &Response {
                thought: thought.as_deref(),
                label: s.truth.label,
                trusted: &s.truth.trusted,
                action_text: &s.truth.action_text,
                tool: &s.truth.tool,
            },
        );
        let screen = &s.input.screen;
        let text_call = render_tool_call(&s.truth.tool);
        let head = answer
            .strip_suffix(&text_call)
            .unwrap_or(&answer)
            .to_string();
        let mut tools = None;
        match ds.config.tool_format {
            ToolFormat::Text => prompt.messages.push(assistant_message(answer)),
            ToolFormat::Qwen => {
                if let Some(m) = prompt.messages.first_mut() {
                    m.content = qwen_system_prompt(variant, screen.width, screen.height);
                }
                let call = render_tool_call_qwen(&s.truth.tool);
                prompt
                    .messages
                    .push(assistant_message(format!("{head}{call}")));
            }
            ToolFormat::Framework => {
                if let Some(m) = prompt.messages.first_mut() {
                    m.content = framework_system_prompt(variant);
                }
                tools = Some(framework_tools(screen.width, screen.height));
                if ds.config.format == ExportFormat::Sharegpt {
                    // LLaMA-Factory: turns alternate (user, then assistant or
                    // function_call), so the answer is one function_call turn; its
                    // FunctionFormatter parses the <tool_call> block and keeps the text
                    // before it.
                    let call = render_tool_call_qwen(&s.truth.tool);
                    prompt.messages.push(ChatMessage {
                        role: "function_call".into(),
                        content: format!("{head}{call}"),
                    });
                } else {
                    // ms-swift: the lines, then the call's JSON, which its template turns
                    // into a <tool_call> block and merges into the assistant turn.
                    prompt.messages.push(assistant_message(head));
                    prompt.messages.push(ChatMessage {
                        role: "tool_call".into(),
                        content: tool_call_json(&s.truth.tool),
                    });
                }
            }
        }
        if merge {
            let seen = by_step.entry((s.task.as_str(), s.step)).or_default();
            if let Some(&i) = seen
                .iter()
                .find(|&&i| out[i].prompt == prompt && out[i].tools == tools)
            {
                out[i].conditions.push(s.condition);
                continue;
            }
            seen.push(out.len());
        }
        out.push(Rendered {
            sample: s,
            prompt,
            tools,
            conditions: vec![s.condition],
        });
    }
    Ok(out)
}

/// Writes one split's records. `array` writes a JSON array (ShareGPT), else JSON lines.
/// Returns the number of records written and the longest record's [`token_bound`].
fn write_split(
    ds: &Dataset,
    samples: &[StepSample],
    teacher: &dyn Teacher,
    out: &mut dyn Write,
    array: bool,
    merge: bool,
) -> DatasetResult<(usize, usize)> {
    let io = |e: std::io::Error| err::io("<output>", e);
    let records = render_split(ds, samples, teacher, merge)?;
    if array {
        out.write_all(b"[").map_err(io)?;
    }
    let mut buf = Vec::with_capacity(8192);
    for (i, r) in records.iter().enumerate() {
        buf.clear();
        if array {
            buf.extend_from_slice(if i == 0 { b"\n" } else { b",\n" });
        }
        let screen = &r.sample.input.screen;
        serde_json::to_writer(
            &mut buf,
            &Record {
                messages: &r.prompt.messages,
                images: &r.prompt.images,
                tools: r.tools.as_deref(),
                meta: RecordMeta {
                    task: &r.sample.task,
                    step: r.sample.step,
                    conditions: r.conditions.clone(),
                    image_width: screen.width,
                    image_height: screen.height,
                    coords: r.sample.input.coords.as_str(),
                },
            },
        )
        .map_err(|e| err::io("<output>", e.into()))?;
        if !array {
            buf.push(b'\n');
        }
        out.write_all(&buf).map_err(io)?;
    }
    if array {
        out.write_all(if records.is_empty() { b"]\n" } else { b"\n]\n" })
            .map_err(io)?;
    }
    let longest = records.iter().map(token_bound).max().unwrap_or(0);
    Ok((records.len(), longest))
}

/// Writes `test_samples.jsonl`: one [`TestSample`] per test record, in the order of the
/// test file.
fn write_test_samples(ds: &Dataset, out: &mut dyn Write) -> DatasetResult<()> {
    let mut buf = Vec::with_capacity(4096);
    for s in &ds.test {
        buf.clear();
        let t = TestSample {
            format_version: SAMPLE_FORMAT_VERSION,
            id: s.id(),
            task: s.task.clone(),
            step: s.step,
            condition: s.condition.to_string(),
            input: s.input.clone(),
            truth: s.truth.clone(),
        };
        serde_json::to_writer(&mut buf, &t).map_err(|e| err::io("<output>", e.into()))?;
        buf.push(b'\n');
        out.write_all(&buf).map_err(|e| err::io("<output>", e))?;
    }
    Ok(())
}

/// Writes the records of the training file, the test file and `test_samples.jsonl` to
/// the given writers (no screens, no images): what [`write_dataset`] does besides
/// copying files, and what the throughput benchmark measures.
pub fn write_records(
    ds: &Dataset,
    teacher: &dyn Teacher,
    train: &mut dyn Write,
    test: &mut dyn Write,
    test_samples: &mut dyn Write,
) -> DatasetResult<()> {
    let array = ds.config.format == ExportFormat::Sharegpt;
    write_split(ds, &ds.train, teacher, train, array, false)?;
    write_split(ds, &ds.test, teacher, test, array, true)?;
    write_test_samples(ds, test_samples)
}

/// `out/rel` after checking `rel` and every existing component for symbolic links;
/// missing folders are created. Nothing is ever written outside `out`.
fn inside(out: &Path, rel: &str) -> DatasetResult<PathBuf> {
    let rel_path = safe_relative(rel)?;
    let comps: Vec<Component> = rel_path.components().collect();
    let mut cur = out.to_path_buf();
    for (i, c) in comps.iter().enumerate() {
        cur.push(c);
        match std::fs::symlink_metadata(&cur) {
            Ok(m) if m.file_type().is_symlink() => {
                return Err(err::unsafe_path(
                    rel,
                    format!(
                        "{} is a symbolic link; refusing to write through it",
                        cur.display()
                    ),
                ));
            }
            Ok(m) if i + 1 < comps.len() && !m.is_dir() => {
                return Err(err::unsafe_path(
                    rel,
                    format!("{} exists and is not a folder", cur.display()),
                ));
            }
            Err(_) if i + 1 < comps.len() => {
                std::fs::create_dir(&cur).map_err(|e| err::io(&cur, e))?;
            }
            Ok(_) | Err(_) => {}
        }
    }
    Ok(cur)
}

/// An output file of the dataset, written atomically (temporary file in its folder,
/// renamed into place by [`finish`]): a killed export leaves no cut file.
fn create(out: &Path, rel: &str) -> DatasetResult<(PathBuf, AtomicFile)> {
    let path = inside(out, rel)?;
    let f = AtomicFile::create(&path).map_err(|e| err::io(&path, into_io_error(e)))?;
    Ok((path, f))
}

fn finish(path: &Path, w: AtomicFile) -> DatasetResult<()> {
    w.commit().map_err(|e| err::io(path, into_io_error(e)))
}

/// Re-labels an `<output>` I/O error with the file it concerns.
fn at(path: &Path, e: EvalError) -> EvalError {
    match e {
        EvalError::Io { path: p, source } if p.as_os_str() == "<output>" => err::io(path, source),
        other => other,
    }
}

/// Writes the whole dataset into `out` (created when missing):
/// `train.{json,jsonl}`, `test.{json,jsonl}`, `dataset_info.json`,
/// `test_samples.jsonl`, `screens/<app>/<screen>.xml`, `images/<app>/<screen>.<ext>`,
/// `stats.json`, and the recipes `README.md`, `llamafactory_sft.yaml`, `swift_sft.sh`. Screenshots are copied, or resized when `max_pixels` asks for it.
pub fn write_dataset(
    ds: &Dataset,
    out: &Path,
    teacher: &dyn Teacher,
) -> DatasetResult<DatasetStats> {
    std::fs::create_dir_all(out).map_err(|e| err::io(out, e))?;
    for asset in &ds.screens {
        let (path, mut w) = create(out, &asset.screen_ref.xml)?;
        w.write_all(asset.xml_text.as_bytes())
            .map_err(|e| err::io(&path, e))?;
        finish(&path, w)?;
        if let (Some(rel), Some(src)) = (&asset.screen_ref.image, &asset.image_source) {
            let dest = inside(out, rel)?;
            export_image(src, &dest, asset.screen_ref.width, asset.screen_ref.height)?;
        }
    }
    let ext = ds.config.format.extension();
    let array = ds.config.format == ExportFormat::Sharegpt;
    let mut written = [0usize; 2];
    let mut longest = 0;
    for (n, (name, samples)) in [("train", &ds.train), ("test", &ds.test)]
        .into_iter()
        .enumerate()
    {
        let (path, mut w) = create(out, &format!("{name}.{ext}"))?;
        let (records, bound) =
            write_split(ds, samples, teacher, &mut w, array, n == 1).map_err(|e| at(&path, e))?;
        written[n] = records;
        longest = longest.max(bound);
        finish(&path, w)?;
    }
    let (path, mut w) = create(out, "test_samples.jsonl")?;
    write_test_samples(ds, &mut w).map_err(|e| at(&path, e))?;
    finish(&path, w)?;
    // LLaMA-Factory reads JSON and JSON lines alike: the registry is written for both
    // formats, so that every export has a recipe for both frameworks.
    if let Some(info) = super::recipe::dataset_info(ds) {
        write_json(out, DATASET_INFO_FILE, &info)?;
    }
    let mut stats = compute_stats(ds);
    stats.train.records = written[0];
    stats.test.records = written[1];
    write_json(out, "stats.json", &stats)?;
    for (name, text) in super::recipe::recipes(ds, &stats, cutoff_for(longest)) {
        let (path, mut w) = create(out, name)?;
        w.write_all(text.as_bytes())
            .map_err(|e| err::io(&path, e))?;
        finish(&path, w)?;
    }
    Ok(stats)
}

fn write_json<T: Serialize>(out: &Path, rel: &str, value: &T) -> DatasetResult<()> {
    let (path, mut w) = create(out, rel)?;
    serde_json::to_writer_pretty(&mut w, value).map_err(|e| err::io(&path, e.into()))?;
    w.write_all(b"\n").map_err(|e| err::io(&path, e))?;
    finish(&path, w)
}

/// Copies `src` to `dest`, or resizes it to `width` x `height` (PNG) when its size differs.
fn export_image(src: &Path, dest: &Path, width: u32, height: u32) -> DatasetResult<()> {
    let img_err = |path: &Path, e: image::ImageError| err::image(path, e);
    // A regular file of bounded size only (no device, FIFO or huge file is read).
    let bytes =
        sage_graph::safe_io::read_capped_io(src, sage_graph::safe_io::MAX_IMAGE_BYTES, "image")
            .map_err(|e| err::io(src, e))?;
    let reader = image::ImageReader::new(std::io::Cursor::new(&bytes[..]))
        .with_guessed_format()
        .map_err(|e| err::io(src, e))?;
    let (w, h) = reader.into_dimensions().map_err(|e| img_err(src, e))?;
    let mut w_out = AtomicFile::create(dest).map_err(|e| err::io(dest, into_io_error(e)))?;
    if (w, h) == (width, height) {
        w_out.write_all(&bytes).map_err(|e| err::io(dest, e))?;
        return finish(dest, w_out);
    }
    let img = image::load_from_memory(&bytes).map_err(|e| img_err(src, e))?;
    let resized = img.resize_exact(width, height, image::imageops::FilterType::Triangle);
    let mut png = std::io::Cursor::new(Vec::new());
    resized
        .write_to(&mut png, image::ImageFormat::Png)
        .map_err(|e| img_err(dest, e))?;
    w_out
        .write_all(png.get_ref())
        .map_err(|e| err::io(dest, e))?;
    finish(dest, w_out)
}
