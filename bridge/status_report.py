"""One line on every change, and a heartbeat line every ``period_s``: what the twin and the
bridge print while they run (``--quiet`` silences them).

Pure: the bridge's published status dicts (bridge.core, ``bridge/status``) or the twin link's
counters in, with the time they were seen (s, any monotonic clock); lines out. No clock, no
printing.
"""

from __future__ import annotations

from typing import Any

REPORT_PERIOD_S = 10.0
GCS_GONE_S = 3.0
"""No ground-station frame for this long: it has left (MANUAL_CONTROL comes at 25 Hz, the
heartbeat at 1 Hz)."""


class _Presence:
    """A ground station joining and leaving, from a count of its frames."""

    def __init__(self, gone_s: float) -> None:
        self.gone_s = gone_s
        self.present = False
        self._count: int | None = None
        self._last_new: float | None = None

    def feed(self, count: int, now_s: float) -> str | None:
        """ "joined", "left" or None for the frame count ``count`` seen at ``now_s``."""
        grew = self._count is not None and count > self._count
        if self._count is None and count > 0:
            grew = True
        self._count = count
        if grew:
            self._last_new = now_s
            if not self.present:
                self.present = True
                return "joined"
        elif self.present and self._last_new is not None and now_s - self._last_new > self.gone_s:
            self.present = False
            return "left"
        return None


class _Rates:
    """Frames per second each way over the last period."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self._t0: float | None = None
        self._n0 = (0, 0)

    def feed(self, up: int, down: int, now_s: float) -> tuple[float, float] | None:
        """(up, down) per second when a period has passed since the last, else None."""
        if self._t0 is None:
            self._t0, self._n0 = now_s, (up, down)
            return None
        dt = now_s - self._t0
        if dt < self.period_s:
            return None
        out = ((up - self._n0[0]) / dt, (down - self._n0[1]) / dt)
        self._t0, self._n0 = now_s, (up, down)
        return out


def _garbage(counts: dict[str, Any]) -> int:
    return (
        int(counts.get("garbage_samples", 0))
        + int(counts.get("bad_crc", 0))
        + int(counts.get("unknown_msgid", 0))
    )


class BridgeReport:
    """Lines for the bridge's own statuses: endpoint switched, peer answering or silent, a
    ground station joined or left, garbage dropped, and every ``period_s`` the frames/s each
    way."""

    def __init__(self, period_s: float = REPORT_PERIOD_S, gone_s: float = GCS_GONE_S) -> None:
        self._endpoint: str | None = None
        self._alive: bool | None = None
        self._gcs = _Presence(gone_s)
        self._rates = _Rates(period_s)
        self._garbage: int | None = None

    def feed(self, status: dict[str, Any], now_s: float) -> list[str]:
        """The lines a status seen at ``now_s`` (s) calls for."""
        lines = []
        ep, alive = str(status.get("endpoint")), bool(status.get("peer_alive"))
        up, down = status.get("up", {}), status.get("down", {})
        if self._endpoint is not None and ep != self._endpoint:
            lines.append(f"endpoint switched: {self._endpoint} -> {ep}")
        if self._alive is not None and (alive != self._alive or ep != self._endpoint):
            lines.append(f"{ep} is {'answering' if alive else 'silent'}")
        elif self._alive is None and not alive:
            lines.append(f"{ep} is silent")
        self._endpoint, self._alive = ep, alive
        change = self._gcs.feed(int(up.get("frames", 0)), now_s)
        if change == "joined":
            lines.append("ground station joined (its frames arrive on gcs/tx)")
        elif change == "left":
            lines.append(f"ground station left (no frame for {self._gcs.gone_s:g} s)")
        junk = _garbage(up) + _garbage(down)
        if self._garbage is not None and junk > self._garbage:
            lines.append(
                f"garbage dropped: {junk - self._garbage} more (ground {_garbage(up)}, "
                f"rover {_garbage(down)} in all)"
            )
        self._garbage = junk
        rates = self._rates.feed(int(up.get("frames", 0)), int(down.get("frames", 0)), now_s)
        if rates is not None:
            lines.append(
                f"up {rates[0]:.0f} frames/s, down {rates[1]:.0f} frames/s, {ep} "
                f"{'answering' if alive else 'silent'}"
            )
        return lines


class TwinReport:
    """Lines for the live twin's link to the bridge: a ground station joined or left (its
    frames reach the twin through the bridge), and every ``period_s`` the samples/s up and the
    bytes/s down."""

    def __init__(self, period_s: float = REPORT_PERIOD_S, gone_s: float = GCS_GONE_S) -> None:
        self._gcs = _Presence(gone_s)
        self._rates = _Rates(period_s)

    def feed(self, samples_up: int, bytes_down: int, now_s: float) -> list[str]:
        """The lines the link's counters seen at ``now_s`` (s) call for."""
        lines = []
        change = self._gcs.feed(samples_up, now_s)
        if change == "joined":
            lines.append("commands arriving: a ground station is on the bridge")
        elif change == "left":
            lines.append(f"no commands for {self._gcs.gone_s:g} s: the ground station left")
        rates = self._rates.feed(samples_up, bytes_down, now_s)
        if rates is not None:
            lines.append(f"up {rates[0]:.0f} samples/s, down {rates[1]:.0f} bytes/s")
        return lines
