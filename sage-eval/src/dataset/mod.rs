//! Step-level datasets: every (goal, trajectory) of L steps gives L+1 step samples (the
//! last one's target is STOP), training samples carry a prior drawn k ~ Cat(w) from the
//! six drift operators, test samples carry every condition plus none, and the exporter
//! writes them in the forms LLaMA-Factory and ms-swift load.
//!
//! Start from [`DatasetBuilder`] (graphs + `perturbed.jsonl` records, and/or imported
//! public episodes) to get a [`Dataset`], then [`write_dataset`] it to a folder.

mod androidcontrol;
mod build;
pub(crate) mod error;
mod export;
mod import;
mod recipe;
mod target;

use std::path::{Component, Path, PathBuf};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sage_perturb::DriftOperator;
use serde::{Deserialize, Serialize};

pub use androidcontrol::import_androidcontrol;
pub use build::{DatasetBuilder, read_perturbed, smart_resize};
pub(crate) use error as err;
pub use error::DatasetResult;
pub use export::{
    DATASET_INFO_FILE, DatasetStats, STATS_FORMAT_VERSION, SplitStats, compute_stats,
    write_dataset, write_records,
};
pub use import::{ImportedEpisode, ImportedStep, import_aitz};
pub use target::{StepAction, action_text, tool_call};

use crate::prompt::PromptVariant;
use crate::sample::{ModelInput, Truth};
use crate::teacher::Checks;
use crate::tool::CoordSystem;

/// The default image budget of an export: LLaMA-Factory's default `image_max_pixels`
/// (768 * 768, hiyouga/LLaMA-Factory `src/llamafactory/hparams/model_args.py` at
/// ff6d4d1). An image of at most this many pixels with sides multiples of 28 passes
/// LLaMA-Factory's `_preprocess_image` (it shrinks only above `image_max_pixels`), the
/// Hugging Face Qwen2-VL processor's and qwen-vl-utils' `smart_resize` (ms-swift's
/// `fetch_image`, `MAX_PIXELS = 16384 * 28 * 28` by default) unchanged, so the pixels a
/// target names are the pixels the model sees. A 1080x1920 screenshot becomes 560x1008.
pub const DEFAULT_MAX_PIXELS: u64 = 768 * 768;

/// The condition name of a sample without a prior (the same as the scorer's).
pub(crate) const NO_PRIOR: &str = "none";

/// The file format the training and test files are written in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExportFormat {
    /// LLaMA-Factory ShareGPT (OpenAI-style `messages`) multimodal JSON (`train.json`,
    /// `test.json`) plus `dataset_info.json`.
    #[default]
    Sharegpt,
    /// ms-swift JSONL (`train.jsonl`, `test.jsonl`), one `{"messages", "images"}` per line.
    Swift,
}

impl ExportFormat {
    /// `sharegpt` or `swift`.
    pub fn as_str(self) -> &'static str {
        match self {
            ExportFormat::Sharegpt => "sharegpt",
            ExportFormat::Swift => "swift",
        }
    }

    /// File extension of the training and test files: `json` or `jsonl`.
    pub fn extension(self) -> &'static str {
        match self {
            ExportFormat::Sharegpt => "json",
            ExportFormat::Swift => "jsonl",
        }
    }
}

/// How the tool and its calls are written into the records.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ToolFormat {
    /// The tool described in prose in the system message, the call as
    /// `<tool_call>\n{"name": "mobile_use", "arguments": {...}}\n</tool_call>` text at the
    /// end of the assistant message (compact arguments). The form the paper's training
    /// uses (Thought, Action, Tool in one answer); the default.
    #[default]
    Text,
    /// Qwen's published `mobile_use` function-call format, exactly: qwen-agent's
    /// `# Tools` block with the `mobile_use` function (the screenshot's size in its
    /// description) in the system message, and the call as `json.dumps` writes it.
    Qwen,
    /// Each framework's own tool columns: the `mobile_use` function in the record's
    /// `tools` column (the framework's template renders it into the system message) and
    /// the call in the framework's call turn. ShareGPT (LLaMA-Factory): the answer is a
    /// `function_call` turn holding the Thought/Decision/Action lines then the
    /// `<tool_call>` block (LLaMA-Factory's `FunctionFormatter` keeps the text around the
    /// block). ms-swift JSON lines: an `assistant` turn with those lines, then a
    /// `tool_call` turn holding the call's JSON (ms-swift merges the two into one answer).
    /// Each file then loads in its own framework only.
    Framework,
}

impl ToolFormat {
    /// `text`, `qwen` or `framework`.
    pub fn as_str(self) -> &'static str {
        match self {
            ToolFormat::Text => "text",
            ToolFormat::Qwen => "qwen",
            ToolFormat::Framework => "framework",
        }
    }
}

/// How tasks are split between training and test.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SplitBy {
    /// Tasks (source priors, imported episodes) are drawn into the test split.
    #[default]
    Task,
    /// Whole apps are drawn into the test split (unseen-app evaluation).
    App,
}

/// Settings of a dataset build.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetConfig {
    /// Prompt variant of the training and test files.
    pub variant: PromptVariant,
    /// File format.
    pub format: ExportFormat,
    /// Coordinate convention of tool calls (stated in every prompt).
    pub coords: CoordSystem,
    /// Fraction of tasks (or apps) in the test split, 0..=1.
    pub test_fraction: f64,
    /// Run seed: the split and the training draws k ~ Cat(w) derive from it.
    pub seed: u64,
    /// Unit of the split.
    pub split_by: SplitBy,
    /// The operator weights w_0..w_5 of the training draw (need not sum to 1).
    pub weights: [f64; 6],
    /// Resize every screenshot with Qwen2-VL's `smart_resize` to at most this many
    /// pixels, sides multiples of 28 (`None`: keep the screenshots as they are); absolute
    /// coordinates are in the exported image's pixels. The default,
    /// [`DEFAULT_MAX_PIXELS`], is a size both frameworks feed Qwen2-VL-family models
    /// unchanged.
    pub max_pixels: Option<u64>,
    /// How the tool and its calls are written (absent in older settings: `text`).
    #[serde(default)]
    pub tool_format: ToolFormat,
}

impl Default for DatasetConfig {
    fn default() -> Self {
        DatasetConfig {
            variant: PromptVariant::FullCot,
            format: ExportFormat::Sharegpt,
            coords: CoordSystem::Abs,
            test_fraction: 0.2,
            seed: 0,
            split_by: SplitBy::Task,
            weights: [1.0; 6],
            max_pixels: Some(DEFAULT_MAX_PIXELS),
            tool_format: ToolFormat::Text,
        }
    }
}

impl DatasetConfig {
    /// Checks the settings.
    pub fn validate(&self) -> DatasetResult<()> {
        if !(0.0..=1.0).contains(&self.test_fraction) {
            return Err(err::config(format!(
                "test fraction {} is outside 0..=1",
                self.test_fraction
            )));
        }
        let sum = self.weights.iter().sum::<f64>();
        // A sum that overflows (1e308 + 1e308) would send every draw to one split.
        if self.weights.iter().any(|w| !w.is_finite() || *w < 0.0) || !sum.is_finite() || sum <= 0.0
        {
            return Err(err::config(format!(
                "operator weights {:?} must be finite, non-negative, not all zero, with a finite sum",
                self.weights
            )));
        }
        if self.max_pixels.is_some_and(|m| m < 28 * 28) {
            return Err(err::config("max pixels must be at least 784 (28x28)"));
        }
        Ok(())
    }
}

/// One exported screen: its XML, screenshot and prompt digest, shared by all samples
/// taken on it.
#[derive(Clone, Debug, PartialEq)]
pub struct ScreenAsset {
    /// The screen's file stem inside the dataset folder, e.g. `com.example/s3`.
    pub key: String,
    /// Where the files go and their sizes.
    pub screen_ref: crate::sample::ScreenRef,
    /// uiautomator XML to write at `screen_ref.xml`.
    pub xml_text: String,
    /// The element list the prompt shows ([`crate::prompt::screen_digest`]).
    pub digest: String,
    /// The screenshot to export, when there is one (an existing, checked file).
    pub image_source: Option<PathBuf>,
}

/// One step sample under one prior condition.
#[derive(Clone, Debug, PartialEq)]
pub struct StepSample {
    /// The task (source prior id or imported episode id).
    pub task: String,
    /// The app package.
    pub app: String,
    /// Step index t (0-based; t = L is the STOP step).
    pub step: usize,
    /// `correct` ... `other`, or `none`.
    pub condition: &'static str,
    /// The operator of the attached prior.
    pub operator: Option<DriftOperator>,
    /// Id of the attached perturbed prior record.
    pub prior_id: Option<String>,
    /// The three checks against the attached prior.
    pub checks: Option<Checks>,
    /// Graph edge index of the target action (`None` for STOP and imported steps).
    pub edge: Option<u32>,
    /// Index of the screen in [`Dataset::screens`].
    pub screen: usize,
    /// What the model sees.
    pub input: ModelInput,
    /// The targets.
    pub truth: Truth,
}

impl StepSample {
    /// `{task}/{step}/{condition}`, the id of the test sample.
    pub fn id(&self) -> String {
        format!("{}/{}/{}", self.task, self.step, self.condition)
    }
}

/// A built dataset, ready to be written.
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    /// The settings it was built with.
    pub config: DatasetConfig,
    /// Every screen the samples refer to.
    pub screens: Vec<ScreenAsset>,
    /// Training samples: one per step, with the prior T_k drawn for it.
    pub train: Vec<StepSample>,
    /// Test samples: every step under every available condition and `none`.
    pub test: Vec<StepSample>,
    /// Tasks of the training split, sorted.
    pub train_tasks: Vec<String>,
    /// Tasks of the test split, sorted.
    pub test_tasks: Vec<String>,
}

/// Checks a relative path read from an input file: not empty, not absolute, no `..`,
/// no drive or root prefix. Returns it as a path.
pub fn safe_relative(path: &str) -> DatasetResult<PathBuf> {
    let refuse = |reason: &str| err::unsafe_path(path, reason);
    if path.trim().is_empty() {
        return Err(refuse("empty path"));
    }
    if path.starts_with('/') || path.starts_with('\\') || path.contains(':') {
        return Err(refuse("absolute paths are not accepted"));
    }
    let p = Path::new(path);
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::Normal(s) => out.push(s),
            Component::CurDir => {}
            Component::ParentDir => return Err(refuse("`..` is not accepted")),
            Component::RootDir | Component::Prefix(_) => {
                return Err(refuse("absolute paths are not accepted"));
            }
        }
    }
    if path.split(['/', '\\']).any(|s| s == "..") {
        return Err(refuse("`..` is not accepted"));
    }
    if out.as_os_str().is_empty() {
        return Err(refuse("empty path"));
    }
    Ok(out)
}

/// Resolves `rel` (checked by [`safe_relative`]) under `base`, refusing any symbolic
/// link on the way (so that the file really lies inside `base`).
pub fn resolve_inside(base: &Path, rel: &str) -> DatasetResult<PathBuf> {
    let rel_path = safe_relative(rel)?;
    let mut cur = base.to_path_buf();
    for c in rel_path.components() {
        cur.push(c);
        if let Ok(meta) = std::fs::symlink_metadata(&cur) {
            if meta.file_type().is_symlink() {
                return Err(err::unsafe_path(
                    rel,
                    format!("{} is a symbolic link", cur.display()),
                ));
            }
        }
    }
    Ok(cur)
}

/// Reads the dataset file `rel` under `base`: the path is checked by [`resolve_inside`]
/// (no `..`, no absolute path, no symbolic link on the way, so an `images` folder that
/// links to `/` is refused), and the file must be a regular file of at most
/// `max_bytes` (`sage_graph::safe_io::read_capped`). `what` names the kind of file in
/// the message.
pub fn read_inside(base: &Path, rel: &str, max_bytes: u64, what: &str) -> DatasetResult<Vec<u8>> {
    let path = resolve_inside(base, rel)?;
    sage_graph::safe_io::read_capped_io(&path, max_bytes, what).map_err(|e| err::io(&path, e))
}

/// A file-name-safe form of `s`: ASCII letters, digits, `.`, `_`, `-`; others become `_`.
pub fn slug(s: &str) -> String {
    let mut out: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if out.is_empty() || out.chars().all(|c| c == '.') {
        out = format!("_{out}");
    }
    out
}

/// FNV-1a 64 of the run seed and the parts: the seed of one item's random choices.
pub(crate) fn item_seed(seed: u64, parts: &[&[u8]]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |b: u8| {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    };
    for b in seed.to_le_bytes() {
        eat(b);
    }
    for p in parts {
        for b in *p {
            eat(*b);
        }
        eat(0xff);
    }
    h
}

/// A `ChaCha8Rng` for one item.
pub(crate) fn item_rng(seed: u64, parts: &[&[u8]]) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(item_seed(seed, parts))
}

#[cfg(test)]
mod tests {
    use super::*;

    // Issue 20, case 4: an `images` folder that links to `/` (and an image
    // `images/etc/shadow`) is refused: nothing outside the dataset is read.
    #[test]
    fn dataset_files_behind_a_link_out_of_the_folder_are_refused() {
        let d = tempfile::tempdir().unwrap();
        std::os::unix::fs::symlink("/", d.path().join("images")).unwrap();
        let e = read_inside(d.path(), "images/etc/hostname", 1 << 20, "image")
            .unwrap_err()
            .to_string();
        assert!(e.contains("symbolic link"), "{e}");
        std::fs::create_dir_all(d.path().join("screens")).unwrap();
        std::os::unix::fs::symlink("/dev/zero", d.path().join("screens/a.png")).unwrap();
        assert!(read_inside(d.path(), "screens/a.png", 1 << 20, "image").is_err());
        std::fs::write(d.path().join("screens/b.png"), b"12345").unwrap();
        assert_eq!(
            read_inside(d.path(), "screens/b.png", 5, "image").unwrap(),
            b"12345"
        );
        let e = read_inside(d.path(), "screens/b.png", 4, "image")
            .unwrap_err()
            .to_string();
        assert!(e.contains("b.png") && e.contains("limit of 4 bytes"), "{e}");
    }

    #[test]
    fn unsafe_paths_are_refused() {
        for bad in [
            "",
            "/etc/passwd",
            "../x.png",
            "a/../../x",
            "C:\\x.png",
            "\\\\server\\x",
            "a/..\\..\\b",
        ] {
            assert!(safe_relative(bad).is_err(), "{bad}");
        }
        assert_eq!(
            safe_relative("./shots/a.png").unwrap(),
            PathBuf::from("shots/a.png")
        );
    }

    #[test]
    fn slugs_are_file_names() {
        assert_eq!(slug("com.example/app"), "com.example_app");
        assert_eq!(slug(".."), "_..");
        assert_eq!(slug(""), "_");
    }

    #[test]
    fn seeds_differ_by_item() {
        assert_ne!(item_seed(1, &[b"a"]), item_seed(1, &[b"b"]));
        assert_ne!(item_seed(1, &[b"a"]), item_seed(2, &[b"a"]));
        assert_ne!(item_seed(1, &[b"ab", b"c"]), item_seed(1, &[b"a", b"bc"]));
    }
}
