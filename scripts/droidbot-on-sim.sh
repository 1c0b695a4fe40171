#!/usr/bin/env bash
# Real DroidBot on the simulator, beside sage's dfs-greedy and bfs-greedy.
#
#   bash scripts/droidbot-on-sim.sh DROIDBOT_DIR [--apps N] [--first K] [--screens S]
#        [--seeds 1,2,3] [--steps 600] [--out DIR]
#
# DROIDBOT_DIR is a checkout of honeynet/droidbot (the baselines model commit
# 52aeea4a937cdeffb9c0c87be0e5e91b9e33d3c6):
#   git clone https://github.com/honeynet/droidbot && git -C droidbot checkout 52aeea4
#
# For each generated app (sim:gen:ARCHETYPE:N, N = K..K+N-1, archetypes mixed as in
# `sage explore compare`, S functional screens) and each seed, it serves the app with
# `sage sim serve-adb --seed SEED --truth-log ...`, runs DroidBot's own
# UtgGreedySearchPolicy (dfs_greedy and bfs_greedy) on it for STEPS events through
# scripts/droidbot_on_sim.py (PYTHONHASHSEED=SEED: DroidBot's Python iterates sets of
# state strings in the order of their salted hashes), and runs `sage explore --policy
# dfs-greedy|bfs-greedy --seed SEED` on the same app (whose set order is CPython's
# under PYTHONHASHSEED=SEED; exact for CPython 3.11 or later, whose string hash is
# SipHash-1-3). It prints one row per app, seed
# and policy (truth screens after 50, 100, 200, 300 and STEPS events, and how many
# events the two runs agree on: the same state before each event) and a summary, and
# writes rows.tsv to the output folder.
#
# DroidBot needs networkx only (the policy, graph, state and event code); it is
# installed once into a cached virtual environment ($SAGE_CACHE, default
# ~/.cache/sage/droidbot-venv). Not part of the default test command.
set -euo pipefail

usage() { sed -n '2,26p' "$0" | sed 's/^# \{0,1\}//'; exit "${1:-0}"; }
[ $# -ge 1 ] || usage 2
case "$1" in -h|--help) usage 0 ;; esac
[ -d "$1" ] || { echo "error: $1: no such folder (DROIDBOT_DIR, a checkout of honeynet/droidbot)" >&2; exit 2; }
DROIDBOT=$(cd "$1" && pwd); shift
[ -f "$DROIDBOT/droidbot/input_policy.py" ] || {
  echo "error: $DROIDBOT/droidbot/input_policy.py not found: DROIDBOT_DIR must be a checkout of honeynet/droidbot" >&2
  exit 2
}
APPS=10; FIRST=1; SCREENS=400; SEEDS=1; STEPS=600; OUT=runs/droidbot-on-sim
while [ $# -gt 0 ]; do
  case "$1" in
    --apps) APPS=$2; shift 2 ;;
    --first) FIRST=$2; shift 2 ;;
    --screens) SCREENS=$2; shift 2 ;;
    --seeds) SEEDS=$2; shift 2 ;;
    --steps) STEPS=$2; shift 2 ;;
    --out) OUT=$2; shift 2 ;;
    -h|--help) usage 0 ;;
    *) echo "error: unknown argument $1" >&2; usage 2 ;;
  esac
done

ROOT=$(cd "$(dirname "$0")/.." && pwd)
HERE=$ROOT/scripts
CACHE=${SAGE_CACHE:-$HOME/.cache/sage}
VENV=$CACHE/droidbot-venv
if [ ! -x "$VENV/bin/python" ] || ! "$VENV/bin/python" -c "import networkx" 2>/dev/null; then
  echo "setting up $VENV (networkx) ..." >&2
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet "networkx>=3,<4"
fi
SAGE=${SAGE:-$ROOT/target/release/sage}
if [ -z "${SAGE_NO_BUILD:-}" ]; then
  (cd "$ROOT" && cargo build --release -q -p sage-cli)
fi
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
ARCHS=(tabs drawer onboarding login-first utility webview)
MARKS="50,100,200,300,$STEPS"
ROWS=$OUT/rows.tsv
printf 'app\tarchetype\tseed\tpolicy\twho\t%s\tagree\n' "$(echo "$MARKS" | tr , '\t')" > "$ROWS"

for N in $(seq "$FIRST" $((FIRST + APPS - 1))); do
  A=${ARCHS[$(( (N - 1) % 6 ))]}
  APP=$OUT/app$N.json
  "$SAGE" sim generate --seed "$N" --screens "$SCREENS" --archetype "$A" --out "$APP" > /dev/null
  for SEED in $(echo "$SEEDS" | tr , ' '); do
    for POL in dfs bfs; do
      TAG=app$N-seed$SEED-$POL
      TRUTH=$OUT/$TAG.truth.jsonl
      "$SAGE" sim serve-adb --app "sim:$APP" --port 0 --seed "$SEED" --truth-log "$TRUTH" > "$OUT/$TAG.serve" 2> /dev/null &
      SERVER=$!
      for _ in $(seq 100); do [ -s "$OUT/$TAG.serve" ] && break; sleep 0.05; done
      read -r PORT PKG ACT < <(python3 -c "import json,sys; d=json.load(open(sys.argv[1])); print(d['port'], d['package'], d['activity'])" "$OUT/$TAG.serve")
      PYTHONHASHSEED=$SEED "$VENV/bin/python" "$HERE/droidbot_on_sim.py" --droidbot "$DROIDBOT" \
        --port "$PORT" --package "$PKG" --activity "$ACT" --policy "${POL}_greedy" \
        --events "$STEPS" --marks "$MARKS" --truth-log "$TRUTH" --result "$OUT/$TAG.droidbot.json" \
        > "$OUT/$TAG.droidbot.log" 2>&1 || { kill "$SERVER"; echo "error: DroidBot failed, see $OUT/$TAG.droidbot.log" >&2; exit 1; }
      kill "$SERVER"; wait "$SERVER" 2> /dev/null || true
      "$SAGE" explore --app "sim:$APP" --policy "$POL-greedy" --steps "$STEPS" --seed "$SEED" --json \
        --out "$OUT/$TAG.sage" > "$OUT/$TAG.sage.json" 2> /dev/null
      python3 - "$OUT/$TAG" "$N" "$A" "$SEED" "$POL" "$MARKS" >> "$ROWS" <<'PY'
import json, re, sys
tag, n, arch, seed, pol, marks = sys.argv[1:]
marks = [int(m) for m in marks.split(",")]
db = json.load(open(tag + ".droidbot.json"))
at = {a["events"]: a["truth_visited"] for a in db["at"]}
# sage: the functional truth screens of the observations up to each step
truth = json.load(open(tag + ".sage/checkpoint.json"))["extra"]["sim"]["truth"]
functional, seen, ours = set(truth["functional"]), set(), {}
for line in open(tag + ".sage/events.jsonl"):
    e = json.loads(line)
    if e["kind"] == "observe":
        i = truth["ids"][e["obs"]]
        if i in functional:
            seen.add(i)
        for m in marks:
            if e["step"] <= m:
                ours[m] = len(seen)
# How many events the two runs agree on: DroidBot's log names the state each event
# was chosen in ("Action: ...(state=S, ..."; none for start and stop intents), sage's
# events.jsonl the state before each step (`droidbot` records); both are DroidBot's
# state strings.
theirs = []
for line in open(tag + ".droidbot.log"):
    if line.startswith("Action:"):
        m = re.search(r"state=([0-9a-f]{32})", line)
        theirs.append(m.group(1) if m else None)
before = {}
for line in open(tag + ".sage/events.jsonl"):
    e = json.loads(line)
    if e["kind"] == "droidbot":
        before[e["step"]] = e["state"]
agree = len(theirs)
for k, s in enumerate(theirs):
    o = before.get(k)  # event k + 1 was chosen after step k
    if s is not None and o is not None and s != o:
        agree = k
        break
print("\t".join([n, arch, seed, pol, "droidbot"] + [str(at[m]) for m in marks] + [str(agree)]))
print("\t".join([n, arch, seed, pol, "sage"] + [str(ours.get(m, len(seen))) for m in marks] + [str(agree)]))
PY
      tail -2 "$ROWS" | tr '\t' ' ' >&2
    done
  done
done

python3 - "$ROWS" <<'PY'
import csv, sys, statistics
rows = list(csv.DictReader(open(sys.argv[1]), delimiter="\t"))
last = [k for k in rows[0] if k != "agree"][-1]
print(f"truth screens after {last} events (mean, min) over {len({(r['app'], r['seed']) for r in rows})} app-seed runs:")
for pol in ("dfs", "bfs"):
    for who in ("droidbot", "sage"):
        v = [int(r[last]) for r in rows if r["policy"] == pol and r["who"] == who]
        print(f"  {pol}-greedy  {who:9} mean {statistics.mean(v):6.1f}  min {min(v):3}  below 25: {sum(x < 25 for x in v)} of {len(v)}")
runs = [r for r in rows if r["who"] == "sage"]
same = sum(int(r["agree"]) >= int(last) for r in runs)
print(f"runs that agree with DroidBot's event for event to the end: {same} of {len(runs)}")
print(f"rows: {sys.argv[1]}")
PY
