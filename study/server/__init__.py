"""The study server: the headset protocol and the session that drives it.

- :mod:`study.server.codec`: sans-I/O codec, frame text -> typed message or violation.
- :mod:`study.server.session`: the session state machine (one enum, one transition function).
- :mod:`study.server.plan`: a participant's plan as the items the session walks.
- :mod:`study.server.records`: what the session asks the recorder to write.

See ``protocols/headset-protocol.md`` and ``docs/server.md``.
"""
