"""Simulation of the headset side: simulated participants and the virtual headset.

- :mod:`study.sim.participant`: seeded participant models, parameters in ``participant.yaml``.
- :mod:`study.sim.material`: each scenario as driven (what a participant is shown), no server.
- :mod:`study.sim.inprocess`: a whole study in one process: the server's plans answered directly.
- :mod:`study.sim.calibrate`: the fit of those parameters to the paper's effect sizes.
- :mod:`study.sim.headset`: the virtual Quest app over the real WebSocket protocol.
- :mod:`study.sim.cli`: ``xvr headset-sim`` and ``xvr simulate``.

See ``docs/simulation.md``.
"""
