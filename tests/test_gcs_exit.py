"""Leaving the ground station stops the rover first: Ctrl-C (a real SIGINT to this process)
while the rover drives brings it to a controlled stop and disarms it before ``spherebench gcs``
exits, over the live twin, bridge and real Zenoh sessions on loopback; ``--leave-armed`` does
not. The keyboard's quit takes a confirming second q."""

from __future__ import annotations

import contextlib
import io
import json
import signal
import threading

import pytest

from groundstation.input.keyboard import QUIT_CONFIRM_S, KeyboardState
from sim.scenario import load_scenario
from spherebench.cli import main
from spherebench.commands.demo import loopback_twin_and_bridge

ROVER = "gcsexit"
# arms at 2 s and drives at 0.6 m/s with the dead-man held for the rest of the script: only
# the ground station's own exit stop can disarm it
SCRIPT = """
duration = 60.0
reference = [[0.0, 0.0, 0.0], [2.5, 0.6, 0.0]]
enable = [[2.2, 60.0]]
arm = [2.0]
# (the script's clock starts with the ground station's first pass, after its start-up)
"""


def _fly_and_interrupt(tmp_path, extra: list[str]) -> tuple[int, dict, str]:
    script = tmp_path / "mission.toml"
    script.write_text(SCRIPT)
    with loopback_twin_and_bridge(ROVER, load_scenario("demo")) as (_, _, bridge_ep):
        args = [
            "gcs", "--rover", ROVER, "--connect", bridge_ep, "--script", str(script),
            "--viewer", "none", "--no-log", "--json", *extra,
        ]  # fmt: skip
        # Ctrl-C 10 s in: a few seconds of start-up, then the rover armed and driving
        timer = threading.Timer(10.0, signal.raise_signal, (signal.SIGINT,))
        out, err = io.StringIO(), io.StringIO()
        timer.start()
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                code = main(args)
        finally:
            timer.cancel()
    return code, json.loads(out.getvalue()), err.getvalue()


@pytest.mark.live
@pytest.mark.slow
def test_ctrl_c_brings_a_driving_rover_to_a_stop_and_disarms_it_before_exiting(tmp_path):
    code, summary, err = _fly_and_interrupt(tmp_path, [])
    assert code == 0
    link = summary["link"]
    assert link["commands_sent"] >= 2  # the script's arm, then the exit's disarm
    assert link["rover_armed"] is False and link["rover_mode"] == "disarmed"
    assert "gcs: rover stopped and disarmed" in err


@pytest.mark.live
@pytest.mark.slow
def test_leave_armed_leaves_it_to_the_rovers_failsafe(tmp_path):
    code, summary, err = _fly_and_interrupt(tmp_path, ["--leave-armed"])
    assert code == 0
    assert summary["link"]["rover_armed"] is True
    assert "--leave-armed" in err


def test_quit_needs_a_second_q_within_the_confirmation_time():
    k = KeyboardState()
    assert not k.apply(["quit"], now_s=10.0).quit  # one stray q does nothing
    assert k.apply(["quit"], now_s=10.0 + 0.5 * QUIT_CONFIRM_S).quit
    assert not k.apply(["quit"], now_s=20.0).quit
    assert not k.apply(["quit"], now_s=20.0 + 1.5 * QUIT_CONFIRM_S).quit  # too late: a new ask
    assert k.apply(["quit"], now_s=20.0 + 1.6 * QUIT_CONFIRM_S).quit


def test_quit_does_not_touch_the_references():
    k = KeyboardState(speed_mps=0.5, lateral_deg=4.0, enable=True)
    out = k.apply(["quit", "quit"], now_s=1.0)
    assert out.quit and out.enable and out.speed_mps == 0.5  # the exit stop does the stopping
