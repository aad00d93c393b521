"""The ground station: input, MAVLink session, telemetry view, mission logs (issue 5).

Its core (``groundstation.station``) takes bytes and ``now``, and is fed from three sides: live,
the bridge's Zenoh keys (``bus.session.Keys``: gcs/tx and gcs/rx, bridge/status, the twin's
scenario and truth; ``groundstation.app``), so the same ground station drives the twin, the
real rover or a replay the bridge plays; a mission log read directly (``spherebench replay``);
and the lockstep soak, in one process. It also forwards frames over UDP (``mavlink_out``).
See docs/groundstation.md.
"""
