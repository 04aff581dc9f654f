#!/usr/bin/env bash
# Build conn_maint with colcon (from PyPI: colcon-core, colcon-ros, colcon-python-setup-py and
# ros-ament-package) in a temporary workspace; fail unless every console script is installed in
# install/conn_maint/lib/conn_maint/ (where `ros2 run` finds executables).
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
ws="$(mktemp -d)"
trap 'rm -rf "$ws"' EXIT
python="${PYTHON:-$(command -v python3.11 || command -v python3)}"
"$python" -m venv "$ws/venv"
"$ws/venv/bin/pip" install --quiet -r "$repo/requirements-colcon.txt" setuptools
mkdir -p "$ws/src"
ln -s "$repo" "$ws/src/conn_maint"
(cd "$ws" && PATH="$ws/venv/bin:$PATH" colcon build --base-paths src >"$ws/build.log" 2>&1) || {
  cat "$ws/build.log"; echo "colcon build failed"; exit 1; }
expected=$("$ws/venv/bin/python" - "$repo/setup.py" <<'PY'
import re, sys
text = open(sys.argv[1]).read()
print(" ".join(re.findall(r'"([\w-]+) = conn_maint', text)))
PY
)
missing=0
for exe in $expected; do
  if [ -x "$ws/install/conn_maint/lib/conn_maint/$exe" ]; then echo "colcon: ok   lib/conn_maint/$exe"
  else echo "colcon: MISSING lib/conn_maint/$exe"; missing=1; fi
done
for f in share/conn_maint/package.xml share/ament_index/resource_index/packages/conn_maint share/conn_maint/config/default.yaml; do
  [ -e "$ws/install/conn_maint/$f" ] && echo "colcon: ok   $f" || { echo "colcon: MISSING $f"; missing=1; }
done
exit $missing
