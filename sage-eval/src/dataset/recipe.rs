//! The recipes written into every export: LLaMA-Factory's `dataset_info.json` and a
//! training YAML, the matching `swift sft` command, and a `README.md` that states the
//! image sizes and coordinates the records use.
//!
//! The recipes are generated from the dataset's settings only (no absolute paths, no
//! clock), so that two exports of the same inputs and seed stay byte-identical. Both
//! recipes resolve the records' relative image paths against the export folder:
//! LLaMA-Factory through `dataset_dir` (its `media_dir` defaults to it,
//! `src/llamafactory/hparams/data_args.py` at hiyouga/LLaMA-Factory ff6d4d1), ms-swift
//! through the `ROOT_IMAGE_DIR` environment variable (`swift/template/vision_utils.py`
//! at modelscope/ms-swift 3602360; without it ms-swift resolves against the working
//! directory, and a path that does not exist there is tried as base64 and fails as a
//! misleading `PIL.UnidentifiedImageError`).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use super::export::DatasetStats;
use super::{DEFAULT_MAX_PIXELS, Dataset, ExportFormat, ToolFormat};
use crate::tool::CoordSystem;

/// The model the recipes name: a placeholder the user edits.
const MODEL_PLACEHOLDER: &str = "Qwen/Qwen2.5-VL-7B-Instruct";

/// The distinct sizes of the exported images, with how many screens have each.
fn image_sizes(ds: &Dataset) -> BTreeMap<(u32, u32), usize> {
    let mut sizes = BTreeMap::new();
    for s in ds.screens.iter().filter(|s| s.screen_ref.image.is_some()) {
        *sizes
            .entry((s.screen_ref.width, s.screen_ref.height))
            .or_default() += 1;
    }
    sizes
}

/// The `image_max_pixels` (LLaMA-Factory) and `MAX_PIXELS` (ms-swift) under which every
/// exported image is fed as it is: the export's budget, or with the original sizes the
/// largest image's area (LLaMA-Factory shrinks only images above it).
fn image_budget(ds: &Dataset) -> u64 {
    ds.config.max_pixels.unwrap_or_else(|| {
        image_sizes(ds)
            .keys()
            .map(|&(w, h)| u64::from(w) * u64::from(h))
            .max()
            .unwrap_or(DEFAULT_MAX_PIXELS)
            .max(DEFAULT_MAX_PIXELS)
    })
}

/// Which frameworks load the export's files: both, except with `--tool-format
/// framework`, whose ShareGPT files hold LLaMA-Factory's `function_call` turns and whose
/// JSON lines hold ms-swift's `tool_call` turns. (LLaMA-Factory, ms-swift.)
fn frameworks(ds: &Dataset) -> (bool, bool) {
    match (ds.config.tool_format, ds.config.format) {
        (ToolFormat::Framework, ExportFormat::Sharegpt) => (true, false),
        (ToolFormat::Framework, ExportFormat::Swift) => (false, true),
        _ => (true, true),
    }
}

/// `dataset_info.json`: LLaMA-Factory's registry of `sage_train` and `sage_test`
/// (`None` when LLaMA-Factory cannot read the export's files). With `--tool-format
/// framework` it names the `tools` column and the `function_call` tag.
pub(crate) fn dataset_info(ds: &Dataset) -> Option<serde_json::Value> {
    if !frameworks(ds).0 {
        return None;
    }
    let ext = ds.config.format.extension();
    let framework = ds.config.tool_format == ToolFormat::Framework;
    let entry = |file: String| {
        let mut e = serde_json::json!({
            "file_name": file,
            "formatting": "sharegpt",
            "columns": {"messages": "messages", "images": "images"},
            "tags": {
                "role_tag": "role",
                "content_tag": "content",
                "user_tag": "user",
                "assistant_tag": "assistant",
                "system_tag": "system"
            }
        });
        if framework {
            e["columns"]["tools"] = "tools".into();
            e["tags"]["function_tag"] = "function_call".into();
            e["tags"]["observation_tag"] = "observation".into();
        }
        e
    };
    Some(serde_json::json!({
        "sage_train": entry(format!("train.{ext}")),
        "sage_test": entry(format!("test.{ext}")),
    }))
}

/// The LLaMA-Factory training YAML (`llamafactory-cli train llamafactory_sft.yaml`, run
/// from the export folder).
fn llamafactory_yaml(ds: &Dataset, cutoff: usize) -> String {
    let budget = image_budget(ds);
    let mut y = String::with_capacity(1024);
    y.push_str(
        "# LLaMA-Factory LoRA fine-tuning of a Qwen2.5-VL model on this export.\n\
         # Run from this folder:  llamafactory-cli train llamafactory_sft.yaml\n\
         # Edit model_name_or_path (any Qwen2-VL / Qwen2.5-VL checkpoint) and the batch sizes.\n\
         \n### model\n",
    );
    let _ = writeln!(
        y,
        "model_name_or_path: {MODEL_PLACEHOLDER}  # placeholder: edit"
    );
    let _ = writeln!(
        y,
        "# every image of this export has at most {budget} pixels: LLaMA-Factory feeds it unchanged"
    );
    let _ = writeln!(y, "image_max_pixels: {budget}");
    y.push_str(
        "trust_remote_code: true\n\
         \n### method\n\
         stage: sft\n\
         do_train: true\n\
         finetuning_type: lora\n\
         lora_rank: 8\n\
         lora_target: all\n\
         freeze_vision_tower: true\n\
         \n### dataset\n\
         dataset_dir: .\n\
         dataset: sage_train\n\
         eval_dataset: sage_test\n\
         template: qwen2_vl\n",
    );
    let _ = writeln!(
        y,
        "# no record is longer (image tokens + text bytes + template): none is truncated\n\
         cutoff_len: {cutoff}"
    );
    y.push_str(
        "overwrite_cache: true\n\
         preprocessing_num_workers: 4\n\
         \n### output\n\
         output_dir: saves/sage-lora\n\
         logging_steps: 10\n\
         save_steps: 500\n\
         overwrite_output_dir: true\n\
         report_to: none\n\
         \n### train\n\
         per_device_train_batch_size: 1\n\
         gradient_accumulation_steps: 8\n\
         learning_rate: 1.0e-4\n\
         num_train_epochs: 3.0\n\
         lr_scheduler_type: cosine\n\
         warmup_ratio: 0.1\n\
         bf16: true\n\
         \n### eval\n\
         per_device_eval_batch_size: 1\n\
         eval_strategy: steps\n\
         eval_steps: 500\n",
    );
    y
}

/// The `swift sft` command (a POSIX shell script; extra arguments are passed on).
fn swift_script(ds: &Dataset, cutoff: usize) -> String {
    let ext = ds.config.format.extension();
    let mut s = String::with_capacity(1024);
    s.push_str(
        "#!/bin/sh\n\
         # ms-swift LoRA fine-tuning of a Qwen2.5-VL model on this export.\n\
         # Run from anywhere:  MODEL=Qwen/Qwen2.5-VL-7B-Instruct sh swift_sft.sh [more swift sft flags]\n\
         set -eu\n\
         DIR=$(cd \"$(dirname \"$0\")\" && pwd)\n",
    );
    let _ = writeln!(s, "MODEL=${{MODEL:-{MODEL_PLACEHOLDER}}}");
    s.push_str(
        "# Image paths in the records are relative to this folder. ms-swift resolves them\n\
         # against ROOT_IMAGE_DIR (else the working directory, and a missing file then fails\n\
         # as a misleading PIL.UnidentifiedImageError).\n\
         export ROOT_IMAGE_DIR=\"$DIR\"\n",
    );
    if let Some(m) = ds.config.max_pixels {
        let _ = writeln!(
            s,
            "# every image has at most {m} pixels, sides multiples of 28: fed unchanged\n\
             export MAX_PIXELS={m}"
        );
    }
    // With the tools column, the call turns are rendered by the hermes agent template
    // (Qwen2.5-VL's default in ms-swift, named so that it does not depend on the default).
    let agent = if ds.config.tool_format == ToolFormat::Framework {
        "--agent_template hermes \\\n  "
    } else {
        ""
    };
    let _ = write!(
        s,
        "swift sft \\\n  \
         --model \"$MODEL\" \\\n  \
         --dataset \"$DIR/train.{ext}\" \\\n  \
         --val_dataset \"$DIR/test.{ext}\" \\\n  \
         --tuner_type lora \\\n  \
         --lora_rank 8 \\\n  \
         --target_modules all-linear \\\n  \
         --freeze_vit true \\\n  \
         --torch_dtype bfloat16 \\\n  \
         --num_train_epochs 3 \\\n  \
         --per_device_train_batch_size 1 \\\n  \
         --per_device_eval_batch_size 1 \\\n  \
         --gradient_accumulation_steps 8 \\\n  \
         --learning_rate 1e-4 \\\n  \
         --max_length {cutoff} \\\n  \
         {agent}--output_dir \"$DIR/output-swift\" \\\n  \
         \"$@\"\n"
    );
    s
}

/// `README.md`: what the export holds, the image sizes and coordinates, and how to train.
fn readme(ds: &Dataset, stats: &DatasetStats) -> String {
    let ext = ds.config.format.extension();
    let sizes = image_sizes(ds);
    let budget = image_budget(ds);
    let mut r = String::with_capacity(2048);
    r.push_str("# sage step-level dataset\n\n");
    let _ = writeln!(
        r,
        "Variant `{}`, format `{}`, coordinates `{}`, tool format `{}`, seed {}.\n",
        ds.config.variant.as_str(),
        ds.config.format.as_str(),
        ds.config.coords.as_str(),
        ds.config.tool_format.as_str(),
        ds.config.seed
    );
    let _ = writeln!(
        r,
        "- `train.{ext}`: {} records ({} steps of {} tasks).",
        stats.train.records, stats.train.steps, stats.train.tasks
    );
    let _ = writeln!(
        r,
        "- `test.{ext}`: {} records: one per test step and distinct prompt; the {} step \
         samples under every condition are in `test_samples.jsonl` (for `sage eval`), and \
         each record's `meta.conditions` lists the conditions it stands for.",
        stats.test.records, stats.test.samples
    );
    r.push_str("\n## Images and coordinates\n\n");
    if sizes.is_empty() {
        r.push_str("The records have no images.\n");
    } else {
        let list: Vec<String> = sizes
            .iter()
            .map(|((w, h), n)| format!("{w}x{h} ({n} screens)"))
            .collect();
        let _ = writeln!(r, "Image sizes: {}.", list.join(", "));
        let _ = writeln!(
            r,
            "Each record's `meta.image_width` and `meta.image_height` give its image's size."
        );
    }
    match (ds.config.max_pixels, ds.config.coords) {
        (Some(m), CoordSystem::Abs) => {
            let _ = writeln!(
                r,
                "\nImages were resized with Qwen2-VL's `smart_resize` to at most {m} pixels, \
                 sides multiples of 28: LLaMA-Factory (with `image_max_pixels: {m}` or more) and \
                 ms-swift (qwen-vl-utils) feed them to Qwen2-VL-family models unchanged, so the \
                 absolute coordinates of the tool calls are pixels of the image the model sees."
            );
        }
        (Some(m), _) => {
            let _ = writeln!(
                r,
                "\nImages were resized with Qwen2-VL's `smart_resize` to at most {m} pixels, \
                 sides multiples of 28. Coordinates are relative and do not depend on the size."
            );
        }
        (None, CoordSystem::Abs) => {
            r.push_str(
                "\nImages keep their original size. Qwen2-VL-family processors round every side \
                 to a multiple of 28 (and LLaMA-Factory shrinks images above `image_max_pixels`), \
                 so absolute coordinates can be off by the rounding: export without \
                 `--original-size` to avoid it.\n",
            );
        }
        (None, _) => {
            r.push_str(
                "\nImages keep their original size; coordinates are relative and do not depend \
                 on it.\n",
            );
        }
    }
    let (lf, swift) = frameworks(ds);
    if !(lf && swift) {
        let _ = writeln!(
            r,
            "\nTool format `framework`: the `tools` column holds the `mobile_use` function and \
             the answer is {}, so these files are for {} only (export with `--format {}` for \
             the other framework).",
            if lf {
                "a `function_call` turn (LLaMA-Factory's sharegpt tool form)"
            } else {
                "an `assistant` turn then a `tool_call` turn (ms-swift's agent form)"
            },
            if lf { "LLaMA-Factory" } else { "ms-swift" },
            if lf { "swift" } else { "sharegpt" }
        );
    }
    if lf {
        r.push_str("\n## LLaMA-Factory\n\n");
        let _ = writeln!(
            r,
            "`dataset_info.json` registers `sage_train` and `sage_test`; `llamafactory_sft.yaml` \
         trains on them (`image_max_pixels: {budget}`). Edit `model_name_or_path`, then run \
         from this folder:\n\n```sh\nCUDA_VISIBLE_DEVICES=0 llamafactory-cli train llamafactory_sft.yaml\n```"
        );
    }
    if swift {
        r.push_str("\n## ms-swift\n\n");
        r.push_str(
            "`swift_sft.sh` runs `swift sft` on the same files with `ROOT_IMAGE_DIR` set to this \
         folder (image paths are relative to it; without it ms-swift looks in the working \
         directory and reports a missing image as `PIL.UnidentifiedImageError`):\n\n\
         ```sh\nCUDA_VISIBLE_DEVICES=0 MODEL=Qwen/Qwen2.5-VL-7B-Instruct sh swift_sft.sh\n```\n",
        );
    }
    r
}

/// The recipe files of an export: (file name, contents); with `--tool-format framework`
/// only the recipe of the framework that reads the files. `cutoff` is the recipes'
/// `cutoff_len` / `max_length` (at least the longest record).
pub(crate) fn recipes(
    ds: &Dataset,
    stats: &DatasetStats,
    cutoff: usize,
) -> Vec<(&'static str, String)> {
    let (lf, swift) = frameworks(ds);
    let mut out = vec![("README.md", readme(ds, stats))];
    if lf {
        out.push(("llamafactory_sft.yaml", llamafactory_yaml(ds, cutoff)));
    }
    if swift {
        out.push(("swift_sft.sh", swift_script(ds, cutoff)));
    }
    out
}
