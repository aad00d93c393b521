"""Scripted operator input: timed references, dead-man windows and presses from TOML."""

from __future__ import annotations

import pytest

from groundstation.input import open_input
from groundstation.input.script import SCRIPTS_DIR, ScriptError, ScriptInput, parse_script

SCRIPT = """
duration = 10.0
reference = [[0.0, 0.0, 0.0], [2.0, 1.0, 0.0], [5.0, 0.5, -12.0]]
enable = [[1.0, 4.0], [4.5, 9.0]]
arm = [0.5]
disarm = [9.5]
estop = [3.0, 3.02]
"""


def _script(tmp_path, text: str = SCRIPT) -> ScriptInput:
    p = tmp_path / "s.toml"
    p.write_text(text)
    return ScriptInput(p)


def test_references_hold_until_the_next_row_from_the_first_poll(tmp_path):
    src = _script(tmp_path)
    t0 = 100.0  # the script starts at the first poll, whatever the clock reads
    got = {t: src.poll(t0 + t) for t in (0.0, 1.99, 2.0, 4.99, 5.0, 9.0)}
    assert (got[0.0].speed_mps, got[0.0].lateral_deg) == (0.0, 0.0)
    assert got[1.99].speed_mps == 0.0 and got[2.0].speed_mps == 1.0
    assert got[4.99].speed_mps == 1.0
    assert (got[5.0].speed_mps, got[5.0].lateral_deg) == (0.5, -12.0)
    assert got[0.0].source == "script"


def test_the_dead_man_follows_the_windows(tmp_path):
    src = _script(tmp_path)
    want = {0.9: False, 1.0: True, 3.99: True, 4.0: False, 4.5: True, 8.99: True, 9.0: False}
    src.poll(0.0)  # starts the script's clock
    got = {t: src.poll(t).enable for t in want}
    assert got == want


def test_every_press_is_one_edge_at_the_first_poll_at_or_after_it(tmp_path):
    src = _script(tmp_path)
    times = [round(0.04 * k, 2) for k in range(int(10.5 / 0.04))]
    samples = [(t, src.poll(t)) for t in times]
    arms = [t for t, s in samples if s.arm]
    estops = [t for t, s in samples if s.estop]
    disarms = [t for t, s in samples if s.disarm]
    assert arms == [0.52]
    assert estops == [3.0, 3.04]  # 3.02 falls in (3.0, 3.04]
    assert disarms == [9.52]
    assert not src.finished(9.99) and src.finished(10.0)


def test_without_a_duration_it_ends_a_second_after_the_last_entry(tmp_path):
    s = parse_script({"reference": [[0.0, 1.0, 0.0]], "disarm": [7.0]}, "x")
    assert s.duration == 8.0


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("reference = [[0.0, 1.0]]", "reference[0] must be a list of 3 numbers"),
        ("reference = [[0.0, 3.0, 0.0]]", "reference[0] speed_mps must be within +-2.5 m/s"),
        ("reference = [[0.0, 0.0, 95.0]]", "reference[0] lateral_deg must be within +-90"),
        ("reference = [[1.0, 0.0, 0.0], [1.0, 1.0, 0.0]]", "reference[1] time 1 s is not after"),
        ("reference = [[-1.0, 0.0, 0.0]]", "reference[0] time is a time and must be >= 0"),
        ('reference = [[0.0, "fast", 0.0]]', "reference[0] speed_mps must be a finite number"),
        ("enable = [[3.0, 2.0]]", "enable[0] t_to 2 s must be after t_from 3 s"),
        ("arm = 1.0", "arm must be a list of press times"),
        ("estop = [1.0, -2.0]", "estop[1] is a time and must be >= 0"),
        ("duration = 0", "duration must be > 0 s"),
        ("speed = 1", "speed is not a script key"),
        ("reference = [[0.0, nan, 0.0]]", "reference[0] speed_mps must be a finite number"),
    ],
)
def test_bad_entries_are_one_line_naming_the_entry(tmp_path, text, fragment):
    p = tmp_path / "bad.toml"
    p.write_text(text + "\n")
    with pytest.raises(ScriptError) as err:
        ScriptInput(p)
    msg = str(err.value)
    assert msg.startswith(f"script {p}: ") and fragment in msg and "\n" not in msg


def test_a_missing_file_names_the_examples(tmp_path):
    with pytest.raises(ScriptError) as err:
        ScriptInput(tmp_path / "nope.toml")
    assert "cannot read it" in str(err.value) and str(SCRIPTS_DIR) in str(err.value)


def test_the_shipped_example_scripts_load_and_open_through_open_input():
    examples = sorted(SCRIPTS_DIR.glob("*.toml"))
    assert examples
    for path in examples:
        opened = open_input("script", script=path)
        assert opened.notice is None
        assert opened.source.describe().startswith(f"script {path}")
        opened.source.close()
