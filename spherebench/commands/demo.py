"""``spherebench demo``: the whole bench on loopback, headless.

Three Zenoh peer sessions in one process, on explicit 127.0.0.1 ports with multicast scouting
off, as three machines would be: the live twin (``demo_mission``: flat ground and an 8 deg
ramp, C firmware in the loop, NRF24 link model) paced at real time, the bridge routing to it,
and the ground station (``spherebench gcs`` itself) flying the scripted mission
``groundstation/scripts/demo_mission.toml``: straight, stop, a circle, up the ramp, hold on
the incline, back down, disarm. It writes into ``--out``:

    demo.tlog (+ .json)  the mission log, both directions (resim and replay read it)
    demo.rrd             the Rerun recording (rerun demo.rrd to look at it)
    demo.json            the ground station's summary
    demo.png             path, speed, lateral angle and pack from the log
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from bridge.core import Bridge
from bus.session import ZenohOptions, free_loopback_ports, open_session
from groundstation.input.script import SCRIPTS_DIR
from sim.scenario import Scenario, load_scenario
from spherebench.output import finite_json

ROVER = "demo"
SCENARIO = "demo_mission"
SCRIPT = SCRIPTS_DIR / "demo_mission.toml"


@contextmanager
def loopback_twin_and_bridge(
    rover: str, scenario: Scenario, rate: float = 1.0
) -> Iterator[tuple[Any, Bridge, str]]:
    """The live twin of ``scenario`` and a bridge routing to it, each on its own Zenoh peer
    session on a free 127.0.0.1 port (multicast scouting off), running while the block runs;
    yields (LiveTwin, Bridge, the bridge's endpoint for ground stations)."""
    from spherebench.commands.twin import LiveTwin

    p_twin, p_bridge = free_loopback_ports(2)
    twin_ep, bridge_ep = f"tcp/127.0.0.1:{p_twin}", f"tcp/127.0.0.1:{p_bridge}"
    ts = open_session(ZenohOptions(listen=(twin_ep,)))
    bs = open_session(ZenohOptions(listen=(bridge_ep,), connect=(twin_ep,)))
    twin = LiveTwin(ts, rover, scenario, rate=rate)
    bridge = Bridge(bs, rover, "twin")
    try:
        twin.start()
        bridge.start()
        yield twin, bridge, bridge_ep
    finally:
        bridge.stop()
        twin.stop()
        bs.close()
        ts.close()
    if twin.error is not None:
        raise RuntimeError(f"the twin failed: {twin.error}")


def run_demo(
    out: Path, viewer: str = "none", rate: float = 1.0, script: Path = SCRIPT
) -> dict[str, Any]:
    """Fly the demo mission (see the module docstring; ``script``: another mission script)
    with the twin at ``rate`` x real time; returns the ground station's summary with the files
    written."""
    from spherebench.commands.gcs import run_gcs
    from spherebench.commands.mission_plot import plot_mission

    out.mkdir(parents=True, exist_ok=True)
    scenario = load_scenario(SCENARIO)
    with loopback_twin_and_bridge(ROVER, scenario, rate) as (_, _, bridge_ep):
        print(
            f"demo: twin ({scenario.name}) and bridge ({bridge_ep}) on loopback, ground "
            f"station flying {script.name} ({viewer} viewer)",
            file=sys.stderr,
        )
        args = argparse.Namespace(
            rover=ROVER, script=str(script), keyboard=False, joystick=False, mapping=None,
            joystick_index=0, save=str(out / "demo.rrd"), viewer=viewer,
            log=str(out / "demo.tlog"), no_log=False, mavlink_out=None, duration=None,
            json=False, listen=None, connect=[bridge_ep], multicast_scouting=False,
            battery_calibration=None, leave_armed=False,
        )  # fmt: skip
        summary = run_gcs(args)
    plot_mission(out / "demo.tlog", out / "demo.png", "spherebench demo: the ground station's view")
    summary["files"] = {k: str(out / f"demo.{k}") for k in ("tlog", "rrd", "json", "png")}
    (out / "demo.json").write_text(json.dumps(finite_json(summary), indent=2) + "\n")
    return summary


def cmd_demo(args: argparse.Namespace) -> int:
    """``spherebench demo``: twin + bridge + ground station on loopback, a scripted mission,
    its log, Rerun recording, summary and plot."""
    from spherebench.commands.gcs import format_summary

    summary = run_demo(Path(args.out), viewer=args.viewer)
    print("\n".join(format_summary(summary)))
    print("  wrote " + ", ".join(summary["files"].values()))
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``demo`` to the top-level subparsers."""
    d = sub.add_parser("demo", help="twin + bridge + ground station on loopback (headless)")
    d.add_argument("--out", default="out", help="output folder (default: out)")
    d.add_argument(
        "--viewer", choices=("none", "auto", "spawn", "web"), default="none",
        help="Rerun viewer while it runs (default none: the .rrd is saved either way)",
    )  # fmt: skip
    d.set_defaults(func=cmd_demo)
