"""The experimenter console: a live web page served by ``xvr serve`` (see docs/console.md).

The server calls :func:`add_console_routes` with its aiohttp app and session
hub; the page (static HTML, CSS and JavaScript in ``static/``, no build step)
follows the session over ``/ws/console`` and sends the experimenter's controls.
"""

from study.console.routes import CONSOLE_SOCKET_PATH, STATIC_DIR, ConsoleHub, add_console_routes

__all__ = ["CONSOLE_SOCKET_PATH", "STATIC_DIR", "ConsoleHub", "add_console_routes"]
