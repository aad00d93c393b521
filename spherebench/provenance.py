"""What built this mission: the firmware's ABI and library hash, the git description of the
checkout, the dialect's hash and pymavlink's version, for a mission log's sidecar."""

from __future__ import annotations

import hashlib
import subprocess
from functools import lru_cache
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
DIALECT_XML = REPO / "protocol" / "spherebench.xml"


@lru_cache(maxsize=1)
def software_versions() -> dict[str, Any]:
    """Firmware, dialect and pymavlink versions of this checkout (read once per process)."""
    import pymavlink

    from sim.firmware import ABI_VERSION, LIB_PATH

    def sha256(path: Path) -> str | None:
        try:
            return hashlib.sha256(path.read_bytes()).hexdigest()
        except OSError:
            return None

    try:
        described = subprocess.run(
            ["git", "-C", str(REPO), "describe", "--always", "--dirty"],
            capture_output=True, text=True, timeout=5, check=False,
        ).stdout.strip() or None  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        described = None
    return {
        "firmware": {
            "abi_version": ABI_VERSION,
            "library_sha256": sha256(LIB_PATH),
            "git_describe": described,
        },
        "dialect": {"name": "spherebench", "xml_sha256": sha256(DIALECT_XML)},
        "pymavlink": getattr(pymavlink, "__version__", None),
    }
