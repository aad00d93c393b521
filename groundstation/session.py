"""The ground station's MAVLink session with one rover. Pure: it takes the time (s, any
monotonic clock) and the operator's input and returns the bytes to send; it takes decoded
downlink messages and keeps the rover's state, the link state and a log of events. No
sockets, no wall clock.

What it sends (as QGroundControl does, docs/reference.md):

- HEARTBEAT (MAV_TYPE_GCS) at 1 Hz from the first tick;
- MANUAL_CONTROL at a constant 25 Hz while armed or arming (``manual_control_from``: speed,
  lateral, dead-man bit), whether or not the stick moved; phase-locked to the arm press, so
  frames are exactly 0.04 s apart when ticked on a multiple of it;
- COMMAND_LONG MAV_CMD_COMPONENT_ARM_DISARM on an arm / disarm / e-stop / kill press, sent at once
  and again every 0.5 s, ``confirmation`` counting 1, 2, ... on the repeats (common.xml), up
  to 5 tries, until the rover's COMMAND_ACK (TEMPORARILY_REJECTED, e.g. while the rover
  calibrates, keeps the retries going; DENIED and the like end them). A disarm is a
  controlled stop in the firmware (it brakes to still, holds, then its motors go off: IEC
  60204-1 category 1); an e-stop is that disarm with the dead-man bit kept clear until the next
  arm press; a kill is the forced disarm (param2 = 21196: motors off at once, category 0),
  also with the dead-man released. One press per sample counts, kill before e-stop before
  disarm before arm. MANUAL_CONTROL also goes out
  while the rover reports itself armed, so a lost disarm cannot leave it in failsafe with a
  stale reference; with no arm asked for, its dead-man bit is clear. An arm press is one
  ARM command (and its retries) whatever the rover reports: the firmware takes an arm command
  as a fresh request, also after it has disarmed itself (failsafe, then standstill;
  firmware/src/rc_link.c clears the arm latch). One command is in flight at a time and a
  COMMAND_ACK (which does not say which request it answers) is credited to it.

Once the link is up it reads the rover's stored accelerometer calibration (PARAM_REQUEST_READ
of ACC_OFF_* / ACC_SCL_*, groundstation.param_reader: re-asked every second, 10 tries); the
PARAM_VALUE answers reach the pendulum filter with every other message, and ``rover_params``
keeps them.

Link state (the rover's HEARTBEAT is 1 Hz, firmware/src/rc_link_tx.c):

- ``lost``: no rover HEARTBEAT for more than 3.5 s (QGroundControl's comm-lost time), or none
  yet;
- ``degraded``: the last HEARTBEAT is more than 1.5 s old (at least one missed), or more than
  20 % of the rover's frames went missing over the last 5 s (from the gaps in its sequence
  numbers, judged once 20 frames are expected);
- ``connected`` otherwise.

Signing (``signing_key``, docs/signing.md): every frame sent is signed with the key (link id
``signing_link_id``; the timestamp starts at ``signing_timestamp``, 10 µs units since
2015-01-01 UTC read from the wall clock by the caller, and runs on with ``now_s``), and only
rover frames signed with it and fresh count, except the high-rate streams the rover sends
unsigned (codec.ROVER_UNSIGNED_OK); the others (a fake rover, a replay, an unsigned sender) are
dropped and counted by reason, with a warning event the first time of each reason.

The rover's HEARTBEAT carries its firmware mode in ``custom_mode`` (SB_FIRMWARE_MODE:
calibrating, disarmed, armed, failsafe) and MAV_MODE_FLAG_SAFETY_ARMED in ``base_mode`` while
armed or in failsafe.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from estimator.pendulum_inputs import ACCEL_CALIBRATION_PARAMS
from groundstation.input.base import OperatorInput
from groundstation.param_reader import ParamReader
from groundstation.session_status import SessionEvent, SessionStatus
from protocol.codec import (
    FIRMWARE_MODES,
    GCS_COMPONENT_ID,
    GCS_SYSTEM_ID,
    MANUAL_SPEED_FULL_SCALE_MPS,
    ROVER_COMPONENT_ID,
    ROVER_SYSTEM_ID,
    ROVER_UNSIGNED_OK,
    MavCodec,
    Message,
    dialect,
    manual_control_from,
)
from protocol.signing import REJECT_REASONS, REJECT_TEXT, SigningClock

HEARTBEAT_PERIOD_S = 1.0
MANUAL_PERIOD_S = 0.04
"""25 Hz, QGroundControl's default MANUAL_CONTROL rate."""
COMMAND_RETRY_S = 0.5
COMMAND_TRIES = 5
LINK_LOST_S = 3.5
"""No rover HEARTBEAT for longer than this: link lost (QGroundControl)."""
HEARTBEAT_LATE_S = 1.5
"""A rover HEARTBEAT older than this (1.5 periods): at least one missed, link degraded."""
LOSS_WINDOW_S = 5.0
LOSS_DEGRADED = 0.2
"""Fraction of the rover's frames missing over LOSS_WINDOW_S above which the link is degraded."""
LOSS_MIN_FRAMES = 20
GAP_MAX_S = 1.0
"""Sequence gaps across a silence longer than this are not counted (the 8-bit sequence number
may have wrapped; the heartbeat age covers such outages)."""
FORCE_DISARM = 21196.0
"""MAV_CMD_COMPONENT_ARM_DISARM param2 that forces a disarm (common.xml)."""
DEFAULT_LATERAL_LIMIT_RAD = 0.45
"""The firmware's default lateral_max_rad (parameter LAT_MAX), rad."""

_NEUTRAL = OperatorInput(source="none")
_EPS = 1e-9
_MODE_NAMES = dict(enumerate(FIRMWARE_MODES))


def _result_name(result: int) -> str:
    entry = dialect.enums["MAV_RESULT"].get(result)
    return entry.name.removeprefix("MAV_RESULT_") if entry is not None else str(result)


@dataclass
class _Command:
    kind: str
    param1: float
    param2: float
    tries: int
    next_s: float
    warned: bool = False


class GcsSession:
    """One ground station's MAVLink session with the rover ``target_system`` (see the module
    docstring for what it sends and how it judges the link).

    ``lateral_limit_rad`` is the rover's lateral limit (firmware parameter LAT_MAX): MANUAL_
    CONTROL's y is lateral / limit x 1000, so the two must agree.
    """

    def __init__(
        self,
        target_system: int = ROVER_SYSTEM_ID,
        target_component: int = ROVER_COMPONENT_ID,
        lateral_limit_rad: float = DEFAULT_LATERAL_LIMIT_RAD,
        system_id: int = GCS_SYSTEM_ID,
        component_id: int = GCS_COMPONENT_ID,
        manual_period_s: float = MANUAL_PERIOD_S,
        command_retry_s: float = COMMAND_RETRY_S,
        command_tries: int = COMMAND_TRIES,
        signing_key: bytes | None = None,
        signing_link_id: int = 0,
        signing_timestamp: int = 0,
    ) -> None:
        if not (math.isfinite(lateral_limit_rad) and lateral_limit_rad > 0.0):
            raise ValueError(f"lateral_limit_rad must be finite and > 0, got {lateral_limit_rad}")
        if not manual_period_s > 0.0 or not command_retry_s > 0.0 or command_tries < 1:
            raise ValueError("manual_period_s and command_retry_s must be > 0, tries >= 1")
        self.target_system = target_system
        self.target_component = target_component
        self.lateral_limit_rad = lateral_limit_rad
        self.manual_period_s = manual_period_s
        self.command_retry_s = command_retry_s
        self.command_tries = command_tries
        self.codec = MavCodec(system_id, component_id)
        if signing_key is not None:
            # the rover's high-rate streams and the gateway's RADIO_STATUS may come unsigned
            self.codec.enable_signing(
                signing_key, signing_link_id, signing_timestamp, allow_unsigned=ROVER_UNSIGNED_OK
            )
        signing = self.codec.signing
        self._sign_clock = None if signing is None else SigningClock(signing)
        self._rejects_seen = dict.fromkeys(REJECT_REASONS, 0)
        self._events: list[SessionEvent] = []
        self._hb_k = 0
        self._hb_t0: float | None = None
        self._manual_t0: float | None = None
        self._manual_k = 0
        self._armed_intent = False
        self._estop_latched = False
        self._command: _Command | None = None
        self._link = "lost"
        self._ever_connected = False
        self._lost_since: float | None = None
        self._last_hb: float | None = None
        self.rover_mode: str | None = None
        self.rover_armed: bool | None = None
        self._last_seq: int | None = None
        self._last_rx: float | None = None
        self._window: deque[tuple[float, int]] = deque()  # (t, frames missing before this one)
        self._window_missing = 0  # sum of the window's missing counts, kept as it changes
        self.frames_received = 0
        self.frames_missing = 0
        self.rssi: int | None = None
        self.remrssi: int | None = None
        self.manual_sent = 0
        """MANUAL_CONTROL frames sent so far."""
        self.commands_sent = 0
        """COMMAND_LONG frames sent so far (retries included)."""
        self._params = ParamReader(ACCEL_CALIBRATION_PARAMS)

    # --- uplink ---------------------------------------------------------------------------

    def tick(self, now_s: float, inp: OperatorInput | None) -> bytes:
        """The frames to send at ``now_s`` for the operator's input ``inp`` (None: no input
        device, read as neutral with the dead-man released). Call it at least at 25 Hz (on a
        multiple of 0.04 s for exactly even MANUAL_CONTROL spacing)."""
        if inp is None:
            inp = _NEUTRAL
        out = bytearray()
        if self._sign_clock is not None:
            self._sign_clock.tick(now_s)
        self._update_link(now_s)
        if self._hb_t0 is None:
            self._hb_t0 = now_s
        if now_s >= self._hb_t0 + self._hb_k * HEARTBEAT_PERIOD_S - _EPS:
            self._hb_k = math.floor((now_s - self._hb_t0) / HEARTBEAT_PERIOD_S + _EPS) + 1
            out += self.codec.encode(
                dialect.MAVLink_heartbeat_message(
                    dialect.MAV_TYPE_GCS, dialect.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
                )
            )
        self._edges(now_s, inp)
        self._retry(now_s, out)
        if self._ever_connected:
            self._request_params(now_s, out)
        if self._armed_intent or self.rover_armed:
            self._manual(now_s, inp, out)
        else:
            self._manual_t0 = None
        return bytes(out)

    def _request_params(self, now_s: float, out: bytearray) -> None:
        was = self._params.gave_up
        for name in self._params.due(now_s):
            out += self.codec.encode(
                dialect.MAVLink_param_request_read_message(
                    self.target_system, self.target_component, name.encode(), -1
                )
            )
        if self._params.gave_up and not was:
            self._event(
                now_s,
                "warning",
                f"rover did not send {', '.join(self._params.missing)}: the "
                "pendulum filter calibrates the accelerometers from their boot window instead",
            )

    def request_stop(self, now_s: float, why: str) -> None:
        """A controlled stop, as a disarm press (``why`` says who asked, for the event): the
        rover brakes to still, then disarms on level ground; MANUAL_CONTROL goes on with the
        dead-man released while it is armed."""
        self._armed_intent = False
        self._event(now_s, "warning", f"{why}: controlled stop sent (brake to still, then off)")
        self._start(now_s, "disarm", 0.0, 0.0)

    @property
    def rover_params(self) -> dict[str, float]:
        """The rover parameters read so far (its accelerometer calibration), by MAVLink name."""
        return dict(self._params.values)

    def _edges(self, now_s: float, inp: OperatorInput) -> None:
        if inp.kill:
            self._armed_intent = False
            self._estop_latched = True
            self._event(now_s, "warning", "KILL: forced disarm sent (motors off now, it coasts)")
            self._start(now_s, "kill", 0.0, FORCE_DISARM)
        elif inp.estop:
            self._armed_intent = False
            self._estop_latched = True
            self._event(now_s, "warning", "E-STOP: controlled stop sent (brake to still, then off)")
            self._start(now_s, "estop", 0.0, 0.0)
        elif inp.disarm:
            self._armed_intent = False
            self._start(now_s, "disarm", 0.0, 0.0)
        elif inp.arm:
            self._armed_intent = True
            self._estop_latched = False
            self._start(now_s, "arm", 1.0, 0.0)

    def _start(self, now_s: float, kind: str, p1: float, p2: float) -> None:
        pending = self._command
        if pending is not None and pending.kind == kind and kind not in ("estop", "kill"):
            return  # already on its way; a second press does not restart the retries
        self._command = _Command(kind, p1, p2, tries=0, next_s=now_s)

    def _command_frame(self, cmd: _Command, confirmation: int) -> bytes:
        self.commands_sent += 1
        return self.codec.encode(
            dialect.MAVLink_command_long_message(
                self.target_system,
                self.target_component,
                dialect.MAV_CMD_COMPONENT_ARM_DISARM,
                min(255, confirmation),
                cmd.param1,
                cmd.param2,
                0,
                0,
                0,
                0,
                0,
            )
        )

    def _retry(self, now_s: float, out: bytearray) -> None:
        cmd = self._command
        if cmd is None or now_s < cmd.next_s - _EPS:
            return
        if cmd.tries >= self.command_tries:
            self._command = None
            if cmd.kind == "arm":
                self._armed_intent = False
            self._event(
                now_s,
                "error",
                f"{cmd.kind} timed out: no COMMAND_ACK after {cmd.tries} tries "
                f"({cmd.tries * self.command_retry_s:g} s)",
            )
            return
        out += self._command_frame(cmd, confirmation=cmd.tries)
        cmd.tries += 1
        cmd.next_s = now_s + self.command_retry_s

    def _manual(self, now_s: float, inp: OperatorInput, out: bytearray) -> None:
        period = self.manual_period_s
        if self._manual_t0 is None:
            self._manual_t0, self._manual_k = now_s, 0
        if now_s < self._manual_t0 + self._manual_k * period - _EPS:
            return
        self._manual_k += 1
        if now_s >= self._manual_t0 + self._manual_k * period - _EPS:
            self._manual_t0, self._manual_k = now_s, 1  # ticked too slowly: restart the phase
        speed, lateral = inp.speed_mps, math.radians(inp.lateral_deg)
        enable = inp.enable and self._armed_intent and not self._estop_latched
        if not (math.isfinite(speed) and math.isfinite(lateral)):
            speed, lateral, enable = 0.0, 0.0, False
        speed = max(-MANUAL_SPEED_FULL_SCALE_MPS, min(MANUAL_SPEED_FULL_SCALE_MPS, speed))
        lim = self.lateral_limit_rad
        lateral = max(-lim, min(lim, lateral))
        out += self.codec.encode(
            manual_control_from(speed, lateral, lim, enable, self.target_system)
        )
        self.manual_sent += 1

    # --- downlink -------------------------------------------------------------------------

    def feed(self, data: bytes, now_s: float) -> list[Message]:
        """Decode downlink bytes (any chunking) and hand every message to on_message."""
        msgs = self.codec.feed(data)
        if self.codec.signing is not None:
            self._signing_events(now_s)
        for msg in msgs:
            self.on_message(msg, now_s)
        return msgs

    def _signing_events(self, now_s: float) -> None:
        for reason, n in self.codec.signature_rejects.items():
            if n and not self._rejects_seen[reason]:
                self._event(now_s, "warning", f"downlink frames rejected: {REJECT_TEXT[reason]}")
            self._rejects_seen[reason] = n

    def on_message(self, msg: Message, now_s: float) -> None:
        """One decoded downlink message received at ``now_s``."""
        kind = msg.get_type()
        if kind == "RADIO_STATUS":
            self.rssi, self.remrssi = int(msg.rssi), int(msg.remrssi)
            return
        if msg.get_srcSystem() != self.target_system:
            return
        self._count_sequence(msg, now_s)
        if kind == "HEARTBEAT" and msg.type != dialect.MAV_TYPE_GCS:
            self._on_heartbeat(msg, now_s)
        elif kind == "COMMAND_ACK":
            self._on_ack(msg, now_s)
        elif kind == "PARAM_VALUE" and self._params.on_param_value(
            str(msg.param_id), float(msg.param_value)
        ):
            self._event(now_s, "info", "rover's accelerometer calibration read (ACC_OFF/SCL)")
        self._update_link(now_s)

    def _count_sequence(self, msg: Message, now_s: float) -> None:
        seq = int(msg.get_seq())
        missing = 0
        if self._last_seq is not None and self._last_rx is not None:
            gap = (seq - self._last_seq - 1) % 256
            if now_s - self._last_rx <= GAP_MAX_S and gap < 192:  # >= 192: a repeat, not a gap
                missing = gap
        self._last_seq, self._last_rx = seq, now_s
        self.frames_received += 1
        self.frames_missing += missing
        self._window.append((now_s, missing))
        self._window_missing += missing

    def _on_heartbeat(self, msg: Message, now_s: float) -> None:
        self._last_hb = now_s
        mode = _MODE_NAMES.get(int(msg.custom_mode), f"mode {msg.custom_mode}")
        armed = bool(msg.base_mode & dialect.MAV_MODE_FLAG_SAFETY_ARMED)
        if mode != self.rover_mode:
            if mode == "failsafe" and not self._armed_intent:
                # the firmware's controlled stop after our disarm or e-stop shares the mode
                self._event(
                    now_s,
                    "info",
                    "rover braking to a stop as asked; off once still on level "
                    "ground (on a slope it holds until re-armed or killed)",
                )
            elif mode == "failsafe":
                self._event(
                    now_s, "error", "rover FAILSAFE: no fresh command in time; it stops itself"
                )
            else:
                self._event(now_s, "info", f"rover mode: {mode}")
        if armed != self.rover_armed and self.rover_armed is not None:
            self._event(now_s, "info", "rover armed" if armed else "rover disarmed")
        if self.rover_armed and not armed and self._command is None:
            self._armed_intent = False  # it disarmed itself (after a failsafe stop)
        self.rover_mode, self.rover_armed = mode, armed

    def _on_ack(self, msg: Message, now_s: float) -> None:
        cmd = self._command
        if (
            cmd is None
            or msg.command != dialect.MAV_CMD_COMPONENT_ARM_DISARM
            or msg.target_system not in (0, self.codec.system_id)
        ):
            return
        result = int(msg.result)
        if result == dialect.MAV_RESULT_ACCEPTED:
            self._command = None
            self._event(now_s, "info", f"{cmd.kind} accepted by the rover")
        elif result in (dialect.MAV_RESULT_TEMPORARILY_REJECTED, dialect.MAV_RESULT_IN_PROGRESS):
            if not cmd.warned:
                cmd.warned = True
                self._event(now_s, "warning", f"{cmd.kind}: {_result_name(result)}, retrying")
        else:
            self._command = None
            if cmd.kind == "arm":
                self._armed_intent = False
            self._event(now_s, "error", f"{cmd.kind} rejected by the rover: {_result_name(result)}")

    # --- link state -----------------------------------------------------------------------

    def _loss(self, now_s: float) -> tuple[float, int]:
        w = self._window
        while w and w[0][0] < now_s - LOSS_WINDOW_S:
            self._window_missing -= w.popleft()[1]
        missing = self._window_missing
        expected = missing + len(w)
        return (missing / expected if expected else 0.0), expected

    def _judge(self, now_s: float) -> tuple[str, str]:
        if self._last_hb is None:
            return "lost", "no rover heartbeat yet"
        age = now_s - self._last_hb
        if age > LINK_LOST_S:
            return "lost", f"no rover heartbeat for {LINK_LOST_S:g} s"
        if age > HEARTBEAT_LATE_S:
            return "degraded", f"rover heartbeat late ({age:.1f} s old)"
        loss, expected = self._loss(now_s)
        if expected >= LOSS_MIN_FRAMES and loss > LOSS_DEGRADED:
            return "degraded", f"{loss:.0%} of rover frames lost over {LOSS_WINDOW_S:g} s"
        return "connected", "rover heartbeat on time"

    def _update_link(self, now_s: float) -> None:
        state, why = self._judge(now_s)
        old = self._link
        if state == old:
            return
        self._link = state
        if state == "lost":
            if self._ever_connected:
                self._lost_since = now_s
                self._event(now_s, "error", f"link lost: {why}")
            return
        if not self._ever_connected:
            self._ever_connected = True
            self._event(now_s, "info", f"link connected ({why})")
        elif old == "lost":
            gone = now_s - self._lost_since if self._lost_since is not None else 0.0
            self._event(now_s, "info", f"link restored after {gone:.1f} s ({state})")
        if state == "degraded":
            self._event(now_s, "warning", f"link degraded: {why}")
        elif old == "degraded":
            self._event(now_s, "info", "link connected again")

    @property
    def link_state(self) -> str:
        """ "connected", "degraded" or "lost" as of the last tick or message."""
        return self._link

    def status(self, now_s: float) -> SessionStatus:
        """The view at ``now_s`` (does not change the link state or log events)."""
        loss, _ = self._loss(now_s)
        return SessionStatus(
            link_state=self._link,
            rover_mode=self.rover_mode,
            rover_armed=self.rover_armed,
            heartbeat_age_s=None if self._last_hb is None else now_s - self._last_hb,
            loss_fraction=loss,
            pending_command=None if self._command is None else self._command.kind,
            rssi=self.rssi,
            remrssi=self.remrssi,
            frames_received=self.frames_received,
            frames_missing=self.frames_missing,
        )

    @property
    def link_quality_pct(self) -> float:
        """100 x the fraction of the rover's frames received over the last LOSS_WINDOW_S (as
        of the last message or tick); 0 while the link is lost."""
        if self._link == "lost":
            return 0.0
        w = self._window
        return 100.0 * len(w) / (len(w) + self._window_missing) if w else 0.0

    def summary(self) -> dict[str, object]:
        """What the session saw, JSON-ready: link state, rover mode, frame counts, commands."""
        return {
            "link_state": self._link,
            "rover_mode": self.rover_mode,
            "rover_armed": self.rover_armed,
            "frames_received": self.frames_received,
            "frames_missing": self.frames_missing,
            "manual_control_sent": self.manual_sent,
            "commands_sent": self.commands_sent,
            "pending_command": None if self._command is None else self._command.kind,
            "estop_latched": self._estop_latched,
        } | ({} if self.codec.signing is None else {"signature_rejected": self.signature_rejected})

    @property
    def signature_rejected(self) -> dict[str, int]:
        """Downlink frames signing refused, by reason (all 0 with signing off)."""
        return self.codec.signature_rejects

    def status_line(self, now_s: float) -> str:
        """One line for the screen: "link connected | rover armed | loss 0% | heartbeat 0.3 s
        ago" (plus a pending command and the e-stop latch)."""
        s = self.status(now_s)
        hb = "never" if s.heartbeat_age_s is None else f"{s.heartbeat_age_s:.1f} s ago"
        parts = [f"link {s.link_state}", f"rover {s.rover_mode or '?'}"]
        parts += [f"loss {s.loss_fraction:.0%}", f"heartbeat {hb}"]
        if s.pending_command:
            parts.append(f"{s.pending_command} pending")
        if self._estop_latched:
            parts.append("E-STOP (arm to clear)")
        return " | ".join(parts)

    # --- events ---------------------------------------------------------------------------

    def _event(self, t: float, level: str, text: str) -> None:
        self._events.append(SessionEvent(t, level, text))

    def drain_events(self) -> list[SessionEvent]:
        """The events since the last call, oldest first."""
        out, self._events = self._events, []
        return out
