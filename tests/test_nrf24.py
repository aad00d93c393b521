"""The NRF24L01+ link model against the datasheet's closed forms and the statistics of its loss
processes; tolerances are the binomial (or Markov-chain) standard errors, never a past run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocol.nrf24 import (
    AIR_RATES_BPS,
    FIFO_DEPTH,
    MAX_PAYLOAD,
    Channel,
    GilbertElliott,
    IndependentLoss,
    LinkConfig,
    Nrf24Link,
    packet_air_time_s,
)

SETTLE = 130e-6  # datasheet: TX/RX settling, s
Z = 4.5  # standard errors allowed in the statistical tests


def t_oa(payload: int, rate: int, address: int = 5, crc: int = 2) -> float:
    """Datasheet: (8 (1 preamble + address + payload + CRC) + 9 control bits) / air rate."""
    return (8 * (1 + address + payload + crc) + 9) / rate


# --- air time and timing ---------------------------------------------------------------------


@pytest.mark.parametrize("rate", AIR_RATES_BPS)
def test_air_time_is_the_datasheet_formula(rate):
    for address in (3, 4, 5):
        for crc in (1, 2):
            for n in range(MAX_PAYLOAD + 1):
                assert packet_air_time_s(n, rate, address, crc) == pytest.approx(
                    t_oa(n, rate, address, crc), rel=1e-12
                )


def test_air_time_matches_the_reference_figures():
    # docs/reference.md: a 32 B payload is about 0.33 ms at 1 Mbps and 1.3 ms at 250 kbps
    assert packet_air_time_s(32, 1_000_000) == pytest.approx(0.33e-3, abs=0.005e-3)
    assert packet_air_time_s(32, 250_000) == pytest.approx(1.3e-3, abs=0.02e-3)


@pytest.mark.parametrize("rate", AIR_RATES_BPS)
def test_bytes_arrive_after_settling_and_air_time(rate):
    link = Nrf24Link(LinkConfig(air_rate_bps=rate))
    data = bytes(range(10))
    link.rover.write(data, 0.0)
    t_rx = SETTLE + t_oa(len(data), rate)
    assert link.ground.read(t_rx * (1 - 1e-9)) == b""
    arrivals = link.ground.receive(t_rx)
    assert [(a.offset, a.data) for a in arrivals] == [(0, data)]
    assert arrivals[0].time == pytest.approx(t_rx, rel=1e-12)


def test_the_ground_rides_on_the_rovers_acks():
    cfg = LinkConfig(air_rate_bps=1_000_000)
    link = Nrf24Link(cfg)
    link.ground.write(b"command", 0.0)
    assert link.rover.read(1.0) == b""  # the PRX never starts a transaction
    link.rover.write(b"x" * 20, 1.0)
    t_ack = 1.0 + SETTLE + t_oa(20, cfg.air_rate_bps) + SETTLE + t_oa(7, cfg.air_rate_bps)
    arrivals = link.rover.receive(t_ack + 1e-12)
    assert [a.data for a in arrivals] == [b"command"]
    assert arrivals[0].time == pytest.approx(t_ack, rel=1e-12)


def test_ack_payloads_are_capped_by_the_ard():
    # datasheet 7.4.2: 5 bytes at 1 Mbps with ARD 250 us; any length with 1500 us at 250 kbps
    # and with 500 us at 1 or 2 Mbps; 250 kbps needs ARD >= 500 us
    assert LinkConfig(air_rate_bps=1_000_000, ard_s=250e-6).max_ack_payload == 5
    assert LinkConfig(air_rate_bps=250_000, ard_s=1500e-6).max_ack_payload == 32
    assert LinkConfig(air_rate_bps=1_000_000, ard_s=500e-6).max_ack_payload == 32
    assert LinkConfig(air_rate_bps=2_000_000, ard_s=500e-6).max_ack_payload == 32
    with pytest.raises(ValueError, match="ard_s"):
        LinkConfig(air_rate_bps=250_000, ard_s=250e-6)
    link = Nrf24Link(LinkConfig(air_rate_bps=1_000_000, ard_s=250e-6))
    link.ground.write(bytes(range(20)), 0.0)
    t = 0.0
    for _ in range(10):
        t += 1e-3
        link.rover.write(b"poll", t)
    arrivals = link.rover.receive(t + 1e-3)
    assert max(len(a.data) for a in arrivals) == 5
    assert b"".join(a.data for a in arrivals) == bytes(range(20))


@pytest.mark.parametrize("rate", AIR_RATES_BPS)
def test_throughput_ceiling_without_loss(rate):
    cfg = LinkConfig(air_rate_bps=rate)
    cycle = SETTLE + t_oa(32, rate) + SETTLE + t_oa(0, rate)  # data, then an empty ack
    assert cfg.ceiling_bytes_per_s() == pytest.approx(32 / cycle, rel=1e-12)
    link, chunk, duration = Nrf24Link(cfg), bytes(32), 2.0
    for k in range(int(duration / 1e-4)):
        while link.rover.write(chunk, k * 1e-4):
            pass
    link.poll(duration)
    assert link.rover.stats.delivered == math.floor(duration / cycle)
    assert link.rover.stats.retried == link.rover.stats.lost == 0


# --- retransmission against independent loss ---------------------------------------------------


def _send_packets(link: Nrf24Link, n: int, seed: int) -> None:
    """Write ``n`` random full payloads (one packet each) as fast as the link takes them, then
    run until every one is acknowledged or given up."""
    rng, t, sent = np.random.default_rng(seed), 0.0, 0
    while sent < n:
        while sent < n and link.rover.write(rng.bytes(MAX_PAYLOAD), t):
            sent += 1
        t += 5e-3
    link.poll(t + 10.0)
    assert link.rover.queued_bytes == 0


@pytest.mark.parametrize(("p", "arc"), [(0.3, 2), (0.2, 0), (0.5, 3)])
def test_delivery_and_retries_follow_the_closed_forms(p, arc):
    n = 20_000
    cfg = LinkConfig(air_rate_bps=2_000_000, arc=arc, ard_s=500e-6)
    link = Nrf24Link(cfg, IndependentLoss(p), seed=7)
    _send_packets(link, n, seed=8)
    s = link.rover.stats
    assert s.packets == n
    f = 1 - (1 - p) ** 2  # an attempt fails if the data packet or its ack is lost

    def close(count: int, expected: float) -> None:
        assert abs(count / n - expected) <= Z * math.sqrt(expected * (1 - expected) / n)

    close(s.delivered, 1 - p ** (arc + 1))  # the data got through at least once
    close(s.lost, f ** (arc + 1))  # MAX_RT: no attempt acknowledged
    close(s.fixed, (1 - f) * sum(f**k for k in range(1, arc + 1)))  # acked after >= 1 retry
    # retransmissions per packet: min(attempts - 1, ARC), truncated geometric
    k = np.arange(arc + 1)
    pmf = np.where(k < arc, f**k * (1 - f), f**arc)
    mean, var = float((k * pmf).sum()), float((k**2 * pmf).sum() - (k * pmf).sum() ** 2)
    assert abs(s.retried / n - mean) <= Z * math.sqrt(var / n) + 1e-12
    # every packet the PRX took more than once was a retransmission after a lost ack
    assert s.duplicates <= s.retried


def test_a_lost_ack_gives_a_retransmission_the_receiver_drops():
    # p_gb = p_bg = 1: the channel alternates good / bad packet by packet, so whenever the data
    # packet gets through its ack is lost and every retransmission is a copy
    arc = 5
    link = Nrf24Link(LinkConfig(arc=arc), GilbertElliott(p_gb=1.0, p_bg=1.0), seed=3)
    link.rover.write(b"hello", 0.0)
    link.poll(1.0)
    s = link.rover.stats
    assert (s.lost, s.retried, s.delivered) == (1, arc, 1)
    first_lost = Channel(GilbertElliott(p_gb=1.0, p_bg=1.0), 3).lost()  # the same channel
    assert s.duplicates == (arc - 1 if first_lost else arc)
    assert link.ground.read(1.0) == b"hello"
    assert link.rover.radio_status().rssi == 0  # no attempt was acknowledged
    assert link.rover.radio_status().rxerrors == 1


@pytest.mark.parametrize("rate", AIR_RATES_BPS)
def test_max_rt_takes_arc_plus_one_attempts(rate):
    arc, ard = 3, 1000e-6
    link = Nrf24Link(LinkConfig(air_rate_bps=rate, arc=arc, ard_s=ard), IndependentLoss(1.0))
    link.rover.write(bytes(12), 0.0)
    link.poll(1.0)
    assert link.busy_s == pytest.approx((arc + 1) * (SETTLE + t_oa(12, rate) + ard), rel=1e-9)
    assert (link.rover.stats.lost, link.rover.stats.retried) == (1, arc)


# --- Gilbert-Elliott -------------------------------------------------------------------------


def _chain_losses(loss: GilbertElliott | IndependentLoss, n: int, seed: int) -> np.ndarray:
    ch = Channel(loss, seed)
    return np.fromiter((ch.lost() for _ in range(n)), dtype=bool, count=n)


@pytest.mark.parametrize(
    ("p_gb", "p_bg", "e_g", "e_b"), [(0.05, 0.25, 0.0, 1.0), (0.02, 0.1, 0.01, 0.8)]
)
def test_gilbert_elliott_stationary_loss(p_gb, p_bg, e_g, e_b):
    ge = GilbertElliott(p_gb, p_bg, e_g, e_b)
    pi_b = p_gb / (p_gb + p_bg)
    assert ge.stationary_loss == pytest.approx((1 - pi_b) * e_g + pi_b * e_b, rel=1e-12)
    n = 300_000
    lost = _chain_losses(ge, n, seed=11)
    # variance of the mean: the state's part, correlated with lag-k coefficient lam^k, plus
    # the independent Bernoulli part within each state
    lam = 1 - p_gb - p_bg
    corr = (e_b - e_g) ** 2 * pi_b * (1 - pi_b) * (1 + lam) / (1 - lam)
    bern = (1 - pi_b) * e_g * (1 - e_g) + pi_b * e_b * (1 - e_b)
    assert abs(lost.mean() - ge.stationary_loss) <= Z * math.sqrt((corr + bern) / n)


def test_gilbert_elliott_mean_burst_length():
    ge = GilbertElliott.bursts(loss_rate=0.3, mean_burst=4.0)
    assert ge.stationary_loss == pytest.approx(0.3, rel=1e-12)
    assert ge.mean_bad_run == pytest.approx(4.0, rel=1e-12)
    lost = _chain_losses(ge, 300_000, seed=12)
    edges = np.diff(np.concatenate(([0], lost.astype(np.int8), [0])))
    runs = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    r = ge.p_bg  # burst lengths are geometric: mean 1/r, variance (1 - r)/r^2
    assert abs(runs.mean() - 1 / r) <= Z * math.sqrt((1 - r) / r**2 / runs.size)


def test_independent_loss_rate():
    n, p = 200_000, 0.1
    lost = _chain_losses(IndependentLoss(p), n, seed=13)
    assert abs(lost.mean() - p) <= Z * math.sqrt(p * (1 - p) / n)


def test_same_seed_same_loss_pattern():
    ge = GilbertElliott.bursts(0.3, 4.0)
    a, b = _chain_losses(ge, 5000, seed=5), _chain_losses(ge, 5000, seed=5)
    assert (a == b).all()
    assert (a != _chain_losses(ge, 5000, seed=6)).any()

    def run(seed: int) -> tuple:
        link = Nrf24Link(LinkConfig(), ge, seed)
        _traffic(link, np.random.default_rng(0), 2.0)
        return link.rover.stats, link.ground.stats, link.ground.receive(link.now)

    assert run(5) == run(5)
    assert run(5) != run(6)


# --- the byte streams --------------------------------------------------------------------------


def _traffic(link: Nrf24Link, rng: np.random.Generator, duration: float) -> dict:
    """Random writes of 1-60 bytes at random times from both ends; the accepted streams."""
    sent = {"rover": bytearray(), "ground": bytearray()}
    t = 0.0
    while t < duration:
        t += float(rng.exponential(2e-3))
        end = link.rover if rng.random() < 0.8 else link.ground
        data = rng.bytes(int(rng.integers(1, 61)))
        if end.write(data, t):
            sent[end.name] += data
    link.poll(duration + 5.0)
    return sent


@pytest.mark.parametrize(
    "loss", [IndependentLoss(0.0), IndependentLoss(0.1), GilbertElliott.bursts(0.3, 4.0)]
)
def test_bytes_arrive_in_order_exactly_once(loss):
    link = Nrf24Link(LinkConfig(air_rate_bps=1_000_000, ard_s=500e-6), loss, seed=21)
    sent = _traffic(link, np.random.default_rng(22), 5.0)
    for sender, receiver in ((link.rover, link.ground), (link.ground, link.rover)):
        stream, got, pos = bytes(sent[sender.name]), bytearray(), 0
        for a in receiver.receive(link.now):
            assert a.offset >= pos  # in order, never twice: a gap only where a packet was lost
            assert a.data == stream[a.offset : a.offset + len(a.data)]
            pos = a.offset + len(a.data)
            got += a.data
        assert len(got) == sender.stats.bytes_delivered
        if sender.stats.lost == 0:
            assert bytes(got) == stream
    if isinstance(loss, IndependentLoss):
        # MAX_RT needs 16 failed attempts in a row: (1 - (1 - p)^2)^16 < 1e-11 for p <= 0.1
        assert link.rover.stats.lost == link.ground.stats.lost == 0


def test_polling_granularity_changes_nothing():
    ge = GilbertElliott.bursts(0.3, 4.0)

    def run(poll_step: float | None) -> list:
        link, rng, t, out = Nrf24Link(LinkConfig(), ge, seed=4), np.random.default_rng(9), 0.0, []
        for _ in range(400):
            t_next = t + float(rng.exponential(3e-3))
            if poll_step:
                while t + poll_step < t_next:
                    t += poll_step
                    out += link.ground.receive(t) + link.rover.receive(t)
            t = t_next
            (link.rover if rng.random() < 0.7 else link.ground).write(rng.bytes(40), t)
        return out + link.ground.receive(t + 5.0) + link.rover.receive(t + 5.0)

    coarse, fine = run(None), run(50e-6)
    key = sorted  # arrivals at both ends, in any interleaving
    assert key((a.time, a.offset, a.data) for a in coarse) == key(
        (a.time, a.offset, a.data) for a in fine
    )


@pytest.mark.parametrize("end_name", ["rover", "ground"])
def test_fifo_and_buffer_overflow_drops_whole_writes(end_name):
    buffer = 64
    link = Nrf24Link(LinkConfig(buffer_bytes=buffer))
    end = getattr(link, end_name)
    accepted = [end.write(bytes([i]) * 32, 0.0) for i in range(12)]
    n_ok = FIFO_DEPTH + buffer // 32  # three FIFO slots of 32 bytes, then the buffer
    assert accepted == [True] * n_ok + [False] * (12 - n_ok)
    assert (end.stats.writes_dropped, end.stats.bytes_dropped) == (12 - n_ok, 32 * (12 - n_ok))
    assert end.stats.bytes_written == 32 * n_ok
    assert end.radio_status().txbuf == 0
    assert not end.write(b"x", 0.0)  # all or nothing: not even one byte fits


def test_radio_status_mapping():
    link = Nrf24Link(LinkConfig())
    st = link.rover.radio_status()
    assert (st.rssi, st.remrssi, st.txbuf, st.noise, st.remnoise) == (255, 255, 100, 255, 255)
    for k in range(20):
        link.rover.write(bytes(30), k * 0.01)
        link.ground.write(bytes(10), k * 0.01)
    link.poll(1.0)
    st = link.rover.radio_status()
    assert (st.rssi, st.remrssi, st.txbuf, st.rxerrors, st.fixed) == (254, 254, 100, 0, 0)
    assert set(st.as_dict()) == {
        "rssi",
        "remrssi",
        "txbuf",
        "noise",
        "remnoise",
        "rxerrors",
        "fixed",
    }
    link.rover.write(bytes(100), 1.0)  # 3 x 32 B in the FIFO, 4 B in the buffer
    cap = 512 + FIFO_DEPTH * 32
    assert link.rover.radio_status().txbuf == (100 * (cap - 100)) // cap


def test_rxerrors_wrap_at_16_bits():
    cfg = LinkConfig(air_rate_bps=2_000_000, arc=0, ard_s=250e-6)
    link, t = Nrf24Link(cfg, IndependentLoss(1.0)), 0.0
    n = 65_537
    while link.rover.stats.bytes_written < 32 * n:
        while link.rover.stats.bytes_written < 32 * n and link.rover.write(bytes(32), t):
            pass
        t += 10e-3
    link.poll(t + 1.0)
    assert link.rover.stats.lost == n
    assert link.rover.radio_status().rxerrors == 1


# --- bad input -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"ard_s": 300e-6}, "ard_s"),
        ({"ard_s": 4250e-6}, "ard_s"),
        ({"arc": 16}, "arc"),
        ({"arc": -1}, "arc"),
        ({"air_rate_bps": 500_000}, "air_rate_bps"),
        ({"address_bytes": 6}, "address_bytes"),
        ({"crc_bytes": 0}, "crc_bytes"),
        ({"buffer_bytes": 8}, "buffer_bytes"),
    ],
)
def test_bad_config_is_one_line_naming_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name) as exc:
        LinkConfig(**kwargs)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize(
    ("make", "name"),
    [
        (lambda: IndependentLoss(1.5), "p"),
        (lambda: GilbertElliott(p_gb=0.1, p_bg=0.0), "p_bg"),
        (lambda: GilbertElliott(p_gb=-0.1, p_bg=0.5), "p_gb"),
        (lambda: GilbertElliott.bursts(0.3, 0.5), "mean_burst"),
    ],
)
def test_bad_loss_is_one_line_naming_the_parameter(make, name):
    with pytest.raises(ValueError, match=name) as exc:
        make()
    assert "\n" not in str(exc.value)


def test_time_only_moves_forward():
    link = Nrf24Link()
    link.rover.write(b"abc", 1.0)
    link.ground.read(1.5)
    for bad in (1.2, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="now") as exc:
            link.rover.write(b"x", bad)
        assert "\n" not in str(exc.value)
    link.poll(1.5)  # the same time again is fine
