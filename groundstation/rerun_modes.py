"""The Rerun viewer modes a ground station offers (no Rerun import: the command line lists
them without loading the viewer)."""

MODES = ("auto", "spawn", "web", "none", "memory")
"""auto: a native viewer when a display is found, else the web viewer; spawn: the native
viewer; web: the web viewer; none: record only; memory: keep in memory (tests)."""
