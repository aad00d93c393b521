"""What a command leaves for a person or a script: the CSV trace, the PNG plot, and its report
printed as JSON or as text."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sim.runner import RunResult


def write_trace_csv(result: RunResult, path: Path) -> None:
    """Write the trace as CSV, one row per trace sample: the ground truth (TRACE_COLUMNS), then
    the firmware's own view (fw_* columns) when it flew the run."""
    path.parent.mkdir(parents=True, exist_ok=True)
    from sim.runner import TRACE_COLUMNS  # the twin only when a trace is written

    names = [*TRACE_COLUMNS, *(k for k in result.trace if k not in TRACE_COLUMNS)]
    cols = [result.trace[c] for c in names]
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(names)
        for row in zip(*cols, strict=True):
            w.writerow([f"{v:.6g}" for v in row])


def write_plot_png(result: RunResult, path: Path) -> None:
    """Plot trajectory, speed, pendulum angles, motor currents and pack state to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = result.trace
    t = tr["t"]
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5), constrained_layout=True)
    fig.suptitle(
        f"spherebench twin: {result.scenario.name or 'scenario'} (seed {result.scenario.seed})"
    )
    a = ax[0, 0]
    a.plot(tr["x"], tr["y"], lw=1.5)
    a.plot(tr["x"][:1], tr["y"][:1], "go", label="start")
    a.plot(tr["x"][-1:], tr["y"][-1:], "rs", label="end")
    a.set(xlabel="x (m)", ylabel="y (m)", title="trajectory (world)")
    a.set_aspect("equal", adjustable="datalim")
    a.legend(loc="best")
    a.grid(alpha=0.3)
    a = ax[0, 1]
    a.plot(t, tr["speed"], label="speed (m/s)")
    if "fw_speed_mps" in tr:
        a.plot(t, tr["fw_speed_ref_mps"], "k:", label="reference (prefiltered)")
        a.plot(t, tr["fw_speed_mps"], "--", lw=0.8, label="firmware estimate")
    else:
        a.plot(t, tr["shell_spin"] * 0.25, "--", label="ω·R (m/s)")
    a.set(xlabel="t (s)", title="forward speed")
    a.legend(loc="best")
    a.grid(alpha=0.3)
    a = ax[1, 0]
    a.plot(t, tr["forward_deg"], label="forward")
    a.plot(t, tr["lateral_deg"], label="lateral")
    if "fw_forward_deg" in tr:
        a.plot(t, tr["fw_forward_deg"], "--", lw=0.8, label="forward, firmware estimate")
        a.plot(t, tr["lateral_joint_deg"], label="lateral joint (to the shaft)")
        a.plot(t, tr["fw_lateral_ref_deg"], "k:", label="lateral joint reference")
    a.set(xlabel="t (s)", ylabel="deg", title="pendulum angle from vertical")
    a.legend(loc="best")
    a.grid(alpha=0.3)
    a = ax[1, 1]
    a.plot(t, tr["motor1_current_a"], label="motor 1 (A)")
    a.plot(t, tr["motor2_current_a"], label="motor 2 (A)")
    a.plot(t, tr["pack_current_a"], ":", label="pack (A)")
    a.set(xlabel="t (s)", ylabel="A", title="currents and pack voltage")
    a.grid(alpha=0.3)
    b = a.twinx()
    b.plot(t, tr["pack_voltage_v"], "k-", lw=0.8, label="pack (V)")
    b.set_ylabel("V")
    h1, l1 = a.get_legend_handles_labels()
    h2, l2 = b.get_legend_handles_labels()
    a.legend(h1 + h2, l1 + l2, loc="best", fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def finite_json(value: object) -> object:
    """Replace non-finite floats so the JSON summary stays valid JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: finite_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_json(v) for v in value]
    return value


def emit(
    report: dict,
    as_json: bool,
    lines: Iterable[str] | None = None,
    drop: Iterable[str] = ("lines",),
) -> None:
    """Print a command's report: as indented JSON (non-finite numbers as null, without the
    keys in ``drop``) when ``as_json``, else its text ``lines`` (default ``report["lines"]``)."""
    if as_json:
        gone = set(drop)
        print(json.dumps(finite_json({k: v for k, v in report.items() if k not in gone}), indent=2))
    else:
        print("\n".join(report["lines"] if lines is None else lines))
