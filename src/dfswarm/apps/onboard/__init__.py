"""Onboard execution: one controller process per vehicle over ROS 2's DDS wire.

``dfswarm agent`` (:mod:`.agent`) runs one agent's controller (:class:`dfswarm.sim.onboard.Onboard`)
in real time; ``dfswarm world`` (:mod:`.world`) simulates the vehicles and writes the run;
``dfswarm fly`` (:mod:`.fly`) starts and supervises both on this machine. Messages
(:mod:`.wire`) use ROS 2's DDS type names and CDR; the transport (:mod:`.transport`) is
Cyclone DDS on loopback by default, or an in-memory bus for one-process tests.
"""
