#!/usr/bin/env bash
# A checkout of an earlier commit for `conn-maint bench ros --baseline DIR`: a git worktree of
# COMMIT at DIR, its compiled functions warmed into its own cache (its __pycache__), run with this
# project's venv.
#   bash bench/baseline.sh 0b02a0a /tmp/baseline && .venv/bin/conn-maint bench ros --baseline /tmp/baseline --json
set -euo pipefail
commit="${1:?commit}"; dir="${2:?directory}"
repo="$(cd "$(dirname "$0")/.." && pwd)"
git -C "$repo" worktree add -f "$dir" "$commit"
PYTHONPATH="$dir" "$repo/.venv/bin/python" -m conn_maint.warmup
