#!/usr/bin/env bash
# One member of a pipeline end to end (init to report) with two builds side
# by side: each build runs its own pipeline file cut to its first μ and
# first seed, in a data folder of its own under WORK, both started together
# on one thread each (as `grancool run --jobs 2` would run two members).
# Prints each wall time and the wall time per decade of t from each side's
# md cost record (`grancool cost`, read by NEW_BIN; a build from before
# 2026-12-24 writes none).
#
#   scripts/bench-member.sh WORK BASE_BIN BASE_YAML NEW_BIN NEW_YAML
#
# For issue #25's baseline, BASE_YAML can be the file as it was then:
#   git show fbc31d1:pipelines/paper-fast.yaml > /tmp/paper-fast-0.3.1.yaml
# WORK must not exist yet (nothing of an earlier comparison is reused).
set -euo pipefail
cd "$(dirname "$0")/.."
usage='usage: scripts/bench-member.sh WORK BASE_BIN BASE_YAML NEW_BIN NEW_YAML'
[ $# -eq 5 ] || { echo "$usage" >&2; exit 2; }
work=$1
[ ! -e "$work" ] || { echo "bench-member: $work exists; give a new folder" >&2; exit 2; }
mkdir -p "$work"
cut_to_one() { # yaml out: the first μ and seed, data in the member's folder
  python3 - "$1" "$2" <<'PY'
import re, sys
src, out = sys.argv[1:]
text = open(src).read()
def first(key, text):
    m = re.search(rf"^(\s*{key}:\s*)\[([^\]]*)\]", text, re.M)
    if not m:
        sys.exit(f"bench-member: {src}: no list for '{key}'")
    return text[:m.start()] + m.group(1) + "[" + m.group(2).split(",")[0].strip() + "]" + text[m.end():]
text = first("mu", first("seeds", text))
text, n = re.subn(r"^data:.*$", "data: data", text, flags=re.M)
if n != 1:
    sys.exit(f"bench-member: {src}: no top-level 'data:' key")
open(out, "w").write(text)
PY
}
pids=()
for side in base new; do
  if [ $side = base ]; then bin=$2 yaml=$3; else bin=$4 yaml=$5; fi
  mkdir -p "$work/$side"
  cut_to_one "$yaml" "$work/$side/member.yaml"
  bin=$(realpath "$bin")
  (
    cd "$work/$side"
    s=$(date +%s.%N)
    RAYON_NUM_THREADS=1 "$bin" run member.yaml >run.log 2>&1
    e=$(date +%s.%N)
    python3 -c "import sys; print(f'{sys.argv[1]}: {float(sys.argv[3]) - float(sys.argv[2]):.1f} s')" \
      "$side" "$s" "$e" >wall.txt
  ) &
  pids+=($!)
done
status=0
for p in "${pids[@]}"; do wait "$p" || status=1; done
for side in base new; do
  cat "$work/$side/wall.txt" 2>/dev/null || echo "$side: failed, see $work/$side/run.log"
  "$(realpath "$4")" cost "$work/$side"/data/cache/md/*/ || echo "$side: no md cost record"
done
exit $status
