"""Reading a few named parameters from the rover, as a ground station does on connect.

Pure: ``due(now_s)`` says which name to ask for (PARAM_REQUEST_READ by name) at ``now_s``,
``on_param_value`` takes the rover's PARAM_VALUE answers. One request goes out per ``gap_s``
at most (the Mega checks one signature a tick: a burst would be skipped); a name not yet
answered is asked again in the next round, ``retry_s`` after the last one began (the NRF24
link loses frames; QGroundControl re-asks the same way), for ``tries`` rounds, after which the
reader gives up on it (``missing``). No sockets, no clock.
"""

from __future__ import annotations

import math

PARAM_RETRY_S = 1.0
PARAM_TRIES = 10
PARAM_GAP_S = 0.1


class ParamReader:
    """Asks for ``names`` until each is answered or ``tries`` requests went unanswered."""

    def __init__(
        self,
        names: tuple[str, ...],
        retry_s: float = PARAM_RETRY_S,
        tries: int = PARAM_TRIES,
        gap_s: float = PARAM_GAP_S,
    ) -> None:
        if not all(math.isfinite(v) and v >= 0.0 for v in (retry_s, gap_s)) or tries < 1:
            raise ValueError(
                f"retry_s and gap_s must be >= 0 and tries >= 1, got {retry_s}, {gap_s}, {tries}"
            )
        self.names = tuple(names)
        self.retry_s = retry_s
        self.tries = tries
        self.gap_s = gap_s
        self.values: dict[str, float] = {}
        self._sent = 0  # rounds begun
        self._queue: list[str] = []
        self._next_round: float | None = None
        self._next_request = -math.inf

    @property
    def done(self) -> bool:
        """True once every name has an answer."""
        return len(self.values) == len(self.names)

    @property
    def gave_up(self) -> bool:
        """True when the last round ran out with names still unanswered."""
        return not self.done and self._sent >= self.tries and not self._queue

    @property
    def missing(self) -> tuple[str, ...]:
        """The names without an answer yet."""
        return tuple(n for n in self.names if n not in self.values)

    def due(self, now_s: float) -> tuple[str, ...]:
        """The name to request at ``now_s`` (s), as a 0- or 1-tuple: the next unanswered one
        of this round, at most one per ``gap_s``; a round asks for every unanswered name, a new
        one starts ``retry_s`` after the last began, none after ``tries``."""
        self._queue = [n for n in self._queue if n not in self.values]
        if self.done or now_s < self._next_request - 1e-9:
            return ()
        if not self._queue:
            if self._sent >= self.tries:
                return ()
            if self._next_round is not None and now_s < self._next_round - 1e-9:
                return ()
            self._queue = list(self.missing)
            self._next_round = now_s + self.retry_s
            self._sent += 1
        self._next_request = now_s + self.gap_s
        return (self._queue.pop(0),)

    def on_param_value(self, name: str, value: float) -> bool:
        """A PARAM_VALUE for ``name`` (its id, trailing NULs allowed) with ``value``; True
        when this answer completed the set."""
        name = name.rstrip("\x00")
        if name not in self.names or not math.isfinite(value):
            return False
        was = self.done
        self.values[name] = float(value)
        return self.done and not was
