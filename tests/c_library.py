"""Build a firmware C file for the host as a shared library and load it (ctypes), with the
firmware's own warning flags, so a test can call the C next to its Python twin."""

from __future__ import annotations

import ctypes
import subprocess
from pathlib import Path

C_FLAGS = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2", "-fPIC", "-shared")


def build_c_library(out: Path, *sources: Path) -> ctypes.CDLL:
    """Compile ``sources`` into the shared library ``out`` with gcc and load it."""
    subprocess.run(["gcc", *C_FLAGS, "-o", str(out), *map(str, sources)], check=True)
    return ctypes.CDLL(str(out))
