"""The study server: the headset protocol and the session that drives it.

- :mod:`study.server.codec`: sans-I/O codec, frame text -> typed message or violation.
- :mod:`study.server.session`: the session state machine (one enum, one transition function).
- :mod:`study.server.plan`: a participant's plan as the items the session walks.
- :mod:`study.server.records`: what the session asks the recorder to write.
- :mod:`study.server.handshake`, :mod:`study.server.runtime`, :mod:`study.server.endpoint`,
  :mod:`study.server.app`: who may connect, a live session, the ``/ws/headset`` handler,
  and the running server.
- :mod:`study.server.launch`, :mod:`study.server.lobby`: from files to a running server, and
  the one start sequence of a session (the console's Start and ``xvr serve --participant``).

See ``protocols/headset-protocol.md`` and ``docs/server.md``.
"""
