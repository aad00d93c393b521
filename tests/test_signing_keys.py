"""Signing key files: ``spherebench keygen`` makes them 0600, the ground station's
``--signing-key`` refuses a missing, unprotected or malformed one in one line (exit 2) before
it opens anything, and a key made by keygen signs frames the firmware core obeys."""

from __future__ import annotations

import json
import os
import stat

import pytest

from protocol.codec import MavCodec, dialect
from protocol.signing import SigningKeyError, load_key_file, timestamp_at
from sim.firmware import FirmwareCore
from spherebench.cli import main


def _keygen(path, *extra: str) -> int:
    return main(["keygen", str(path), *extra])


def test_keygen_writes_a_fresh_0600_key_that_loads_back(tmp_path, capsys):
    a, b = tmp_path / "a.key", tmp_path / "b.key"
    assert _keygen(a, "--json") == 0
    assert json.loads(capsys.readouterr().out) == {"file": str(a), "mode": "0600", "bytes": 32}
    assert _keygen(b) == 0
    assert stat.S_IMODE(a.stat().st_mode) == 0o600
    ka, kb = load_key_file(a), load_key_file(b)
    assert len(ka) == 32 and ka != kb  # random, not a fixed key
    assert a.read_text() == ka.hex() + "\n"


def test_keygen_keeps_an_existing_file_unless_forced(tmp_path, capsys):
    path = tmp_path / "k.key"
    assert _keygen(path) == 0
    before = path.read_text()
    capsys.readouterr()
    assert _keygen(path) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "exists" in err[0] and "--force" in err[0]
    assert path.read_text() == before
    assert _keygen(path, "--force") == 0
    assert path.read_text() != before


@pytest.mark.parametrize(
    ("content", "mode", "needle"),
    [
        ("00" * 32 + "\n", 0o600, "keygen"),  # all zero: signing off, not a key
        ("abc\n", 0o600, "64 hex digits"),
        ("zz" * 32, 0o600, "64 hex digits"),
        ("11" * 32, 0o644, "chmod 600"),
        ("11" * 32, 0o640, "chmod 600"),
    ],
)
def test_a_bad_key_file_is_one_line_naming_the_fix(tmp_path, content, mode, needle):
    path = tmp_path / "bad.key"
    path.write_text(content)
    os.chmod(path, mode)
    with pytest.raises(SigningKeyError) as err:
        load_key_file(path)
    assert needle in str(err.value) and "\n" not in str(err.value)
    assert str(path) in str(err.value)


def test_a_missing_key_file_says_how_to_make_one(tmp_path):
    with pytest.raises(SigningKeyError, match="spherebench keygen"):
        load_key_file(tmp_path / "nowhere.key")


def test_gcs_refuses_an_unprotected_key_before_opening_anything(tmp_path, capsys):
    path = tmp_path / "open.key"
    path.write_text("22" * 32 + "\n")
    os.chmod(path, 0o644)
    script = tmp_path / "never-read.toml"  # not created: the key is refused first
    rc = main(["gcs", "--rover", "r1", "--script", str(script), "--signing-key", str(path)])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "chmod 600" in err[0]


def test_a_keygen_key_signs_commands_the_firmware_core_obeys(tmp_path):
    path = tmp_path / "bench.key"
    assert _keygen(path) == 0
    key = load_key_file(path)
    core = FirmwareCore()
    core.enable_signing(key, link_id=1)
    gcs = MavCodec(255, 190)
    gcs.enable_signing(key, timestamp=timestamp_at(1.8e9))
    stranger = MavCodec(255, 190)
    stranger.enable_signing(bytes(range(32, 64)), timestamp=timestamp_at(1.8e9))
    mc = dialect.MAVLink_manual_control_message(1, 400, 0, 0, 0, dialect.SB_MANUAL_BUTTON_ENABLE)
    core.link_rx(gcs.encode(mc) + stranger.encode(mc), 0)
    c = core.link_counters()
    assert (c["frames_ok"], c["sign_bad"], c["sign_unsigned"], c["sign_replay"]) == (2, 1, 0, 0)


def test_a_scenario_carries_the_key_files_path_never_the_key(tmp_path):
    from sim.scenario import ScenarioError, parse_scenario
    from sim.scenario_record import scenario_record

    path = tmp_path / "twin.key"
    assert _keygen(path) == 0
    raw = {
        "duration": 1.0,
        "drive": {"mode": "closed-loop", "reference": [[0.0, 0.0, 0.0]]},
        "firmware": {"signing_key_file": str(path)},
    }
    sc = parse_scenario(raw)
    assert sc.firmware.signing_key_file == str(path)
    assert load_key_file(sc.firmware.signing_key_file) == load_key_file(path)
    published = json.dumps(scenario_record(sc))  # what the twin tells the ground station
    assert str(path) in published and load_key_file(path).hex() not in published
    assert parse_scenario({**raw, "firmware": {}}).firmware.signing_key_file == ""
    with pytest.raises(ScenarioError, match="signing_key_file"):
        parse_scenario({**raw, "firmware": {"signing_key_file": 7}})
