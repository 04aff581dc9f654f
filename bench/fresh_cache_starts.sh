#!/usr/bin/env bash
# How often a mission starts right after numba's cache was built (conn_maint/ros/dds.py quotes
# its figure): N times, an empty NUMBA_CACHE_DIR, the warm-up, then a 0.3 s mission with 60
# obstacles in range. Prints "started K of N". Run from the repository, after `make setup`.
set -uo pipefail
n=${1:-6}
py=${PYTHON:-.venv/bin/python}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
ok=0
for i in $(seq 1 "$n"); do
  rm -rf "$work/cache"
  NUMBA_CACHE_DIR="$work/cache" "$py" -m conn_maint.warmup 2>/dev/null
  if NUMBA_CACHE_DIR="$work/cache" timeout 200 "$py" -m conn_maint.cli.main run --duration 0.3 \
      --set obstacles.x_min=-6 --set obstacles.x_max=6 --set obstacles.count=60 \
      --out "$work/run$i.mcap" > /dev/null 2> "$work/run$i.err"; then
    ok=$((ok + 1))
  else
    grep -m1 "not ready" "$work/run$i.err"
  fi
done
echo "started $ok of $n"
