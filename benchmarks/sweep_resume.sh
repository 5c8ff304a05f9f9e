#!/bin/bash
# A Monte Carlo sweep whose members' hashes repeat (2,000 members over 100 seeds), killed
# with SIGKILL after 5 chunks, interrupted with SIGINT after 10, then resumed with the same
# command: the resumed folder must hold exactly the rows of an uninterrupted run.
#
#   bash benchmarks/sweep_resume.sh        (needs sensorless[sweep] importable)
set -um  # job control: a background job receives SIGINT instead of ignoring it
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"
cat > mc.toml <<'TOML'
[study]
base = "paper-fig2-3"
samples = 2000
seed = 7
keep = ["rms_force_tracking_N"]
[fixed]
duration = 0.05
"model_error.relative" = 0.1
[axes]
"model_error.seed" = { integers = [0, 99] }
TOML
cmd="python -m sensorless sweep mc.toml --chunk 100 --no-plot --quiet"
chunks() { ls out/results/chunk-*.parquet 2>/dev/null | wc -l; }
$cmd --out ref | head -1
$cmd --out out & pid=$!
while [ "$(chunks)" -lt 5 ]; do sleep 0.05; done
kill -KILL $pid; wait $pid; echo "SIGKILL: exit $?, $(chunks) chunks stored"
$cmd --out out & pid=$!
while [ "$(chunks)" -lt 10 ]; do sleep 0.05; done
kill -INT $pid; wait $pid; echo "SIGINT: exit $?, $(chunks) chunks stored"
$cmd --out out | head -1
python - <<'PY'
import pandas as pd
cols = ["member", "hash", "status", "rms_force_tracking_N@run"]
ref = pd.read_parquet("ref/results")[cols].sort_values("member").reset_index(drop=True)
out = pd.read_parquet("out/results")[cols].sort_values("member").reset_index(drop=True)
print(f"rows: uninterrupted {len(ref)}, resumed {len(out)}; distinct hashes "
      f"{ref['hash'].nunique()}; identical row sets: {ref.equals(out)}")
PY
