"""The twin's ground truth on the bus (``spherebench/<rover>/twin/truth``): one JSON object per
sample, what no real rover can send, published so estimators can be scored live. Pure."""

from __future__ import annotations

import json
from typing import Any

TRUTH_FIELDS = ("t", "x", "y", "z", "speed", "heading", "forward", "lateral", "soc", "pack_v")
"""Keys of a twin/truth sample: sim time (s, = the firmware's time since boot), shell centre
(m, world), speed along the heading (m/s), heading (rad), pendulum-assembly forward and lateral
angles from the vertical (rad, the SB_PENDULUM definitions), state of charge (0..1) and pack
terminal voltage (V)."""


def truth_json(truth: Any) -> str:
    """One twin/truth sample (TRUTH_FIELDS) from a ``sim.twin.Truth``."""
    x, y, z = truth.pos
    values = (truth.t, x, y, z, truth.speed, truth.heading, truth.forward, truth.lateral,
              truth.soc, truth.pack_voltage)  # fmt: skip
    return json.dumps(dict(zip(TRUTH_FIELDS, (round(v, 7) for v in values), strict=True)))


def parse_truth(payload: bytes | str) -> dict[str, float] | None:
    """A twin/truth sample as a dict of floats, or None when it is not one (ignored)."""
    try:
        d = json.loads(payload)
        return {k: float(d[k]) for k in TRUTH_FIELDS}
    except (ValueError, KeyError, TypeError):
        return None
