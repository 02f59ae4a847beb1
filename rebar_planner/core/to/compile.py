"""Compile the TO's per-stage casadi functions (and their Jacobians) with the system C compiler.

casadi's SX virtual machine spends most of a solve in the stage derivatives; generated C
is several times faster. The shared library is keyed by a hash of the serialised
functions, built on first use into the cache folder and loaded with ``casadi.external``.
Without a compiler the interpreted functions are used (slower, same results).
"""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as cs

from rebar_planner.core.to.cache import cache_dir, digest

_LOG = logging.getLogger(__name__)
# -O1: as fast as -O2 on these functions and ten times quicker to build (18 s against 181 s
# for the stage curvature).
COMPILER_FLAGS = ("-O1", "-fPIC", "-shared")
_LIBRARY_VERSION = 2  # bump when what goes into the library changes


def compile_functions(functions: list[cs.Function], tag: str,
                      without_derivatives: list[cs.Function] = ()) -> list[cs.Function] | None:
    """External versions of ``functions`` (with compiled Jacobians) and of ``without_derivatives``,
    in that order, or None if no compiler works."""
    compiler = os.environ.get("CC", "gcc")
    if os.environ.get("REBAR_TO_NO_COMPILE") or shutil.which(compiler) is None:
        return None
    everything = [*functions, *without_derivatives]
    key = digest(cs.__version__, COMPILER_FLAGS, _LIBRARY_VERSION, *(f.serialize() for f in everything))
    library = cache_dir("to") / f"{tag}_{key}.so"
    if not library.is_file():
        try:
            _build(functions, without_derivatives, library, compiler)
        except (OSError, subprocess.CalledProcessError) as exc:
            _LOG.warning("compiling the TO functions failed (%s); using casadi's interpreter", exc)
            return None
    return [cs.external(f.name(), str(library)) for f in everything]


def _build(functions: list[cs.Function], plain: list[cs.Function], library: Path, compiler: str) -> None:
    with tempfile.TemporaryDirectory(dir=library.parent) as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)  # casadi names the generated file after its (relative) name
        try:
            generator = cs.CodeGenerator("to_functions.c")
            for f in functions:
                generator.add(f)
                generator.add(f.jacobian())
            for f in plain:
                generator.add(f)
            generator.generate()
        finally:
            os.chdir(cwd)
        partial = Path(tmp) / "to_functions.so"
        subprocess.run([compiler, *COMPILER_FLAGS, str(Path(tmp) / "to_functions.c"), "-o", str(partial)],
                       check=True, capture_output=True)
        os.replace(partial, library)  # atomic: concurrent builders never load a half-written file
