"""Tests for the battery truth model: every expectation is computed in closed form here."""

import math
from itertools import pairwise

import pytest

from sim.battery import BatteryPack, PackParams

P = PackParams()
TAU = P.r1_ohm * P.c1_f  # pack time constant (s)


def table_ocv(params: PackParams, soc: float) -> float:
    """Pack OCV (V) by linear interpolation of the table, written independently of the model."""
    soc = min(max(soc, 0.0), 1.0)
    pts = list(zip(params.ocv_soc, params.ocv_cell_v, strict=True))
    for (s0, v0), (s1, v1) in pairwise(pts):
        if s0 <= soc <= s1:
            return params.cells_series * (v0 + (v1 - v0) * (soc - s0) / (s1 - s0))
    raise AssertionError("table does not cover soc")


def run(pack: BatteryPack, current_a: float, dt: float, n: int) -> float:
    v = pack.voltage
    for _ in range(n):
        v = pack.step(current_a, dt)
    return v


def test_pack_parameters_scale_by_series_and_parallel_counts() -> None:
    assert P.capacity_ah == pytest.approx(5.0 * 2)
    assert P.r0_ohm == pytest.approx(0.020 * 8 / 2)
    assert P.r1_ohm == pytest.approx(0.015 * 8 / 2)
    assert P.c1_f == pytest.approx(2000.0 * 2 / 8)
    assert pytest.approx(0.015 * 2000.0) == TAU


def test_full_pack_reads_eight_times_full_cell_voltage_open_circuit() -> None:
    pack = BatteryPack()
    assert pack.ocv() == pytest.approx(8 * 4.19, rel=1e-12)
    assert pack.voltage == pack.ocv()


def test_nominal_28v8_lies_between_10_and_30_percent_soc() -> None:
    target = 8 * 3.6
    pts = list(zip(P.ocv_soc, (P.cells_series * v for v in P.ocv_cell_v), strict=True))
    soc = next(
        s0 + (s1 - s0) * (target - v0) / (v1 - v0)
        for (s0, v0), (s1, v1) in pairwise(pts)
        if v0 <= target <= v1
    )
    assert 0.1 < soc < 0.3
    assert BatteryPack().ocv_at(soc) == pytest.approx(28.8, rel=1e-12)


def test_ocv_at_interpolates_linearly_and_holds_table_ends() -> None:
    pack = BatteryPack()
    for soc in (0.0, 0.025, 0.15, 0.333, 0.5, 0.95, 1.0):
        assert pack.ocv_at(soc) == pytest.approx(table_ocv(P, soc), rel=1e-12)
    assert pack.ocv_at(-0.5) == 8 * P.ocv_cell_v[0]
    assert pack.ocv_at(1.5) == 8 * P.ocv_cell_v[-1]


def test_constant_10a_for_360s_lowers_soc_by_exactly_one_tenth() -> None:
    pack = BatteryPack(soc=1.0)
    run(pack, 10.0, 0.002, 180_000)
    expected_drop = 10.0 * 360.0 / 3600.0 / P.capacity_ah
    assert 1.0 - pack.soc == pytest.approx(expected_drop, abs=1e-9)
    assert pack.charge_used_ah == pytest.approx(10.0 * 360.0 / 3600.0, abs=1e-9)


def test_first_step_sag_is_i_r0_plus_closed_form_rc_term() -> None:
    soc0, current, dt = 0.8, 25.0, 0.002
    pack = BatteryPack(soc=soc0)
    assert pack.terminal_voltage(current) == pytest.approx(
        table_ocv(P, soc0) - current * P.r0_ohm, rel=1e-12
    )
    v = pack.step(current, dt)
    soc1 = soc0 - current * dt / (3600.0 * P.capacity_ah)
    rc_term = current * P.r1_ohm * (1.0 - math.exp(-dt / TAU))
    assert pack.v_rc == pytest.approx(rc_term, rel=1e-12)
    assert v == pytest.approx(table_ocv(P, soc1) - current * P.r0_ohm - rc_term, rel=1e-12)
    assert pack.voltage == v
    assert pack.terminal_voltage(current) == pytest.approx(v, rel=1e-12)


def test_rc_voltage_rises_to_one_minus_inv_e_of_i_r1_after_one_time_constant() -> None:
    current, dt = 20.0, 0.002
    pack = BatteryPack(soc=0.9)
    run(pack, current, dt, round(TAU / dt))
    assert pack.v_rc / (current * P.r1_ohm) == pytest.approx(1.0 - math.exp(-1.0), rel=1e-6)
    run(pack, current, dt, round(9 * TAU / dt))  # t = 10 tau: settled
    assert pack.v_rc == pytest.approx(current * P.r1_ohm, rel=1e-4)


def test_terminal_voltage_relaxes_exponentially_to_ocv_after_load_stops() -> None:
    pack = BatteryPack(soc=0.7)
    run(pack, 30.0, 0.01, 6000)  # 60 s load
    v_rc0, soc_rest = pack.v_rc, pack.soc
    ocv_rest = table_ocv(P, soc_rest)
    previous = pack.step(0.0, 0.0)
    assert ocv_rest - previous == pytest.approx(v_rc0, rel=1e-9)
    for k in range(1, 11):
        v = run(pack, 0.0, 0.01, 1000)  # 10 s rest per sample
        assert ocv_rest - v == pytest.approx(v_rc0 * math.exp(-10.0 * k / TAU), rel=1e-9)
        assert previous < v < ocv_rest
        previous = v
    assert pack.soc == soc_rest


def test_regeneration_raises_soc_and_lifts_terminal_voltage_above_ocv() -> None:
    soc0, current, dt, n = 0.5, -15.0, 0.01, 1000
    pack = BatteryPack(soc=soc0)
    v = run(pack, current, dt, n)
    t = dt * n
    assert pack.soc - soc0 == pytest.approx(15.0 * t / 3600.0 / P.capacity_ah, abs=1e-9)
    assert pack.charge_used_ah == pytest.approx(-15.0 * t / 3600.0, abs=1e-9)
    assert pack.v_rc == pytest.approx(current * P.r1_ohm * (1 - math.exp(-t / TAU)), rel=1e-9)
    assert v > pack.ocv()
    assert v - pack.ocv() == pytest.approx(15.0 * P.r0_ohm - pack.v_rc, rel=1e-12)


def test_step_size_does_not_change_soc_or_rc_state_under_constant_current() -> None:
    current = 12.0
    fine, coarse, single, mixed = (BatteryPack(soc=0.6) for _ in range(4))
    run(fine, current, 0.002, 3000)
    run(coarse, current, 1.0, 6)
    single.step(current, 6.0)
    for dt, n in ((0.5, 2), (0.002, 500), (1.0, 2), (0.25, 8)):  # exercises the dt cache
        run(mixed, current, dt, n)
    for pack in (coarse, single, mixed):
        assert pack.soc == pytest.approx(fine.soc, abs=1e-9)
        assert pack.v_rc == pytest.approx(fine.v_rc, abs=1e-9)
        assert pack.voltage == pytest.approx(fine.voltage, abs=1e-9)
    assert fine.v_rc == pytest.approx(current * P.r1_ohm * (1 - math.exp(-6.0 / TAU)), rel=1e-9)


def test_soc_clamps_at_zero_and_ocv_holds_table_bottom() -> None:
    pack = BatteryPack(soc=0.01)
    run(pack, 50.0, 1.0, 100)  # asks for far more than the 0.1 Ah left
    assert pack.soc == 0.0
    assert pack.ocv() == 8 * P.ocv_cell_v[0]
    assert pack.charge_used_ah == pytest.approx(50.0 * 100 / 3600.0, abs=1e-9)


def test_soc_clamps_at_one_when_overcharged() -> None:
    pack = BatteryPack(soc=0.99)
    run(pack, -50.0, 1.0, 100)
    assert pack.soc == 1.0
    assert pack.ocv() == 8 * P.ocv_cell_v[-1]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"cell_capacity_ah": 0.0}, "cell_capacity_ah"),
        ({"cell_r0_ohm": -0.001}, "cell_r0_ohm"),
        ({"cell_r1_ohm": -0.001}, "cell_r1_ohm"),
        ({"cell_c1_f": 0.0}, "cell_c1_f"),
        ({"cells_series": 0}, "cells_series"),
        ({"strings_parallel": 0}, "strings_parallel"),
        ({"ocv_cell_v": (3.2, 3.7, 3.6, 4.2), "ocv_soc": (0.0, 0.3, 0.6, 1.0)}, "ocv_cell_v"),
        ({"ocv_soc": (0.0, 0.6, 0.3, 1.0), "ocv_cell_v": (3.2, 3.6, 3.7, 4.2)}, "ocv_soc"),
        ({"ocv_soc": (0.0, 0.5, 1.0), "ocv_cell_v": (3.2, 4.2)}, "ocv_soc"),
    ],
)
def test_bad_parameters_raise_value_error_naming_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field) as info:
        PackParams(**kwargs)
    assert "\n" not in str(info.value)


def test_bad_initial_soc_and_negative_dt_raise_value_error() -> None:
    with pytest.raises(ValueError, match="soc"):
        BatteryPack(soc=1.2)
    with pytest.raises(ValueError, match="dt"):
        BatteryPack().step(1.0, -0.1)


def test_unit_variation_is_seeded_within_its_bounds_and_off_by_default() -> None:
    from dataclasses import replace

    from sim.battery import unit_variation

    assert P.ocv_offset_cell_v == 0.0  # the type itself: no variation
    units = [unit_variation(P, seed) for seed in range(200)]
    assert unit_variation(P, 7) == unit_variation(P, 7)  # deterministic in the seed
    offsets = [u.ocv_offset_cell_v for u in units]
    caps = [u.cell_capacity_ah / P.cell_capacity_ah - 1.0 for u in units]
    r0s = [u.cell_r0_ohm / P.cell_r0_ohm - 1.0 for u in units]
    for xs, bound in ((offsets, 0.020), (caps, 0.05), (r0s, 0.20)):
        assert max(abs(x) for x in xs) <= bound
        assert max(xs) > 0.8 * bound and min(xs) < -0.8 * bound  # the whole range is drawn
    u = units[3]
    assert replace(u, ocv_offset_cell_v=0.0, cell_capacity_ah=5.0, cell_r0_ohm=0.02) == P
    pack = BatteryPack(u, soc=0.5)
    assert pack.ocv() == pytest.approx(table_ocv(P, 0.5) + 8 * u.ocv_offset_cell_v, rel=1e-12)


def test_scenario_battery_table_turns_the_twins_unit_variation_off() -> None:
    from sim.scenario import parse_scenario
    from sim.twin import Twin

    base = {"duration": 1.0, "seed": 5}
    varied = Twin(parse_scenario(base)).battery.params
    exact = Twin(parse_scenario({**base, "battery": {"unit_variation": False}})).battery.params
    assert exact == P
    assert varied != P and varied.ocv_offset_cell_v != 0.0
