#!/usr/bin/env bash
# Set up rebar_planner from a fresh clone: a venv with ROS 2 Jazzy from PyPI and every
# dependency at its pinned version, the rosidl interface package rebar_msgs_py built with
# CMake, and rebar_planner installed the way colcon installs an ament_python package
# (executables in <prefix>/lib/rebar_planner, ament index entry, share/rebar_planner).
# Idempotent: steps whose inputs did not change are skipped, so a second run takes seconds.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
VENV=${REBAR_VENV:-$ROOT/.venv}
BUILD=$ROOT/build
PYTHON=${PYTHON:-python3}
log() { printf '[setup] %s\n' "$*"; }
fail() { printf '[setup] error: %s\n' "$*" >&2; exit 1; }
digest() { cat "$@" | sha256sum | cut -d' ' -f1; }

for tool in cmake make cc c++; do
  command -v "$tool" >/dev/null || fail "'$tool' not found: install cmake and a C/C++ compiler (apt-get install cmake g++)"
done

# 1. The virtual environment (Python 3.11 or newer).
if [ ! -x "$VENV/bin/python" ]; then
  "$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 11))' \
    || fail "$PYTHON is $("$PYTHON" --version 2>&1); Python 3.11 or newer is needed (set PYTHON=...)"
  log "creating $VENV"
  "$PYTHON" -m venv "$VENV" || fail "cannot create a venv (apt-get install python3-venv)"
fi
PY=$VENV/bin/python

# 2. ROS 2 Jazzy and every library, pinned.
lock_digest=$(digest "$ROOT/requirements/lock.txt")
if [ "$(cat "$VENV/.rebar-lock" 2>/dev/null)" != "$lock_digest" ]; then
  log "installing pinned packages (requirements/lock.txt)"
  "$PY" -m pip install --quiet --upgrade "pip==26.3"
  "$PY" -m pip install --quiet --no-deps -r "$ROOT/requirements/lock.txt"
  "$PY" -m pip check >/dev/null || fail "pip check reports broken requirements: $("$PY" -m pip check | head -3)"
  echo "$lock_digest" > "$VENV/.rebar-lock"
else
  log "pinned packages already installed"
fi

# 3. The interface packages (rosidl + CMake, installed into the venv prefix): rebar_msgs_py, and
#    tf2_msgs (TFMessage for /tf) where the environment has none (the ROS 2 wheels on PyPI ship none).
export AMENT_PREFIX_PATH=$VENV CMAKE_PREFIX_PATH=$VENV
build_interfaces() {  # name, source directory
  local name=$1 src=$2 stamp=$VENV/.rebar-msgs-$1 digest
  digest=$(cd "$src" && find . -type f | sort | xargs cat | sha256sum | cut -d' ' -f1)-$lock_digest
  if [ "$(cat "$stamp" 2>/dev/null)" = "$digest" ]; then
    log "$name is up to date"
    return
  fi
  log "building $name"
  mkdir -p "$BUILD/$name"
  cmake -S "$src" -B "$BUILD/$name" -DCMAKE_INSTALL_PREFIX="$VENV" \
    -DPython3_EXECUTABLE="$PY" -DBUILD_TESTING=OFF -DCMAKE_BUILD_TYPE=Release > "$BUILD/$name.log" 2>&1 \
    || fail "configuring $name failed, see $BUILD/$name.log: $(grep -m1 -A3 'CMake Error' "$BUILD/$name.log" | tr '\n' ' ')"
  cmake --build "$BUILD/$name" --target install -- -j"$(nproc)" >> "$BUILD/$name.log" 2>&1 \
    || fail "building $name failed, see $BUILD/$name.log"
  echo "$digest" > "$stamp"
}
build_interfaces rebar_msgs_py "$ROOT/rebar_msgs_py"
if [ -f "$VENV/.rebar-msgs-tf2_msgs" ] || ! "$PY" -c 'import tf2_msgs.msg' 2>/dev/null; then
  build_interfaces tf2_msgs "$ROOT/interfaces/tf2_msgs"
fi

# 4. rebar_planner, as colcon installs an ament_python package.
log "installing rebar_planner"
mkdir -p "$BUILD/rebar_planner"
if [ -f "$BUILD/rebar_planner/install.log" ]; then  # drop files of the previous install
  xargs -d '\n' rm -f < "$BUILD/rebar_planner/install.log"
fi
(cd "$ROOT" && "$PY" setup.py --quiet egg_info --egg-base "$BUILD/rebar_planner" \
  build --build-base "$BUILD/rebar_planner/build" \
  install --prefix "$VENV" --record "$BUILD/rebar_planner/install.log" --single-version-externally-managed) \
  > "$BUILD/rebar_planner.log" 2>&1 || fail "installing rebar_planner failed, see $BUILD/rebar_planner.log"
rm -rf "$BUILD/rebar_planner/build/lib"  # stale modules must not come back on the next build
ln -sf "../lib/rebar_planner/rebar" "$VENV/bin/rebar"

# 5. The TO's compiled stage functions (gcc, about a minute the first time; cached per robot
#    under ~/.cache/rebar_planner/to, so later runs and every to_server start load them).
log "building the trajectory-optimization functions (cached)"
(cd "$BUILD" && "$PY" -c 'from rebar_planner.core.robot import RobotModel
from rebar_planner.core.to.parameters import TOParameters
from rebar_planner.core.to.transcription import TransitionProblem
TransitionProblem(RobotModel.from_yaml(), TOParameters())') > "$BUILD/to_cache.log" 2>&1 \
  || fail "building the TO functions failed, see $BUILD/to_cache.log"

log "done: $VENV (ros2 run prefix); the command is $VENV/bin/rebar"
