"""The ground station: input, MAVLink session, telemetry view, mission logs (issue 5).

It talks only to the bridge's Zenoh keys (``bus.session.Keys``), so the same ground
station drives the twin, the real rover or a replay.
"""
