#!/usr/bin/env bash
# Run the test suite against the installed package (re-running the idempotent setup first,
# so the executables under .venv/lib/rebar_planner match the source). Arguments go to pytest:
#   scripts/test.sh                 every test (what CI runs)
#   scripts/test.sh -m "not slow"   the quick subset
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
VENV=${REBAR_VENV:-$ROOT/.venv}
"$ROOT/scripts/setup.sh" > /dev/null
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST  # DDS never leaves this machine
export FASTDDS_BUILTIN_TRANSPORTS=UDPv4  # on loopback; no shared memory (rebar_planner/harness.py says why)
unset ROS_STATIC_PEERS
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(( $$ % 100 + 1 ))}  # tests lease their own; this covers stray clients
cd "$ROOT"
exec "$VENV/bin/python" -m pytest "$@"
