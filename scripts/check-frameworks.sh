#!/usr/bin/env bash
# Checks sage's dataset exports with the fine-tuning frameworks' own code.
#
# Builds exports of every variant (direct, nocot, fullcot, partcot; abs, rel999, rel1000;
# sharegpt and swift files; --max-pixels and --original-size; every --tool-format the
# binary offers; the AitZ fixture when present), installs LLaMA-Factory and ms-swift into
# cached virtual environments of their own (they pin different `datasets` versions), and
# with each framework:
#   1. loads every record of every export with the framework's own dataset loader and
#      encoder, in one process per framework (LLaMA-Factory: get_dataset = parser,
#      converter, alignment, the multimodal plugin's <image> check, tokenisation, once per
#      export over both splits; ms-swift: load_dataset(strict=True) and template.encode),
#      and fails unless 100% of records come out, each with trained label tokens;
#   2. checks that every image reaches the model at the size the record's meta states
#      (the framework's own image path and processor, and the <|image_pad|> tokens of the
#      encoded record), and that every absolute target lies inside it;
#   3. runs each export's recipe (llamafactory_sft.yaml, swift_sft.sh) for two training
#      steps on a tiny random Qwen2.5-VL built here (no download), with the recipe's own
#      cutoff_len / max_length.
# It prints one summary line, and exits 1 on any failure.
#
# Not part of `cargo test`: the environments take several GB (torch). Usage:
#   scripts/check-frameworks.sh                 # everything
#   SAGE_FW_SKIP_TRAIN=1 scripts/check-frameworks.sh   # loaders only
# Environment: SAGE_FW_CACHE (venvs and the tiny model; default ~/.cache/sage/frameworks),
# SAGE_FW_WORK (exports; default a fresh temporary folder; a sage demo found there is
# reused), SAGE_FW_DEMO_ARGS (sage demo's size, default "--steps 300 --tasks 4"),
# SAGE_FW_JOBS (exports built at once, default 2), PYTHON (default python3),
# LLAMAFACTORY_VERSION (0.9.5), MS_SWIFT_VERSION (4.6.0), PIP_EXTRA (extra pip arguments,
# e.g. an index for CPU-only torch). On a shared machine run it as
#   OMP_NUM_THREADS=1 nice -n 10 scripts/check-frameworks.sh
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
# A random Qwen2.5-VL of two layers, with a byte-level BPE tokenizer trained here on the
# text of one export (so that a record takes about as many tokens as with Qwen2.5's own
# tokenizer, ~3.6 characters a token, and the recipes' cutoff_len/max_length hold as
# written) and Qwen2.5's special tokens at Qwen2.5's ids.
MODEL=$CACHE/tiny-qwen2.5-vl-bpe
if [ ! -f "$MODEL/.sage-ok" ]; then
  CORPUS=$WORK/exports/fullcot-abs-sharegpt
  log "building a tiny random Qwen2.5-VL in $MODEL (tokenizer trained on $CORPUS)"
  "$LF/bin/python" - "$MODEL" "$CORPUS/train.json" "$CORPUS/test.json" >&2 <<'PY'
import json, sys
from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers
from tokenizers.normalizers import NFC
from transformers import (PreTrainedTokenizerFast, Qwen2_5_VLConfig,
                          Qwen2_5_VLForConditionalGeneration, Qwen2_5_VLProcessor,
                          Qwen2VLImageProcessor, Qwen2VLVideoProcessor)
import torch
out, corpus = sys.argv[1], sys.argv[2:]
def texts():
    for path in corpus:
        for rec in json.load(open(path)):
            for m in rec["messages"]:
                if isinstance(m["content"], str):
                    yield m["content"]
# Qwen2.5's special tokens at Qwen2.5's ids (ms-swift's Qwen2VLTemplate hard-codes
# image_token_id = 151655): the trained BPE vocabulary, fillers up to 151643, then these.
specials = ["<|endoftext|>", "<|im_start|>", "<|im_end|>", "<|object_ref_start|>",
            "<|object_ref_end|>", "<|box_start|>", "<|box_end|>", "<|quad_start|>",
            "<|quad_end|>", "<|vision_start|>", "<|vision_end|>", "<|vision_pad|>",
            "<|image_pad|>", "<|video_pad|>", "<tool_call>", "</tool_call>",
            "<|fim_prefix|>", "<|fim_middle|>", "<|fim_suffix|>", "<|fim_pad|>",
            "<|repo_name|>", "<|file_sep|>"]
def bare():
    tok = Tokenizer(models.BPE())
    tok.normalizer = NFC()
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False, use_regex=True)
    tok.decoder = decoders.ByteLevel()
    return tok
trained = bare()
trained.train_from_iterator(texts(), trainers.BpeTrainer(
    vocab_size=8192, initial_alphabet=pre_tokenizers.ByteLevel.alphabet(), show_progress=False))
spec = json.loads(trained.to_str())
vocab = spec["model"]["vocab"]
while len(vocab) < 151643:
    vocab[f"\u2400fill{len(vocab)}"] = len(vocab)
tok = Tokenizer.from_str(json.dumps(spec))
tok.add_special_tokens(specials)
assert tok.token_to_id("<|image_pad|>") == 151655, tok.token_to_id("<|image_pad|>")
chars = tokens = 0
for t in texts():
    chars += len(t); tokens += len(tok.encode(t).ids)
print(f"tokenizer: {len(spec['model']['merges'])} merges, {chars / tokens:.2f} characters a token")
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
import json, os, re, sys, time
def records(path):
    with open(path) as f:
        if path.endswith(".jsonl"):
            return [json.loads(l) for l in f if l.strip()]
        return json.load(f)
def recipe_value(path, key):
    """A key's value in an export's llamafactory_sft.yaml or swift_sft.sh (None if absent)."""
    if not os.path.exists(path):
        return None
    m = re.search(r"^\s*(?:--)?" + key + r"[: ]\s*(\S+)", open(path).read(), re.M)
    return m.group(1) if m else None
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
def image_tokens(rec):
    """<|image_pad|> tokens a Qwen2-VL-family model gets for the record's image, by the
    size its meta states (28x28 pixels a token)."""
    return (rec["meta"]["image_width"] // 28) * (rec["meta"]["image_height"] // 28)
class Totals(dict):
    def __init__(self):
        super().__init__(exports=0, records=0, loaded=0, bad_size=0, bad_target=0,
                         bad_tokens=0, no_labels=0, longest=0, over_cutoff=0, seconds=0.0)
        self.start = time.time()
    def export_done(self, tag, export, loaded, n_records, began):
        """Counts an export's loaded records and prints its progress line."""
        self["loaded"] += loaded
        secs = time.time() - began
        print(f"[{tag}] {export}: {loaded}/{n_records} records in {secs:.1f} s "
              f"({n_records / max(secs, 1e-9):.1f}/s); so far {self['loaded']}/{self['records']} "
              f"in {time.time() - self.start:.0f} s", file=sys.stderr, flush=True)
    def save(self, path):
        self["seconds"] = round(time.time() - self.start, 1)
        json.dump(self, open(path, "w"))
PY

export MAX_RECORDS
if [ -n "${SAGE_FW_SKIP_LOAD:-}" ] && [ -s "$WORK/lf.json" ] && [ -s "$WORK/swift.json" ]; then
  log "reusing the loader results in $WORK/lf.json and $WORK/swift.json"
else
rm -f "$WORK/lf.json" "$WORK/swift.json"
log "LLaMA-Factory $LF_VERSION and ms-swift $SWIFT_VERSION: loading every record (progress in $WORK/logs/lf-load.log, swift-load.log)"
LOAD_START=$(date +%s)
# LLaMA-Factory: one process; per export one get_dataset over both splits (its parser,
# converter, alignment, the multimodal plugin and tokenisation, as llamafactory-cli
# train runs them), the tokenizer and template built once per image_max_pixels.
"$LF/bin/python" - "$MODEL" "$CHECK_PY" "$WORK/lf.json" "${EXPORTS[@]}" >"$WORK/logs/lf-load.log" 2>&1 <<'PY' &
import contextlib, json, os, sys, time, traceback
sys.path.insert(0, os.path.dirname(sys.argv[2]))
from check_images import records, recipe_value, check_targets, image_tokens, Totals
from llamafactory.hparams import get_train_args
from llamafactory.model import load_tokenizer
from llamafactory.data import get_template_and_fix_tokenizer, get_dataset
model, result, exports = sys.argv[1], sys.argv[3], sys.argv[4:]
cap = int(os.environ["MAX_RECORDS"])
t = Totals()
built = {}  # image_max_pixels -> (tokenizer module, template)
for d in exports:
    # An export is for LLaMA-Factory when it carries its recipe (all but --tool-format
    # framework --format swift, whose tool_call turns are ms-swift's).
    yaml = f"{d}/llamafactory_sft.yaml"
    if not os.path.exists(yaml):
        continue
    t["exports"] += 1
    began = time.time()
    ext = "jsonl" if os.path.exists(f"{d}/train.jsonl") else "json"
    splits = {s: records(f"{d}/{s}.{ext}") for s in ("train", "test")}
    splits = {s: (r[:cap] if cap else r) for s, r in splits.items() if r}
    n_records = sum(len(r) for r in splits.values())
    t["records"] += n_records
    cutoff = int(recipe_value(yaml, "cutoff_len") or 0)
    names = [f"sage_{s}" for s in splits]
    args = dict(model_name_or_path=model, stage="sft", do_train=True, finetuning_type="lora",
                dataset_dir=d, dataset=names[0], template="qwen2_vl", cutoff_len=65536,
                max_samples=cap or None, output_dir=f"{d}/.lf-out", overwrite_cache=True,
                report_to="none", image_max_pixels=int(recipe_value(yaml, "image_max_pixels")))
    if len(names) > 1:
        args["eval_dataset"] = names[1]
    try:
        with contextlib.redirect_stdout(sys.stderr):
            model_args, data_args, training_args, _, _ = get_train_args(args)
            key = model_args.image_max_pixels
            if key not in built:
                tm = load_tokenizer(model_args)
                built[key] = (tm, get_template_and_fix_tokenizer(tm["tokenizer"], data_args))
            tm, template = built[key]
            ds = get_dataset(template, model_args, data_args, training_args, stage="sft", **tm)
    except Exception:
        print(f"{d}: get_dataset failed", file=sys.stderr)
        traceback.print_exc()
        continue
    out = {"train": ds.get("train_dataset"), "test": ds.get("eval_dataset")}
    if len(names) == 1 and names[0] == "sage_test":
        out = {"test": ds.get("train_dataset")}
    image_id = tm["tokenizer"].convert_tokens_to_ids("<|image_pad|>")
    plugin, proc = template.mm_plugin, tm["processor"]
    sizes = {}  # an image's size depends on the image alone: once per file
    loaded = 0
    for split, recs in splits.items():
        rows = out.get(split)
        n = len(rows) if rows is not None else 0
        loaded += min(n, len(recs))
        if n != len(recs):
            print(f"{d} {split}: {n} of {len(recs)} records came out", file=sys.stderr)
            continue
        for row, r in zip(rows, recs):
            ids = row["input_ids"]
            t["longest"] = max(t["longest"], len(ids))
            t["over_cutoff"] += bool(cutoff) and len(ids) > cutoff
            t["no_labels"] += all(l == -100 for l in row["labels"])
            # --original-size exports: the processor's own resize decides (not checked)
            if not r["images"] or d.endswith("original"):
                continue
            t["bad_tokens"] += ids.count(image_id) != image_tokens(r)
            # The image LLaMA-Factory feeds: its plugin's _regularize_images, then the processor.
            path = os.path.join(d, r["images"][0])
            if path not in sizes:
                img = plugin._regularize_images([path], processor=proc,
                                                image_max_pixels=model_args.image_max_pixels,
                                                image_min_pixels=model_args.image_min_pixels)["images"][0]
                grid = proc.image_processor(images=[img], return_tensors="pt")["image_grid_thw"][0]
                sizes[path] = (int(grid[2]) * 14, int(grid[1]) * 14)
            size = sizes[path]
            t["bad_size"] += size != (r["meta"]["image_width"], r["meta"]["image_height"])
            t["bad_target"] += check_targets(r, size)
    t.export_done("lf", d, loaded, n_records, began)
t.save(result)
PY
LF_PID=$!
# ms-swift: one process; per export its load_dataset(strict=True) and one template (the
# hermes agent template for --tool-format framework), every row through template.encode.
"$SW/bin/python" - "$MODEL" "$CHECK_PY" "$WORK/swift.json" "${EXPORTS[@]}" >"$WORK/logs/swift-load.log" 2>&1 <<'PY' || true
import json, os, sys, time, traceback
sys.path.insert(0, os.path.dirname(sys.argv[2]))
from check_images import records, recipe_value, check_targets, image_tokens, Totals
from swift import get_processor, get_template, load_dataset
model, result, exports = sys.argv[1], sys.argv[3], sys.argv[4:]
cap = int(os.environ["MAX_RECORDS"])
processor = get_processor(model, model_type="qwen2_5_vl")
image_id = processor.tokenizer.convert_tokens_to_ids("<|image_pad|>")
t = Totals()
for d in exports:
    # An export is for ms-swift when it carries its recipe (all but --tool-format
    # framework --format sharegpt, whose function_call turns are LLaMA-Factory's).
    script = f"{d}/swift_sft.sh"
    if not os.path.exists(script):
        continue
    t["exports"] += 1
    began = time.time()
    os.environ["ROOT_IMAGE_DIR"] = d
    cutoff = int(recipe_value(script, "max_length") or 0)
    ext = "jsonl" if os.path.exists(f"{d}/train.jsonl") else "json"
    agent = "hermes" if recipe_value(script, "agent_template") == "hermes" else None
    template = get_template(processor, template_type="qwen2_5_vl", max_length=65536,
                            agent_template=agent)
    template.set_mode("train")
    n_records = loaded = 0
    for split in ("train", "test"):
        path = f"{d}/{split}.{ext}"
        recs = records(path)
        if not recs:
            continue
        if cap:
            recs = recs[:cap]
        n_records += len(recs); t["records"] += len(recs)
        try:
            ds, _ = load_dataset([path], strict=True)
        except Exception:
            print(f"{path}: load_dataset failed", file=sys.stderr)
            traceback.print_exc()
            continue
        if len(ds) < len(recs):
            print(f"{path}: load_dataset gave {len(ds)} of {len(recs)} records", file=sys.stderr)
            continue
        for i, (row, rec) in enumerate(zip(ds, recs)):
            try:
                enc = template.encode(row)
            except Exception as e:
                print(f"{path} record {i}: encode failed: {e!r}", file=sys.stderr)
                continue
            ids = enc.get("input_ids") or []
            if not ids:
                continue
            loaded += 1
            t["longest"] = max(t["longest"], len(ids))
            t["over_cutoff"] += bool(cutoff) and len(ids) > cutoff
            t["no_labels"] += all(l == -100 for l in enc["labels"])
            if rec["images"] and not d.endswith("original"):
                t["bad_tokens"] += ids.count(image_id) != image_tokens(rec)
                grid = enc["image_grid_thw"][0]
                size = (int(grid[2]) * 14, int(grid[1]) * 14)
                t["bad_size"] += size != (rec["meta"]["image_width"], rec["meta"]["image_height"])
                t["bad_target"] += check_targets(rec, size)
    t.export_done("swift", d, loaded, n_records, began)
t.save(result)
PY
wait "$LF_PID" || true
log "loaders done in $(( $(date +%s) - LOAD_START )) s"
fi
grep -h '^\[lf\]\|^\[swift\]\|failed\|came out\|gave ' "$WORK/logs/lf-load.log" "$WORK/logs/swift-load.log" >&2 || true

# ---------------------------------------------------------------- two training steps
# Each recipe as the export writes it, its cutoff_len/max_length included; the overrides
# appended on the command line (both tools let later arguments win) only swap the
# placeholder model for the tiny one and make the run CPU-sized: max_steps 2, float32 (no
# bf16 on a CPU), batch 1 without accumulation, one preprocessing worker, an output folder
# of the script's; LLaMA-Factory: max_samples=8 (it tokenises the whole dataset before the
# first step and evaluates the eval set after the last one: both run, on 8 records);
# ms-swift: no evaluation (its last step would evaluate all of test.json). LLaMA-Factory's
# recipe runs from its export folder (dataset_dir: .), ms-swift's from / so that only
# ROOT_IMAGE_DIR, which the script sets, can find the images.
TRAINED_LF=0 TRAINED_SW=0 RUNS_LF=0 RUNS_SW=0
TRAIN_LOG=$WORK/training.txt
: >"$TRAIN_LOG"
ran() { # framework, export, log, seconds: one line of what a run gave
  local loss
  loss=$(grep -ao "train_loss[^0-9]*[0-9.]*" "$3" | tail -1 | grep -o '[0-9.]*$' || true)
  printf '%s %s: exit 0, train_loss %s, %s s\n' "$1" "$(basename "$2")" "${loss:-?}" "$4" >>"$TRAIN_LOG"
}
train_lf() {
  local d=$1 t0 log
  log=$WORK/logs/lf-train-$(basename "$d").log
  RUNS_LF=$((RUNS_LF + 1))
  log "LLaMA-Factory: two steps of $d/llamafactory_sft.yaml"
  t0=$(date +%s)
  rm -rf "$d/.lf-train"
  if (cd "$d" && CUDA_VISIBLE_DEVICES="" "$LF/bin/llamafactory-cli" train llamafactory_sft.yaml \
        model_name_or_path="$MODEL" max_steps=2 bf16=false max_samples=8 \
        per_device_train_batch_size=1 gradient_accumulation_steps=1 \
        preprocessing_num_workers=1 output_dir="$d/.lf-train" >"$log" 2>&1); then
    TRAINED_LF=$((TRAINED_LF + 1))
    ran LLaMA-Factory "$d" "$log" $(( $(date +%s) - t0 ))
  else
    log "LLaMA-Factory training failed: $log"
    echo "LLaMA-Factory $(basename "$d"): failed, $log" >>"$TRAIN_LOG"
  fi
}
train_swift() {
  local d=$1 t0 log
  log=$WORK/logs/swift-train-$(basename "$d").log
  RUNS_SW=$((RUNS_SW + 1))
  log "ms-swift: two steps of $d/swift_sft.sh"
  t0=$(date +%s)
  rm -rf "$d/.swift-train"
  if (cd / && CUDA_VISIBLE_DEVICES="" PATH="$SW/bin:$PATH" MODEL="$MODEL" sh "$d/swift_sft.sh" \
        --model_type qwen2_5_vl --template qwen2_5_vl --max_steps 2 --torch_dtype float32 \
        --gradient_accumulation_steps 1 --eval_strategy no --dataset_num_proc 1 \
        --output_dir "$d/.swift-train" >"$log" 2>&1); then
    TRAINED_SW=$((TRAINED_SW + 1))
    ran ms-swift "$d" "$log" $(( $(date +%s) - t0 ))
  else
    log "ms-swift training failed: $log"
    echo "ms-swift $(basename "$d"): failed, $log" >>"$TRAIN_LOG"
  fi
}
if [ -z "${SAGE_FW_SKIP_TRAIN:-}" ]; then
  TRAIN_START=$(date +%s)
  for name in $TRAIN_EXPORTS; do
    d=$WORK/exports/$name
    [ -d "$d" ] || { log "no export $name to train on"; RUNS_LF=$((RUNS_LF + 1)); continue; }
    [ -f "$d/llamafactory_sft.yaml" ] && train_lf "$d"
    [ -f "$d/swift_sft.sh" ] && train_swift "$d"
  done
  cat "$TRAIN_LOG" >&2
  log "training done in $(( $(date +%s) - TRAIN_START )) s"
fi

# ---------------------------------------------------------------- summary
field() { "$PY" -c "import json,sys; print(json.load(open(sys.argv[1]))[sys.argv[2]])" "$1" "$2"; }
[ -s "$WORK/lf.json" ] || { log "LLaMA-Factory's loader did not finish: $WORK/logs/lf-load.log"; echo '{}' >"$WORK/lf.json"; }
[ -s "$WORK/swift.json" ] || { log "ms-swift's loader did not finish: $WORK/logs/swift-load.log"; echo '{}' >"$WORK/swift.json"; }
sum() { # key: LLaMA-Factory's plus ms-swift's
  echo $(( $(field "$WORK/lf.json" "$1" 2>/dev/null || echo 0) + $(field "$WORK/swift.json" "$1" 2>/dev/null || echo 0) ))
}
get() { field "$1" "$2" 2>/dev/null || echo 0; }
LE=$(get "$WORK/lf.json" exports) LR=$(get "$WORK/lf.json" records) LL=$(get "$WORK/lf.json" loaded)
SE=$(get "$WORK/swift.json" exports) SR=$(get "$WORK/swift.json" records) SL=$(get "$WORK/swift.json" loaded)
BAD=$(( $(sum bad_size) + $(sum bad_target) + $(sum bad_tokens) + $(sum no_labels) ))
LONGEST=$(( $(get "$WORK/lf.json" longest) > $(get "$WORK/swift.json" longest) ? $(get "$WORK/lf.json" longest) : $(get "$WORK/swift.json" longest) ))
log "LLaMA-Factory: $(cat "$WORK/lf.json")"
log "ms-swift: $(cat "$WORK/swift.json")"
CAPPED=""
[ "$MAX_RECORDS" != 0 ] && CAPPED=" (first $MAX_RECORDS per split)"
echo "check-frameworks: ${#EXPORTS[@]} exports; LLaMA-Factory $LF_VERSION loaded $LL/$LR records of $LE exports," \
  "ms-swift $SWIFT_VERSION $SL/$SR of $SE$CAPPED; torch $TORCH_VERSION; images or targets off: $BAD;" \
  "longest record $LONGEST tokens, $(sum over_cutoff) over the recipe's cutoff;" \
  "two-step training LLaMA-Factory $TRAINED_LF/$RUNS_LF, ms-swift $TRAINED_SW/$RUNS_SW"
[ "$LL" = "$LR" ] && [ "$SL" = "$SR" ] && [ "$BAD" = 0 ] && [ "$LR" -gt 0 ] && [ "$SR" -gt 0 ] \
  && [ "$TRAINED_LF" = "$RUNS_LF" ] && [ "$TRAINED_SW" = "$RUNS_SW" ]
