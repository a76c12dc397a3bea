#!/usr/bin/env bash
# The bounded mutation check of the transfer and identification code (issue 12; docs/mutation.md):
# cosmic-ray (pinned in the `mutation` extra) over the modules of cosmic-ray.toml, numba's JIT
# disabled, in SHARDS copies of the code at once, within BUDGET seconds (30 minutes) in all.
# Not part of the default test run.
#
#   pip install -e '.[test,mutation]'
#   benchmarks/mutation/run.sh            # a new session
#   benchmarks/mutation/run.sh --resume   # go on with the pending mutants of the last one
#
# Results in OUT (default results/mutation/): the sessions, summary.json, survivors.md.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
PY=${PYTHON:-$ROOT/.venv/bin/python}
BUDGET=${BUDGET:-1800}
SHARDS=${SHARDS:-2}
OUT=${OUT:-$ROOT/results/mutation}
CONFIG=${CONFIG:-$ROOT/benchmarks/mutation/cosmic-ray.toml}
export NUMBA_DISABLE_JIT=1 PATH="$(dirname "$PY"):$PATH"
start=$(date +%s)
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
mkdir -p "$OUT"

# every shard mutates a fresh copy of its own (cosmic-ray writes each mutant into the file)
for k in $(seq 0 $((SHARDS - 1))); do
    mkdir -p "$WORK/$k"
    cp -r "$ROOT/src" "$ROOT/tests" "$ROOT/benchmarks" "$ROOT/pyproject.toml" "$WORK/$k/"
    find "$WORK/$k" -name __pycache__ -prune -exec rm -rf {} +
done
if [[ "${1:-}" != "--resume" ]]; then
    rm -f "$OUT"/session-*.sqlite
    (cd "$WORK/0" && cosmic-ray init "$CONFIG" "$OUT/all.sqlite")
    for k in $(seq 0 $((SHARDS - 1))); do
        cp "$OUT/all.sqlite" "$OUT/session-$k.sqlite"
        (cd "$WORK/0" && python benchmarks/mutation/pick.py "$CONFIG" "$OUT/session-$k.sqlite" \
            "$k" "$SHARDS")
    done
    rm "$OUT/all.sqlite"
fi
(cd "$WORK/0" && PYTHONPATH="$WORK/0/src" python benchmarks/mutation/tests.py > "$OUT/baseline.txt") \
    || { echo "the test subset fails on the unmutated code: see $OUT/baseline.txt"; exit 1; }

left=$((BUDGET - ($(date +%s) - start)))
pids=()
for k in $(seq 0 $((SHARDS - 1))); do
    (cd "$WORK/$k" && PYTHONPATH="$WORK/$k/src" timeout -s INT -k 30 "$left" \
        cosmic-ray exec "$CONFIG" "$OUT/session-$k.sqlite" > "$OUT/exec-$k.log" 2>&1) &
    pids+=($!)
done
status=0
for p in "${pids[@]}"; do wait "$p" || status=$?; done
[[ $status -ne 0 ]] && echo "stopped before the end (the time budget of ${BUDGET} s, or an interrupt): --resume goes on"

python "$ROOT/benchmarks/mutation/report.py" "$OUT" "$OUT"/session-*.sqlite
echo "elapsed: $(( $(date +%s) - start )) s (budget ${BUDGET} s, ${SHARDS} shards)"
