"""The firmware's development tooling, run with ``python -m firmware_tools.<module>`` from the
repository root (the Makefiles under firmware/ do):

- ``simavr_pty``: the simavr harness (firmware/build/host/simavr_pty) as a child process, and
  its TICKSTATS lines read back;
- ``run_sim``: the flight firmware's tick cost in simavr, flown over MAVLink through its pty;
- ``run_bench``: rc_link_rx / rc_tick / rc_link_tx cost from the bench ELF in simavr;
- ``size_report``: flash, static RAM and worst-case stack of an AVR ELF;
- ``gateway_sim_check``: the USB radio gateway's ELF alive in simavr;
- ``c_defines``: the integer ``#define``s of a C header, for the checks that C and Python
  agree.

Dev tooling, not shipped in the wheel. ``size_report`` and ``run_bench`` use the standard
library alone (``make -C firmware avr`` runs them with the system Python); the rest import the
bridge and the protocol. Nothing but the tests imports this package.
"""
