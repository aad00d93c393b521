"""``spherebench energy``: chapter 3's power budget, formula against thesis (estimator.energy)."""

from __future__ import annotations

import argparse

from estimator import energy as en
from spherebench.output import emit

# (key, label, unit, thesis reference) in report order
ROWS: tuple[tuple[str, str, str, str], ...] = (
    ("motor_speed_rpm", "motor speed at 10 rad/s", "rpm", "§3.3"),
    ("plain_current_a", "plain: motor current", "A", "table 3.2"),
    ("plain_voltage_v", "plain: motor voltage", "V", "table 3.2"),
    ("slope_theta_eq_deg", "slope: pendulum angle", "deg", "table 3.3"),
    ("slope_current_a", "slope: motor current", "A", "table 3.3"),
    ("slope_voltage_v", "slope: motor voltage", "V", "table 3.3"),
    ("step_torque_no_cmg_nm", "step: pendulum torque, no CMG", "N m", "table 3.4"),
    ("step_torque_cmg_nm", "step: pendulum torque, CMG", "N m", "table 3.4"),
    ("step_current_no_cmg_a", "step: motor current, no CMG", "A", "table 3.4"),
    ("step_current_cmg_a", "step: motor current, CMG", "A", "table 3.4"),
    ("tau_g_max_nm", "max gyroscopic torque", "N m", "eq. 3.9"),
    ("charge_spinning_mah", "manoeuvre: spinning motor", "mAh", "table 3.5"),
    ("charge_tilting_mah", "manoeuvre: tilting motor", "mAh", "table 3.5"),
    ("charge_pendulum_no_cmg_mah", "manoeuvre: pendulum, no CMG", "mAh", "table 3.5"),
    ("charge_pendulum_cmg_mah", "manoeuvre: pendulum, CMG", "mAh", "table 3.5"),
    ("cmg_maneuver_mah", "manoeuvre: total", "mAh", "table 3.5"),
    ("capacity_1h_ah", "capacity, 1 h, N = 5", "Ah", "table 3.6"),
    ("useful_pack_ah", "useful capacity per pack", "Ah", "§3.7"),
    ("endurance_mission_min", "endurance, mission mix, N = 5", "min", "§3.7"),
    ("steps_in_1h", "steps in 1 h of the mix", "", "§3.7"),
    ("endurance_nominal_min", "endurance, nominal conditions", "min", "§3.7"),
)


def energy_report() -> dict:
    """The JSON report: headline figures, every row (formula vs thesis) and the disagreements."""
    b = en.budget()
    dis = en.disagreements(b)
    return {
        "plain": {"current_a": b["plain_current_a"], "voltage_v": b["plain_voltage_v"]},
        "slope": {"current_a": b["slope_current_a"], "voltage_v": b["slope_voltage_v"]},
        "step": {
            "current_no_cmg_a": b["step_current_no_cmg_a"],
            "current_cmg_a": b["step_current_cmg_a"],
        },
        "cmg_maneuver_mah": b["cmg_maneuver_mah"],
        "capacity_1h_ah": b["capacity_1h_ah"],
        "endurance_mission_min": b["endurance_mission_min"],
        "steps_in_1h": int(b["steps_in_1h"]),
        "endurance_nominal_min": b["endurance_nominal_min"],
        "figures": [
            {
                "key": key,
                "label": label,
                "unit": unit,
                "ref": ref,
                "formula": b[key],
                "thesis": en.THESIS[key],
                "rel_diff": en.rel_diff(b[key], en.THESIS[key]),
            }
            for key, label, unit, ref in ROWS
        ],
        "disagreements": [
            {
                "key": d.key,
                "thesis": d.thesis,
                "formula": d.formula,
                "explained": d.explained,
                "explanation": d.explanation,
            }
            for d in dis
        ],
    }


def _num(x: float, unit: str = "-") -> str:
    return f"{x:.0f}" if abs(x) >= 1000 or not unit else f"{x:.2f}"


def format_energy(report: dict) -> list[str]:
    """Human lines: a markdown table of every figure, then the disagreements."""
    flagged = {d["key"] for d in report["disagreements"]}
    lines = [
        "| figure | ref | formula | thesis | diff |",
        "|---|---|---|---|---|",
    ]
    for f in report["figures"]:
        unit = f" {f['unit']}" if f["unit"] else ""
        mark = " *" if f["key"] in flagged else ""
        lines.append(
            f"| {f['label']} | {f['ref']} | {_num(f['formula'], f['unit'])}{unit} | "
            f"{_num(f['thesis'], f['unit'])}{unit} | {100 * f['rel_diff']:+.1f} %{mark} |"
        )
    lines += ["", "* disagreements (thesis vs formula; explained by):"]
    for d in report["disagreements"]:
        expl = "unexplained" if d["explained"] is None else f"gives {_num(d['explained'])}"
        lines.append(
            f"  {d['key']}: thesis {_num(d['thesis'])}, formula {_num(d['formula'])}; "
            f"{d['explanation']} ({expl})"
        )
    return lines


def cmd_energy(args: argparse.Namespace) -> int:
    """``spherebench energy``: chapter 3's power budget, formula against thesis."""
    report = energy_report()
    emit(report, args.json, format_energy(report), drop=())
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``energy`` to the top-level subparsers."""
    e = sub.add_parser("energy", help="chapter 3's power budget: formula vs thesis")
    e.add_argument("--json", action="store_true", help="print the budget as JSON")
    e.set_defaults(func=cmd_energy)
