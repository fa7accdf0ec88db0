"""Simulation of the headset side: simulated participants and the virtual headset.

- :mod:`study.sim.participant`: seeded participant models, parameters in ``participant.yaml``.
- :mod:`study.sim.calibrate`: a study's numbers in-process, to fit those parameters.
- :mod:`study.sim.headset`: the virtual Quest app over the real WebSocket protocol.
- :mod:`study.sim.cli`: ``xvr headset-sim`` and ``xvr simulate``.

See ``docs/simulation.md``.
"""
