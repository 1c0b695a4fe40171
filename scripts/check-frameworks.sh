#!/usr/bin/env bash
# Checks sage's dataset exports with the fine-tuning frameworks' own code.
#
# Builds exports of every variant (direct, nocot, fullcot, partcot; abs, rel999, rel1000;
# sharegpt and swift files; --max-pixels and --original-size; every --tool-format the
# binary offers; the AitZ fixture when present), installs LLaMA-Factory and ms-swift into
# cached virtual environments of their own (they pin different `datasets` versions), and
# with each framework:
#   1. loads every record of every export with the framework's own dataset loader and
#      encoder (LLaMA-Factory: get_dataset = parser, converter, alignment, the multimodal
#      plugin's <image> check, tokenisation; ms-swift: load_dataset and template.encode),
#      and fails unless 100% of records come out;
#   2. checks that every image reaches the model at the size the record's meta states
#      (the framework's own image path and processor), and that every absolute target
#      lies inside it;
#   3. runs each export's recipe (llamafactory_sft.yaml, swift_sft.sh) for two training
#      steps on a tiny random Qwen2.5-VL built here (no download).
# It prints one summary line, and exits 1 on any failure.
#
# Not part of `cargo test`: the environments take several GB (torch). Usage:
#   scripts/check-frameworks.sh                 # everything
#   SAGE_FW_SKIP_TRAIN=1 scripts/check-frameworks.sh   # loaders only
# Environment: SAGE_FW_CACHE (venvs and the tiny model; default ~/.cache/sage-frameworks),
# SAGE_FW_WORK (exports; default a fresh temporary folder; a sage demo found there is
# reused), SAGE_FW_DEMO_ARGS (sage demo's size, default "--steps 300 --tasks 4"),
# SAGE_FW_JOBS (exports built at once, default 2), PYTHON (default python3),
# LLAMAFACTORY_VERSION (0.9.5), MS_SWIFT_VERSION (4.6.0), PIP_EXTRA (extra pip arguments,
# e.g. an index for CPU-only torch).
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
CACHE=${SAGE_FW_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/sage/frameworks}
WORK=${SAGE_FW_WORK:-$(mktemp -d -t sage-fw.XXXXXX)}
PY=${PYTHON:-python3}
LF_VERSION=${LLAMAFACTORY_VERSION:-0.9.5}
SWIFT_VERSION=${MS_SWIFT_VERSION:-4.6.0}
# One torch for both frameworks (ms-swift 4.6 needs torch < 2.16; torchaudio, which
# LLaMA-Factory requires, is published up to 2.11).
TORCH_VERSION=${TORCH_VERSION:-2.11.0}
TORCHVISION_VERSION=${TORCHVISION_VERSION:-0.26.0}
TORCHAUDIO_VERSION=${TORCHAUDIO_VERSION:-2.11.0}
PIP_EXTRA=${PIP_EXTRA:-}
# The simulated app the exports come from, and how many exports run at once.
DEMO_ARGS=${SAGE_FW_DEMO_ARGS:---steps 300 --tasks 4}
JOBS=${SAGE_FW_JOBS:-2}
# Records encoded per split and export (0: all), and the exports whose recipes are run.
MAX_RECORDS=${SAGE_FW_MAX_RECORDS:-0}
TRAIN_EXPORTS=${SAGE_FW_TRAIN_EXPORTS:-fullcot-abs-sharegpt direct-abs-swift fullcot-abs-toolqwen fullcot-abs-toolframework fullcot-abs-toolframework-swift}
FIXTURES=$ROOT/../shared/fixtures
mkdir -p "$CACHE" "$WORK"
log() { printf '[check-frameworks] %s\n' "$*" >&2; }

# ---------------------------------------------------------------- exports
log "building sage"
(cd "$ROOT" && cargo build -q -p sage-cli)
SAGE=$ROOT/target/debug/sage
if [ -f "$WORK/demo/perturbed.jsonl" ]; then
  log "reusing the simulated app's priors and perturbations in $WORK/demo"
else
  log "simulated app, priors and perturbations (sage demo) into $WORK/demo"
  # shellcheck disable=SC2086
  "$SAGE" demo --out "$WORK/demo" --seed 1 $DEMO_ARGS --bootstrap 50 >/dev/null
fi
if [ -n "${SAGE_FW_REUSE_EXPORTS:-}" ] && [ -d "$WORK/exports" ]; then
  log "reusing the exports in $WORK/exports"
  REUSE=1
else
  rm -rf "$WORK/exports"
  REUSE=
fi
# The tool formats this binary offers, read from its --help ("[possible values: a, b]").
TOOL_FORMATS=$("$SAGE" dataset build --help | grep -A12 -- '--tool-format' \
  | sed -n 's/.*possible values: \(.*\)\]/\1/p' | head -1 | tr -d ,)
TOOL_FORMATS=${TOOL_FORMATS:-text}
EXPORTS=()
FAILED=0
mkdir -p "$WORK/logs"
export_one() { # name, then sage dataset build flags; $JOBS exports at a time
  local name=$1; shift
  EXPORTS+=("$WORK/exports/$name")
  [ -n "$REUSE" ] && return
  while [ "$(jobs -rp | wc -l)" -ge "$JOBS" ]; do wait -n || FAILED=1; done
  "$SAGE" dataset build --perturbed "$WORK/demo/perturbed.jsonl" --graph "$WORK/demo/graph_v1" \
    --out "$WORK/exports/$name" --test-fraction 0.3 "$@" 2>"$WORK/logs/sage-$name.log" &
}
for v in direct nocot fullcot partcot; do
  for c in abs rel999 rel1000; do
    export_one "$v-$c-sharegpt" --variant "$v" --coords "$c"
  done
  export_one "$v-abs-swift" --variant "$v" --format swift
done
export_one fullcot-abs-max1003520 --max-pixels 1003520
export_one fullcot-abs-original --original-size
export_one fullcot-rel999-original --original-size --coords rel999
for t in $TOOL_FORMATS; do
  [ "$t" = text ] && continue
  for v in direct fullcot; do
    export_one "$v-abs-tool$t" --variant "$v" --tool-format "$t"
    export_one "$v-abs-tool$t-swift" --variant "$v" --tool-format "$t" --format swift
  done
done
while [ "$(jobs -rp | wc -l)" -gt 0 ]; do wait -n || FAILED=1; done
[ "$FAILED" = 0 ] || { log "an export failed: see $WORK/logs/sage-*.log"; exit 1; }
if [ -d "$FIXTURES/datasets/aitz_coat" ]; then
  [ -n "$REUSE" ] || "$SAGE" dataset import-aitz --input "$FIXTURES/datasets/aitz_coat" --out "$WORK/exports/aitz-abs" \
    --test-fraction 0.5 2>"$WORK/logs/sage-aitz-abs.log"
  EXPORTS+=("$WORK/exports/aitz-abs")
fi
log "${#EXPORTS[@]} exports under $WORK/exports"

# ---------------------------------------------------------------- environments
# torch (the large CUDA build from PyPI) is installed once, into a base environment; each
# framework's environment sees it through a .pth file that appends the base's
# site-packages to sys.path (after its own, so a framework's own pins win), and pip is
# held to the base's torch by a constraints file, so it never downloads torch again.
venv_python() { "$1/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])'; }
BASE=$CACHE/torch-$TORCH_VERSION
if [ ! -f "$BASE/.sage-ok" ]; then
  log "installing torch $TORCH_VERSION, torchvision $TORCHVISION_VERSION, torchaudio $TORCHAUDIO_VERSION into $BASE"
  rm -rf "$BASE"
  "$PY" -m venv "$BASE"
  # shellcheck disable=SC2086
  "$BASE/bin/pip" install -q --no-cache-dir $PIP_EXTRA "torch==$TORCH_VERSION" \
    "torchvision==$TORCHVISION_VERSION" "torchaudio==$TORCHAUDIO_VERSION"
  touch "$BASE/.sage-ok"
fi
CONSTRAINTS=$CACHE/torch-$TORCH_VERSION.constraints
printf 'torch==%s\ntorchvision==%s\ntorchaudio==%s\n' "$TORCH_VERSION" "$TORCHVISION_VERSION" \
  "$TORCHAUDIO_VERSION" >"$CONSTRAINTS"
venv() { # dir, pip arguments...
  local dir=$1; shift
  if [ ! -f "$dir/.sage-ok" ]; then
    log "installing into $dir: $*"
    rm -rf "$dir"
    "$PY" -m venv "$dir"
    venv_python "$BASE" >"$(venv_python "$dir")/sage-torch-base.pth"
    # shellcheck disable=SC2086
    "$dir/bin/pip" install -q --no-cache-dir $PIP_EXTRA -c "$CONSTRAINTS" "$@"
    touch "$dir/.sage-ok"
  fi
}
LF=$CACHE/llamafactory-$LF_VERSION-torch-$TORCH_VERSION
SW=$CACHE/ms-swift-$SWIFT_VERSION-torch-$TORCH_VERSION
venv "$LF" "llamafactory==$LF_VERSION" torchvision
venv "$SW" "ms-swift==$SWIFT_VERSION" "torch<2.16" torchvision qwen_vl_utils

# ---------------------------------------------------------------- tiny model
MODEL=$CACHE/tiny-qwen2.5-vl
if [ ! -f "$MODEL/.sage-ok" ]; then
  log "building a tiny random Qwen2.5-VL in $MODEL"
  "$LF/bin/python" - "$MODEL" <<'PY'
import json, sys
from tokenizers import Tokenizer, decoders, models, pre_tokenizers
from tokenizers.normalizers import NFC
from transformers import (AutoTokenizer, PreTrainedTokenizerFast, Qwen2_5_VLConfig,
                          Qwen2_5_VLForConditionalGeneration, Qwen2_5_VLProcessor,
                          Qwen2VLImageProcessor, Qwen2VLVideoProcessor)
import torch
out = sys.argv[1]
# Qwen2.5's special tokens at Qwen2.5's ids (ms-swift's Qwen2VLTemplate hard-codes
# image_token_id = 151655): byte-level single characters, then fillers up to 151643.
specials = ["<|endoftext|>", "<|im_start|>", "<|im_end|>", "<|object_ref_start|>",
            "<|object_ref_end|>", "<|box_start|>", "<|box_end|>", "<|quad_start|>",
            "<|quad_end|>", "<|vision_start|>", "<|vision_end|>", "<|vision_pad|>",
            "<|image_pad|>", "<|video_pad|>", "<tool_call>", "</tool_call>",
            "<|fim_prefix|>", "<|fim_middle|>", "<|fim_suffix|>", "<|fim_pad|>",
            "<|repo_name|>", "<|file_sep|>"]
alphabet = pre_tokenizers.ByteLevel.alphabet()
vocab = {ch: i for i, ch in enumerate(sorted(alphabet))}
while len(vocab) < 151643:
    vocab[f"\u2400fill{len(vocab)}"] = len(vocab)
tok = Tokenizer(models.BPE(vocab=vocab, merges=[]))
tok.normalizer = NFC()
tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False, use_regex=True)
tok.decoder = decoders.ByteLevel()
tok.add_special_tokens(specials)
assert tok.token_to_id("<|image_pad|>") == 151655, tok.token_to_id("<|image_pad|>")
chat_template = (
    "{% for message in messages %}{% if loop.first and message['role'] != 'system' %}"
    "<|im_start|>system\nYou are a helpful assistant.<|im_end|>\n{% endif %}"
    "<|im_start|>{{ message['role'] }}\n{% if message['content'] is string %}{{ message['content'] }}"
    "{% else %}{% for c in message['content'] %}{% if c['type'] == 'image' %}"
    "<|vision_start|><|image_pad|><|vision_end|>{% elif c['type'] == 'text' %}{{ c['text'] }}"
    "{% endif %}{% endfor %}{% endif %}<|im_end|>\n{% endfor %}"
    "{% if add_generation_prompt %}<|im_start|>assistant\n{% endif %}")
fast = PreTrainedTokenizerFast(tokenizer_object=tok, eos_token="<|im_end|>",
                               pad_token="<|endoftext|>", model_max_length=32768,
                               chat_template=chat_template)
image_processor = Qwen2VLImageProcessor(min_pixels=3136, max_pixels=12845056)
processor = Qwen2_5_VLProcessor(image_processor=image_processor, tokenizer=fast,
                                video_processor=Qwen2VLVideoProcessor(),
                                chat_template=chat_template)
cfg = Qwen2_5_VLConfig(
    vocab_size=151936, hidden_size=64, intermediate_size=128, num_hidden_layers=2,
    num_attention_heads=4, num_key_value_heads=2, max_position_embeddings=32768,
    rope_scaling={"type": "mrope", "mrope_section": [2, 3, 3]},
    vision_config={"depth": 2, "hidden_size": 64, "intermediate_size": 128,
                   "num_heads": 2, "out_hidden_size": 64, "patch_size": 14,
                   "spatial_merge_size": 2, "temporal_patch_size": 2, "window_size": 112,
                   "fullatt_block_indexes": [1]},
    image_token_id=151655, video_token_id=151656, vision_start_token_id=151652,
    vision_end_token_id=151653, bos_token_id=151643, eos_token_id=151645,
    tie_word_embeddings=True, torch_dtype="float32")
torch.manual_seed(0)
model = Qwen2_5_VLForConditionalGeneration(cfg)
model.save_pretrained(out)
processor.save_pretrained(out)
fast.save_pretrained(out)
json.dump({"eos_token_id": 151645, "pad_token_id": 151643},
          open(f"{out}/generation_config.json", "w"))
print(sum(p.numel() for p in model.parameters()), "parameters")
PY
  touch "$MODEL/.sage-ok"
fi

# ---------------------------------------------------------------- loaders
CHECK_PY=$WORK/check_images.py
cat >"$CHECK_PY" <<'PY'
import json, os
def records(path):
    with open(path) as f:
        if path.endswith(".jsonl"):
            return [json.loads(l) for l in f if l.strip()]
        return json.load(f)
def calls(rec):
    """Every tool call of a record: <tool_call> blocks of assistant and function_call
    turns (text, qwen, LLaMA-Factory's framework form), and tool_call turns' JSON
    (ms-swift's framework form)."""
    out = []
    for m in rec["messages"]:
        if not isinstance(m["content"], str):
            continue
        if m["role"] in ("assistant", "function_call"):
            for part in m["content"].split("<tool_call>")[1:]:
                out.append(json.loads(part.split("</tool_call>")[0]))
        elif m["role"] == "tool_call":
            out.append(json.loads(m["content"]))
    return out
def check_targets(rec, size):
    """Absolute targets outside the image the framework feeds the model; a record
    without exactly one call counts as off too."""
    found = calls(rec)
    if len(found) != 1:
        return 1
    if rec["meta"]["coords"] != "abs":
        return 0
    w, h = size
    bad = 0
    args = found[0].get("arguments", {})
    if isinstance(args, str):
        args = json.loads(args)
    for k in ("coordinate", "coordinate2"):
        if k in args:
            x, y = args[k]
            bad += not (0 <= x < w and 0 <= y < h)
    return bad
PY

export MAX_RECORDS
if [ -n "${SAGE_FW_SKIP_LOAD:-}" ] && [ -s "$WORK/lf.txt" ] && [ -s "$WORK/swift.txt" ]; then
  log "reusing the loader results in $WORK/lf.txt and $WORK/swift.txt"
else
log "LLaMA-Factory $LF_VERSION and ms-swift $SWIFT_VERSION: loading every record (logs in $WORK/logs)"
"$LF/bin/python" - "$MODEL" "$CHECK_PY" "${EXPORTS[@]}" >"$WORK/lf.txt" 2>"$WORK/logs/lf-load.log" <<'PY' &
import glob, json, math, os, sys
sys.path.insert(0, os.path.dirname(sys.argv[2]))
from check_images import records, check_targets
from llamafactory.hparams import get_train_args
from llamafactory.model import load_tokenizer
from llamafactory.data import get_template_and_fix_tokenizer, get_dataset
model, cap, exports = sys.argv[1], int(os.environ["MAX_RECORDS"]), sys.argv[3:]
total = loaded = bad_size = bad_target = n_exports = 0
for d in exports:
    # An export is for LLaMA-Factory when it carries its recipe (all but --tool-format
    # framework --format swift, whose tool_call turns are ms-swift's).
    if not os.path.exists(f"{d}/llamafactory_sft.yaml"):
        continue
    n_exports += 1
    ext = "jsonl" if os.path.exists(f"{d}/train.jsonl") else "json"
    for split in ("sage_train", "sage_test"):
        recs = records(f"{d}/{split[5:]}.{ext}")
        if not recs:
            continue
        if cap:
            recs = recs[:cap]
        args = dict(max_samples=cap or None, model_name_or_path=model, stage="sft", do_train=True, finetuning_type="lora",
                    dataset_dir=d, dataset=split, template="qwen2_vl", cutoff_len=16384,
                    output_dir=f"{d}/.lf-out", overwrite_cache=True, report_to="none",
                    image_max_pixels=int(open(f"{d}/llamafactory_sft.yaml").read()
                                         .split("image_max_pixels: ")[1].split()[0]))
        model_args, data_args, training_args, _, _ = get_train_args(args)
        tm = load_tokenizer(model_args)
        template = get_template_and_fix_tokenizer(tm["tokenizer"], data_args)
        ds = get_dataset(template, model_args, data_args, training_args, stage="sft", **tm)
        n = len(ds["train_dataset"])
        total += len(recs); loaded += n
        # The image LLaMA-Factory feeds: its plugin's _preprocess_image, then the processor.
        plugin = template.mm_plugin
        proc = tm["processor"]
        sizes = {}  # an image's size depends on the image alone: once per file
        for r in recs:
            if not r["images"]:
                continue
            path = os.path.join(d, r["images"][0])
            if path not in sizes:
                img = plugin._regularize_images([path], processor=proc,
                                                image_max_pixels=model_args.image_max_pixels,
                                                image_min_pixels=model_args.image_min_pixels)["images"][0]
                grid = proc.image_processor(images=[img], return_tensors="pt")["image_grid_thw"][0]
                sizes[path] = (int(grid[2]) * 14, int(grid[1]) * 14)
            size = sizes[path]
            meta = (r["meta"]["image_width"], r["meta"]["image_height"])
            if not d.endswith("original"):
                bad_size += size != meta
            bad_target += check_targets(r, size) if not d.endswith("original") else 0
        print(f"{d} {split} records={len(recs)} loaded={n}", file=sys.stderr)
print(json.dumps({"exports": n_exports, "records": total, "loaded": loaded,
                  "bad_size": bad_size, "bad_target": bad_target}))
PY

LF_PID=$!
"$SW/bin/python" - "$MODEL" "$CHECK_PY" "${EXPORTS[@]}" >"$WORK/swift.txt" 2>"$WORK/logs/swift-load.log" <<'PY' || true
import json, os, sys
sys.path.insert(0, os.path.dirname(sys.argv[2]))
from check_images import records, check_targets
from swift import get_processor, get_template, load_dataset
model, cap, exports = sys.argv[1], int(os.environ["MAX_RECORDS"]), sys.argv[3:]
processor = get_processor(model, model_type="qwen2_5_vl")
total = loaded = bad_size = bad_target = n_exports = 0
for d in exports:
    # An export is for ms-swift when it carries its recipe (all but --tool-format
    # framework --format sharegpt, whose function_call turns are LLaMA-Factory's).
    if not os.path.exists(f"{d}/swift_sft.sh"):
        continue
    n_exports += 1
    os.environ["ROOT_IMAGE_DIR"] = d
    ext = "jsonl" if os.path.exists(f"{d}/train.jsonl") else "json"
    agent = "hermes" if "toolframework" in d else None
    template = get_template(processor, template_type="qwen2_5_vl", max_length=16384,
                            agent_template=agent)
    template.set_mode("train")
    for split in ("train", "test"):
        path = f"{d}/{split}.{ext}"
        recs = records(path)
        if not recs:
            continue
        ds, _ = load_dataset([path], strict=True)
        n_loaded = len(ds)
        if cap:
            recs = recs[:cap]
            ds = ds.select(range(min(cap, n_loaded)))
        ok = 0
        for row, rec in zip(ds, recs):
            enc = template.encode(row)
            ok += bool(enc.get("input_ids"))
            if rec["images"] and not d.endswith("original"):
                grid = enc["image_grid_thw"][0]
                size = (int(grid[2]) * 14, int(grid[1]) * 14)
                bad_size += size != (rec["meta"]["image_width"], rec["meta"]["image_height"])
                bad_target += check_targets(rec, size)
        total += len(recs); loaded += min(ok, len(ds))
        print(f"{d} {split} records={len(recs)} loaded={n_loaded} encoded={ok}", file=sys.stderr)
print(json.dumps({"exports": n_exports, "records": total, "loaded": loaded,
                  "bad_size": bad_size, "bad_target": bad_target}))
PY
wait "$LF_PID" || true
fi
grep -h 'records=' "$WORK/logs/lf-load.log" "$WORK/logs/swift-load.log" >&2 || true

# ---------------------------------------------------------------- two training steps
# Each recipe as the export writes it; the overrides appended on the command line (both
# tools let later arguments win) only swap the placeholder model for the tiny one and
# make it CPU-sized: max_steps 2, float32 (no bf16 on this CPU), batch 1 without
# accumulation, no checkpoints and no evaluation (LLaMA-Factory: the strategies quoted,
# since its command line, OmegaConf.from_cli, reads a bare `no` as a YAML boolean;
# max_samples=8 of each dataset, as its tokenisation with the tiny byte-level tokenizer is
# slow), one preprocessing worker, a fresh output folder. LLaMA-Factory's recipe runs from its export folder (dataset_dir: .), ms-swift's
# from / so that only ROOT_IMAGE_DIR, which the script sets, can find the images.
TRAINED_LF=0 TRAINED_SW=0 RUNS_LF=0 RUNS_SW=0
train_lf() {
  local d=$1
  RUNS_LF=$((RUNS_LF + 1))
  log "LLaMA-Factory: two steps of $d/llamafactory_sft.yaml"
  if (cd "$d" && CUDA_VISIBLE_DEVICES="" "$LF/bin/llamafactory-cli" train llamafactory_sft.yaml \
        model_name_or_path="$MODEL" max_steps=2 bf16=false cutoff_len=16384 max_samples=8 \
        per_device_train_batch_size=1 gradient_accumulation_steps=1 save_strategy="'no'" \
        eval_strategy="'no'" preprocessing_num_workers=1 output_dir="$d/.lf-train" \
        >"$WORK/logs/lf-train-$(basename "$d").log" 2>&1); then
    TRAINED_LF=$((TRAINED_LF + 1))
  else
    log "LLaMA-Factory training failed: $WORK/logs/lf-train-$(basename "$d").log"
  fi
}
train_swift() {
  local d=$1
  RUNS_SW=$((RUNS_SW + 1))
  log "ms-swift: two steps of $d/swift_sft.sh"
  if (cd / && CUDA_VISIBLE_DEVICES="" PATH="$SW/bin:$PATH" MODEL="$MODEL" sh "$d/swift_sft.sh" \
        --model_type qwen2_5_vl --template qwen2_5_vl --max_steps 2 --torch_dtype float32 \
        --gradient_accumulation_steps 1 --save_strategy no --eval_strategy no \
        --max_length 16384 --dataset_num_proc 1 --output_dir "$d/.swift-train" \
        >"$WORK/logs/swift-train-$(basename "$d").log" 2>&1); then
    TRAINED_SW=$((TRAINED_SW + 1))
  else
    log "ms-swift training failed: $WORK/logs/swift-train-$(basename "$d").log"
  fi
}
if [ -z "${SAGE_FW_SKIP_TRAIN:-}" ]; then
  for name in $TRAIN_EXPORTS; do
    d=$WORK/exports/$name
    [ -d "$d" ] || continue
    [ -f "$d/llamafactory_sft.yaml" ] && train_lf "$d"
    [ -f "$d/swift_sft.sh" ] && train_swift "$d"
  done
fi

# ---------------------------------------------------------------- summary
field() { "$PY" -c "import json,sys; print(json.loads(open(sys.argv[1]).read().splitlines()[-1])[sys.argv[2]])" "$1" "$2"; }
LE=$(field "$WORK/lf.txt" exports) LR=$(field "$WORK/lf.txt" records) LL=$(field "$WORK/lf.txt" loaded)
SE=$(field "$WORK/swift.txt" exports) SR=$(field "$WORK/swift.txt" records) SL=$(field "$WORK/swift.txt" loaded)
BAD=$(( $(field "$WORK/lf.txt" bad_size) + $(field "$WORK/lf.txt" bad_target) \
      + $(field "$WORK/swift.txt" bad_size) + $(field "$WORK/swift.txt" bad_target) ))
CAPPED=""
[ "$MAX_RECORDS" != 0 ] && CAPPED=" (first $MAX_RECORDS per split)"
echo "check-frameworks: ${#EXPORTS[@]} exports; LLaMA-Factory $LF_VERSION loaded $LL/$LR records of $LE exports," \
  "ms-swift $SWIFT_VERSION $SL/$SR of $SE$CAPPED; torch $TORCH_VERSION; images or targets off: $BAD;" \
  "two-step training LLaMA-Factory $TRAINED_LF/$RUNS_LF, ms-swift $TRAINED_SW/$RUNS_SW"
[ "$LL" = "$LR" ] && [ "$SL" = "$SR" ] && [ "$BAD" = 0 ] && [ "$LR" -gt 0 ] && [ "$SR" -gt 0 ] \
  && [ "$TRAINED_LF" = "$RUNS_LF" ] && [ "$TRAINED_SW" = "$RUNS_SW" ]
