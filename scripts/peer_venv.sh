#!/usr/bin/env bash
# Make .peer-venv/ from requirements/peer.txt: crocoddyl 3.2.1, mim-solvers 0.3, pinocchio 4.0.0 for the
# peer rows of bench/to.py (bench/peer_crocoddyl.py), apart from the product's venv and lock.
# Idempotent: nothing is installed when the venv already holds this lock.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
VENV=${REBAR_PEER_VENV:-$ROOT/.peer-venv}
LOCK=$ROOT/requirements/peer.txt
PYTHON=${PYTHON:-python3}
log() { printf '[peer-venv] %s\n' "$*"; }
fail() { printf '[peer-venv] error: %s\n' "$*" >&2; exit 1; }

if [ ! -x "$VENV/bin/python" ]; then
  "$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 10))' \
    || fail "$PYTHON is $("$PYTHON" --version 2>&1); the peer wheels need Python 3.10 or newer (set PYTHON=...)"
  log "creating $VENV"
  "$PYTHON" -m venv "$VENV" || fail "cannot create a venv (apt-get install python3-venv)"
fi
PY=$VENV/bin/python

lock_digest=$(sha256sum "$LOCK" | cut -d' ' -f1)
if [ "$(cat "$VENV/.peer-lock" 2>/dev/null)" = "$lock_digest" ]; then
  log "already up to date: $VENV"
  exit 0
fi
log "installing requirements/peer.txt"
"$PY" -m pip install --quiet --no-deps -r "$LOCK" || fail "pip could not install requirements/peer.txt"
"$PY" -m pip check >/dev/null || fail "pip check reports broken requirements: $("$PY" -m pip check | head -3)"
"$PY" -c 'import crocoddyl, mim_solvers, pinocchio' || fail "the peer packages do not import"
echo "$lock_digest" > "$VENV/.peer-lock"
log "done: $VENV ($("$PY" -c 'import crocoddyl, pinocchio; print("crocoddyl", crocoddyl.__version__, "pinocchio", pinocchio.__version__)'))"
