"""The study server: the sans-I/O core (:mod:`study.sansio`) run over asyncio and aiohttp.

- Adapters: :mod:`study.server.endpoint` (the ``/ws/headset`` handler),
  :mod:`study.server.runtime` (a live session), :mod:`study.server.hub` (events to the
  consoles, their controls back), :mod:`study.server.app` (the running server),
  :mod:`study.server.edge` (the HTTP edge: Host check, idle sockets, one-line logs).
- Start-up: :mod:`study.server.opening` (inputs, plans and runtimes),
  :mod:`study.server.launch` (from files to a running server), :mod:`study.server.lobby`
  (the one start sequence of a session: the console's Start and ``xvr serve --participant``).
- Operations: :mod:`study.server.ownership` (the study lock), :mod:`study.server.pairing`
  (the pairing token), :mod:`study.server.certificate` (TLS), :mod:`study.server.hosts`
  (names and addresses), :mod:`study.server.adb` (the headset over USB),
  :mod:`study.server.errors`.

See ``protocols/headset-protocol.md`` and ``docs/server.md``.
"""
