"""The study as it runs, sans I/O: the headset protocol and the session that drives it.

Nothing here touches a socket, a clock or the event loop (``tests/test_layers.py``
forbids ``asyncio``, ``aiohttp`` and the server's adapters): frames, times and
console actions come in as arguments, and what to send, record and show goes
out as data. The one file read is the shipped schemas, once, when the codec is
built. :mod:`study.server` runs it over the network.

- :mod:`study.sansio.messages`: the typed headset messages and the error and refusal codes.
- :mod:`study.sansio.outgoing`: the typed server messages (``welcome``, the phase commands ...).
- :mod:`study.sansio.schema_checks`, :mod:`study.sansio.codec`: frame text -> typed message
  or violation, and typed message -> frame text.
- :mod:`study.sansio.handshake`: who may connect (``hello`` in, ``welcome`` or refusal out).
- :mod:`study.sansio.plan`: a participant's plan as the items the session walks.
- :mod:`study.sansio.session`: the session state machine (one enum, one transition function).
- :mod:`study.sansio.records`: what the session asks the recorder to write.
- :mod:`study.sansio.controls`: the experimenter's control vocabulary.
- :mod:`study.sansio.consistency`: whether a reported pose and lidar fit the scene.

See ``protocols/headset-protocol.md`` and ``docs/server.md``.
"""
