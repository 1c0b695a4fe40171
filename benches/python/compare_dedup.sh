#!/usr/bin/env bash
# `sage graph dedup` against the plain-Python baseline on two corpora built from the real
# dumps: ~2,000 distinct screens (renamed-subtree variants) and recaptures of a few dozen
# screens, 10,000 dumps each. Checks that both give the same groups and prints the
# speed-up, in wall time and (with /usr/bin/time) in CPU time, which a loaded machine
# disturbs far less. Usage: benches/python/compare_dedup.sh [FIXTURE_DUMPS] [WORKDIR]
set -euo pipefail
here="$(cd "$(dirname "$0")/../.." && pwd)"
dumps="${1:-$here/../shared/fixtures/dumps}"
work="${2:-${TMPDIR:-/tmp}/sage-dedup-bench}"
sage="$here/target/release/sage"
[ -x "$sage" ] || (cd "$here" && cargo build --release -p sage-cli)
[ -d "$dumps" ] || { echo "no dumps at $dumps (the fixtures are absent): nothing to compare"; exit 0; }
mkdir -p "$work"
# CPU time (user + sys) of a command into a file, when /usr/bin/time is there.
cpu() {
  local out="$1"; shift
  if [ -x /usr/bin/time ]; then
    /usr/bin/time -f "%U %S" -o "$out" "$@"
  else
    echo "nan nan" > "$out"; "$@"
  fi
}
run() {
  local name="$1" screens="$2"
  local dir="$work/$name"
  if [ ! -d "$dir" ]; then
    "$sage" graph corpus --from "$dumps" --out "$dir" --files 10000 --screens "$screens" >/dev/null
  fi
  sync
  # Time each (best of REPEAT), the page cache warmed right before every run: some
  # machines reclaim the pages of files not read for a few seconds (a VM's proactive
  # reclaim), so one warm-up at the start would leave later runs reading from disk.
  local best_r=999999 best_p=999999 cpu_r=999999 cpu_p=999999
  for _ in $(seq "${REPEAT:-3}"); do
    cat "$dir"/*.xml > /dev/null
    cpu "$work/$name.sage.cpu" "$sage" graph dedup --json "$dir" > "$work/$name.sage.json"
    cat "$dir"/*.xml > /dev/null
    cpu "$work/$name.py.cpu" python3 "$here/benches/python/dedup_baseline.py" "$dir" > "$work/$name.py.json"
    best_r=$(python3 -c "import json;print(min($best_r, json.load(open('$work/$name.sage.json'))['seconds']))")
    best_p=$(python3 -c "import json;print(min($best_p, json.load(open('$work/$name.py.json'))['seconds']))")
    cpu_r=$(python3 -c "print(min($cpu_r, sum(map(float, open('$work/$name.sage.cpu').read().split()[-2:]))))")
    cpu_p=$(python3 -c "print(min($cpu_p, sum(map(float, open('$work/$name.py.cpu').read().split()[-2:]))))")
  done
  python3 - "$work/$name.sage.json" "$work/$name.py.json" "$name" "$best_r" "$best_p" "$cpu_r" "$cpu_p" <<'PY'
import json, sys
r, p = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
same = sorted(map(sorted, r["groups"])) == sorted(map(sorted, p["groups"]))
rs, ps, rc, pc = map(float, sys.argv[4:8])
print(f"{sys.argv[3]}: {r['screens']} dumps -> {len(r['groups'])} screens (python: {len(p['groups'])}), "
      f"same groups: {same}; wall: sage {rs:.3f} s, python {ps:.3f} s: {ps / rs:.1f}x; "
      f"cpu: sage {rc:.2f} s, python {pc:.2f} s: {pc / rc:.1f}x")
sys.exit(0 if same else 1)
PY
}
run distinct2000 2000
run recaptures40 40
