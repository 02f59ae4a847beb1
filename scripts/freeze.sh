#!/usr/bin/env bash
# Rewrite requirements/lock.txt from the current .venv (PyPI project names, exact versions).
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
"$ROOT/.venv/bin/python" - "$ROOT/requirements/lock.txt" <<'PY'
import importlib.metadata as md
import sys

# Only what pip installed: the ROS wheels also unpack egg-info of their own Python packages
# (action_msgs, rclpy, ...), which are not PyPI projects; CMake adds rebar_msgs_py's.
installed = [d for d in md.distributions() if (d.read_text("INSTALLER") or "").strip() == "pip"]
pins = sorted({(d.metadata["Name"], d.version) for d in installed}, key=lambda p: p[0].lower())
lines = ["# Every package of the environment at an exact version (ROS 2 Jazzy from PyPI + libraries).",
         "# Regenerate: scripts/freeze.sh"]
lines += [f"{name}=={version}" for name, version in pins if name.lower() not in {"pip", "rebar-planner"}]
open(sys.argv[1], "w").write("\n".join(lines) + "\n")
PY
