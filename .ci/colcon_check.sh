#!/usr/bin/env bash
# Build conn_maint_interfaces and conn_maint with colcon in one temporary workspace, as on a Jazzy
# machine (colcon-core, colcon-ros, colcon-cmake, colcon-python-setup-py, ament_cmake and the rosidl
# generators from PyPI); fail unless every console script is installed in
# install/conn_maint/lib/conn_maint/ (where `ros2 run` finds executables), the messages' Python module
# and type support libraries are installed, and a built message serialises under rclpy.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
ws="$(mktemp -d)"
trap 'rm -rf "$ws"' EXIT
python="${PYTHON:-$(command -v python3.11 || command -v python3)}"
"$python" -m venv "$ws/venv"
pins=$(grep -E '^(ros-jazzy-rclpy|ros-jazzy-common-interfaces|numpy)' "$repo/requirements.txt")
# shellcheck disable=SC2086
"$ws/venv/bin/pip" install --quiet $pins -r "$repo/requirements-build.txt" \
    -r "$repo/requirements-colcon.txt" setuptools
"$ws/venv/bin/python" "$repo/tools/build_interfaces.py" --venv "$ws/venv" --fix-paths-only
mkdir -p "$ws/src"
ln -s "$repo" "$ws/src/conn_maint"
# colcon does not look inside a package's folder, so the interfaces are a base path of their own
(cd "$ws" && PATH="$ws/venv/bin:$PATH" AMENT_PREFIX_PATH="$ws/venv" CMAKE_PREFIX_PATH="$ws/venv" \
    colcon build --base-paths src "$repo/conn_maint_interfaces" \
    --cmake-args -DPython3_EXECUTABLE="$ws/venv/bin/python" -DBUILD_TESTING=OFF \
    >"$ws/build.log" 2>&1) || { cat "$ws/build.log"; echo "colcon build failed"; exit 1; }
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
for f in share/conn_maint/package.xml share/ament_index/resource_index/packages/conn_maint share/conn_maint/config/default.yaml share/conn_maint/launch/mission.launch.py; do
  [ -e "$ws/install/conn_maint/$f" ] && echo "colcon: ok   $f" || { echo "colcon: MISSING $f"; missing=1; }
done
iface="$ws/install/conn_maint_interfaces"
for f in share/conn_maint_interfaces/msg/Inbox.msg share/ament_index/resource_index/packages/conn_maint_interfaces \
         lib/libconn_maint_interfaces__rosidl_typesupport_fastrtps_c.so; do
  [ -e "$iface/$f" ] && echo "colcon: ok   conn_maint_interfaces/$f" || { echo "colcon: MISSING conn_maint_interfaces/$f"; missing=1; }
done
# the built type, from the workspace's install tree (its libraries on the path before Python starts)
site=$(echo "$iface"/lib/python3*/site-packages)
if LD_LIBRARY_PATH="$iface/lib:${LD_LIBRARY_PATH:-}" PYTHONPATH="$site" "$ws/venv/bin/python" -c "
from conn_maint_interfaces.msg import Inbox, InboxEntry
from rclpy.serialization import deserialize_message, serialize_message
m = Inbox(run_id='x', receiver=1, entries=[InboxEntry(sender=2, arrived=True)])
assert deserialize_message(serialize_message(m), Inbox) == m
"; then echo "colcon: ok   conn_maint_interfaces/msg/Inbox serialises under rclpy"
else echo "colcon: conn_maint_interfaces/msg/Inbox does not load"; missing=1; fi
exit $missing
