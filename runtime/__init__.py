"""The runtime every host runs on: clocks, rate loops, nodes and their context, host configuration,
the daemon shell, the Zenoh runtime (one process per host) and the in-process runtime (lockstep on a
simulated clock), fault injection at the receiver, TLS/ACL set-up.

It imports only ``messages``; hosts import it, and the operator tools in ``hcnav`` sit above both.
"""
