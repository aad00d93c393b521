"""``spherebench targets``: run every closed-loop target scenario (the firmware core in the
loop, sensor noise on), print twin against thesis against target, and plot the step and circle
responses for docs/firmware.md.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from hardware.rover import SHELL_RADIUS_M
from sim.runner import RunResult, run_scenario
from sim.scenario import ScenarioError, load_scenario, with_timing_scale
from spherebench.output import finite_json


@dataclass(frozen=True)
class Check:
    """One number of a target row: how to read it from the metrics, the thesis's value and the
    bound it must meet (``upper`` = the value must be <= bound)."""

    name: str
    read: Callable[[dict], float | None]
    thesis: str
    bound: float
    upper: bool = True

    def passes(self, value: float | None) -> bool:
        """True when ``value`` exists and meets the bound."""
        if value is None or not math.isfinite(value):
            return False
        return value <= self.bound if self.upper else value >= self.bound


def _m(key: str) -> Callable[[dict], float | None]:
    return lambda m: m.get(key)


def _lat(key: str) -> Callable[[dict], float | None]:
    return lambda m: m.get("lateral_step", {}).get(key)


def _slope_error(m: dict) -> float | None:
    a = 0.0913  # COM offset, m (MuJoCo's subtree COM of the table 4.1 masses; tests recompute it)
    want = math.degrees(math.asin(SHELL_RADIUS_M * math.sin(math.radians(8.0)) / a))
    f = m.get("final_forward_deg")
    return None if f is None else abs(f - want)


ROWS: tuple[tuple[str, str, tuple[Check, ...]], ...] = (
    ("speed step 0 -> 1 m/s", "speed_step_1mps", (
        Check("rise s", _m("rise_time_s"), "5.09", 2.0),
        Check("settle s", _m("settling_time_s"), "9", 4.0),
        Check("overshoot %", _m("overshoot_pct"), "3.25", 3.0),
        Check("swing deg p-p", _m("pendulum_swing_deg"), "-", 2.0),
    )),
    ("speed step 0 -> 2.5 m/s", "speed_step_2p5mps", (
        Check("rise s", _m("rise_time_s"), "6.84", 3.0),
        Check("settle s", _m("settling_time_s"), "10.02", 6.0),
        Check("overshoot %", _m("overshoot_pct"), "4.35", 4.0),
    )),
    ("speed step 0 -> -2.5 m/s", "speed_step_minus_2p5mps", (
        Check("rise s", _m("rise_time_s"), "failed", 3.0),
        Check("settle s", _m("settling_time_s"), "failed", 6.0),
        Check("overshoot %", _m("overshoot_pct"), "failed", 4.0),
    )),
    ("lateral step 10 deg at standstill", "lateral_step_10deg", (
        Check("settle s", _lat("settling_time_s"), "9", 3.0),
        Check("overshoot %", _lat("overshoot_pct"), "-", 5.0),
        Check("roll rate rms deg/s", _lat("roll_rate_rms_deg_s"), "-", 0.5),
    )),
    ("circle -1 m/s, -10 deg", "circle_minus_1mps_minus_10deg", (
        Check("radius std m", _m("turn_radius_std_m"), "0.5", 0.2),
    )),
    ("tightest steady turn", "tightest_turn", (
        Check("radius m", _m("turn_radius_m"), "0.68", 0.68),
    )),
    ("hold 0 m/s on 8 deg", "slope_hold_8deg_closed_loop", (
        Check("still after s", _m("time_to_still_s"), "95", 10.0),
        Check("|pendulum - asin(R sin a / a)| deg", _slope_error, "-", 1.5),
    )),
)  # fmt: skip


def run_targets(
    seed: int = 1,
    progress: Callable[[str], None] | None = None,
    timing_scale: float | None = None,
) -> dict:
    """Run every row's scenario with ``seed`` (and ``[firmware] timing_scale``, when given:
    1 = the Mega's delays, 2 = doubled); returns rows with values and pass flags, and the runs
    themselves (for plotting) under ``"_runs"``."""
    rows, runs = [], {}
    for label, name, checks in ROWS:
        sc = replace(load_scenario(name), seed=seed)
        if timing_scale is not None:
            sc = with_timing_scale(sc, timing_scale)
        result = run_scenario(sc)
        runs[name] = result
        if progress:
            progress(name)
        m = result.summary["metrics"]
        values = [
            {
                "check": c.name,
                "thesis": c.thesis,
                "target": ("<= " if c.upper else ">= ") + f"{c.bound:g}",
                "twin": c.read(m),
                "pass": c.passes(c.read(m)),
            }
            for c in checks
        ]
        rows.append({"test": label, "scenario": name, "checks": values})
    extra = {"radius_m": runs["circle_minus_1mps_minus_10deg"].summary["metrics"]["turn_radius_m"]}
    scale = timing_scale if timing_scale is not None else None
    return {"seed": seed, "timing_scale": scale, "rows": rows, "circle": extra, "_runs": runs}


def format_table(report: dict) -> list[str]:
    """Human-readable lines of a ``run_targets`` report."""
    lines = [f"closed-loop targets, seed {report['seed']} (twin vs thesis vs target)"]
    for row in report["rows"]:
        lines.append(f"  {row['test']}  [{row['scenario']}]")
        for c in row["checks"]:
            v = "n/a" if c["twin"] is None else f"{c['twin']:.3g}"
            mark = "pass" if c["pass"] else "FAIL"
            lines.append(
                f"    {c['check']:36s} twin {v:>8s}   thesis {c['thesis']:>7s}   "
                f"target {c['target']:>7s}   {mark}"
            )
    lines.append(f"  circle radius {report['circle']['radius_m']:.2f} m (thesis about 9 m)")
    return lines


def plot_targets(runs: dict[str, RunResult], out_dir: Path) -> list[Path]:
    """Step-response and circle PNGs, twin against the thesis's numbers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), constrained_layout=True)
    specs = (
        ("speed_step_1mps", 1.0, (5.09, 9.0, 3.25)),
        ("speed_step_2p5mps", 2.5, (6.84, 10.02, 4.35)),
        ("speed_step_minus_2p5mps", -2.5, None),
    )
    for ax, (name, target, thesis) in zip(axes, specs, strict=True):
        r = runs[name]
        tr, m = r.trace, r.summary["metrics"]
        t = tr["t"] - 2.0
        ax.plot(t, tr["speed"], label="twin (truth)")
        ax.plot(t, tr["fw_speed_ref_mps"], "k:", lw=1, label="prefiltered reference")
        ax.axhspan(target * 0.98, target * 1.02, color="g", alpha=0.15, label="2 % band")
        ax.axvline(m["settling_time_s"], color="C0", ls="--", lw=0.8, label="twin settled")
        if thesis:
            ax.axvline(thesis[1], color="C3", ls="--", lw=0.8, label="thesis settled")
            note = f"thesis: rise {thesis[0]} s, settle {thesis[1]} s, overshoot {thesis[2]} %"
        else:
            note = "thesis: failed"
        ax.set(xlim=(-0.5, 11), xlabel="t after the step (s)", ylabel="speed (m/s)")
        ax.set_title(
            f"0 -> {target:g} m/s\ntwin: rise {m['rise_time_s']:.2f} s, settle "
            f"{m['settling_time_s']:.2f} s, overshoot {m['overshoot_pct']:.1f} %",
            fontsize=9,
        )
        ax.text(0.98, 0.04, note, transform=ax.transAxes, ha="right", fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(loc="center right", fontsize=7)
    fig.suptitle("speed steps, firmware core in the loop (sensor noise on)")
    paths.append(out_dir / "speed_steps.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    r = runs["circle_minus_1mps_minus_10deg"]
    tr, m = r.trace, r.summary["metrics"]
    fig, ax = plt.subplots(figsize=(6, 5.5), constrained_layout=True)
    last = tr["t"] >= tr["t"][-1] - 60.0
    ax.plot(tr["x"], tr["y"], lw=0.8, color="0.6", label="whole run")
    ax.plot(tr["x"][last], tr["y"][last], lw=1.5, label="last 60 s")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set(
        xlabel="x (m)", ylabel="y (m)",
        title=f"-1 m/s, -10 deg: radius {m['turn_radius_m']:.2f} m, std "
        f"{m['turn_radius_std_m'] * 1000:.1f} mm\n(thesis: about 9 m, 0.5 m error)",
    )  # fmt: skip
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    paths.append(out_dir / "circle.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths


def cmd_targets(args: argparse.Namespace) -> int:
    """``spherebench targets``: every closed-loop target scenario, twin vs thesis vs target;
    exit 1 when a target is missed."""
    from tqdm import tqdm

    if args.seed < 0:
        raise ScenarioError(f"--seed must be >= 0, got {args.seed}")
    with tqdm(total=len(ROWS), desc="targets", disable=args.json, leave=False) as bar:

        def step(name: str) -> None:
            bar.set_postfix_str(name)
            bar.update(1)

        report = run_targets(seed=args.seed, progress=step, timing_scale=args.timing_scale)
    runs = report.pop("_runs")
    ok = all(c["pass"] for row in report["rows"] for c in row["checks"])
    report["all_pass"] = ok
    if args.plot:
        report["plots"] = [str(p) for p in plot_targets(runs, Path(args.plot))]
    if args.json:
        print(json.dumps(finite_json(report), indent=2))
    else:
        print("\n".join(format_table(report)))
        for p in report.get("plots", []):
            print(f"  wrote {p}")
    return 0 if ok else 1


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``targets`` to the top-level subparsers."""
    t = sub.add_parser("targets", help="closed-loop targets: twin vs thesis vs target")
    t.add_argument("--seed", type=int, default=1, help="sensor-noise seed (default 1)")
    t.add_argument("--json", action="store_true", help="print the report as JSON")
    t.add_argument(
        "--timing-scale",
        type=float,
        default=None,
        metavar="K",
        help="[firmware] timing_scale for every scenario: 1 the Mega's delays (the scenarios' "
        "default), 2 doubled, 0 the ideal loop",
    )
    t.add_argument("--plot", metavar="DIR", help="write speed_steps.png and circle.png here")
    t.set_defaults(func=cmd_targets)
