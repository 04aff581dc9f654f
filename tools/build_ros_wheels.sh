#!/usr/bin/env bash
# Build the wheels `make ros2` installs from the tagged ROS 2 Jazzy sources (Apache-2.0), for a
# machine without a Jazzy install:
#     tools/build_ros_wheels.sh wheels/ros && make ros2 ROS_WHEELS=wheels/ros
# ros2cli 0.32.2 (ros2 topic, node, param, service, interface, pkg, run), rosidl_runtime_py 0.13.1,
# launch 3.4.3 (launch, launch_xml, launch_yaml) and launch_ros 0.26.6 (launch_ros, ros2launch):
# the Jazzy branch heads. Needs git and a network path to github.com (ROS_GIT_BASE: another base
# URL or folder holding the same repositories, e.g. a mirror).
set -euo pipefail
out="${1:?usage: tools/build_ros_wheels.sh OUT_DIR}"
base="${ROS_GIT_BASE:-https://github.com/ros2}"
python="${PYTHON:-$(cd "$(dirname "$0")/.." && pwd)/.venv/bin/python}"
[ -x "$python" ] || python="$(command -v python3)"
command -v git >/dev/null || { echo "build_ros_wheels: needs git (apt install git)" >&2; exit 2; }
mkdir -p "$out"
out="$(cd "$out" && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
# repository tag package-folder...
while read -r repo tag packages; do
  src="$work/$repo"
  git -c advice.detachedHead=false clone --quiet --depth 1 --branch "$tag" "$base/$repo" "$src"
  for pkg in $packages; do
    "$python" -m pip wheel --quiet --no-deps --wheel-dir "$out" "$src/$pkg" >"$work/pip.log" 2>&1 \
      || { cat "$work/pip.log" >&2; echo "build_ros_wheels: $pkg failed" >&2; exit 1; }
    echo "build_ros_wheels: $pkg ($repo $tag)"
  done
done <<'LIST'
ros2cli 0.32.2 ros2cli ros2topic ros2node ros2param ros2service ros2pkg ros2run ros2interface
rosidl_runtime_py 0.13.1 .
launch 3.4.3 launch launch_xml launch_yaml
launch_ros 0.26.6 launch_ros ros2launch
LIST
echo "build_ros_wheels: wheels in $out; next: make ros2 ROS_WHEELS=$out"
