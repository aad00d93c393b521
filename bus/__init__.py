"""The Zenoh bus every process shares: the key names of one rover, the session options (peers
on explicit endpoints, or clients of a router with a login), and the twin's truth samples.

The twin (``sim``), the bridge (``bridge``) and the ground station (``groundstation``) meet
only here: none of them imports another.
"""
