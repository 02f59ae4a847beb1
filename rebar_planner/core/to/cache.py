"""On-disk cache for generated artefacts of the TO (sanitised URDFs, compiled NLP libraries)."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def cache_dir(*parts: str) -> Path:
    """The cache folder ``$REBAR_CACHE_DIR`` (default ``~/.cache/rebar_planner``) / parts, created."""
    root = Path(os.environ.get("REBAR_CACHE_DIR", Path.home() / ".cache" / "rebar_planner"))
    path = root.joinpath(*parts)
    path.mkdir(parents=True, exist_ok=True)
    return path


def digest(*items: object) -> str:
    """A short stable hash of the items' text, to key cache entries."""
    h = hashlib.sha256()
    for item in items:
        h.update(repr(item).encode())
        h.update(b"\0")
    return h.hexdigest()[:16]
