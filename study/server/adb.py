"""``xvr serve --adb``: the Quest 3 over USB opens ``http://localhost:PORT`` (a secure context).

``adb reverse tcp:PORT tcp:PORT`` makes the headset's ``localhost:PORT``
reach this computer's. The mapping lives as long as the USB link, so
:class:`AdbReverser` watches ``adb devices`` and applies it to every headset
that is (or later gets) attached and authorised, and says in words what is
wrong otherwise: adb missing, no headset attached, USB debugging not allowed.

:func:`parse_devices` and :func:`device_problem` are pure; the rest runs adb.
"""

from __future__ import annotations

import asyncio
import shutil
from collections.abc import Callable
from dataclasses import dataclass

from study.errors import StudyError

POLL_S = 2.0
INSTALL_HINT = "install it with: apt-get install adb (Debian), or put adb on PATH"
PLUG_IN_HINT = (
    "connect the Quest 3 with a USB-C data cable, put it on and allow USB debugging "
    "for this computer; xvr serve keeps checking"
)


class AdbError(StudyError):
    """adb is missing or failed; the message says what to do."""


@dataclass(frozen=True)
class Device:
    """One line of ``adb devices``: the serial and its state (``device``, ``unauthorized``...)."""

    serial: str
    state: str


def parse_devices(output: str) -> list[Device]:
    """The devices listed by ``adb devices`` (daemon start-up lines skipped)."""
    devices = []
    for line in output.splitlines():
        parts = line.split()
        if len(parts) < 2 or line.startswith("*") or line.startswith("List of devices"):
            continue
        devices.append(Device(parts[0], parts[1]))
    return devices


def device_problem(device: Device) -> str | None:
    """Why ``adb reverse`` cannot reach this device now, in words, or None."""
    if device.state == "device":
        return None
    if device.state == "unauthorized":
        return (
            f"headset {device.serial} is attached but has not allowed USB debugging: "
            "put it on and accept 'Allow USB debugging' (tick 'Always allow from this computer')"
        )
    if device.state == "no":  # "no permissions" on Linux without the udev rule
        return (
            f"headset {device.serial}: no permission to use the USB device; install Debian's "
            "android-sdk-platform-tools-common (its udev rules) or run xvr serve as root"
        )
    return f"headset {device.serial} is {device.state}; unplug it and plug it in again"


def find_adb() -> str:
    """The path of ``adb``, or :class:`AdbError` saying how to install it."""
    path = shutil.which("adb")
    if path is None:
        raise AdbError(f"--adb needs the adb program, which is not on PATH; {INSTALL_HINT}")
    return path


async def run_adb(adb: str, *args: str) -> tuple[int, str]:
    """Run adb with ``args``; the exit code and its output (stdout and stderr)."""
    process = await asyncio.create_subprocess_exec(
        adb, *args, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT
    )
    output, _ = await process.communicate()
    return int(process.returncode or 0), output.decode(errors="replace")


class AdbReverser:
    """Keeps ``localhost:PORT`` of every attached headset reversed to this computer.

    Each :meth:`check` looks at ``adb devices`` once, reverses the port on every
    newly ready headset and says each change once (a headset unplugged and
    attached again is reversed again); :meth:`run` checks every ``poll_s``.
    """

    def __init__(self, adb: str, port: int, page_url: str, say: Callable[[str], None]) -> None:
        self.adb, self.port, self.page_url, self.say = adb, port, page_url, say
        self.reversed_on: set[str] = set()
        self.problems: set[str] = set()

    async def check(self) -> None:
        code, output = await run_adb(self.adb, "devices")
        devices = parse_devices(output) if code == 0 else []
        problems = {p for d in devices if (p := device_problem(d)) is not None}
        if code != 0:
            problems.add(f"adb devices failed ({output.strip()}); try: adb kill-server")
        elif not devices:
            problems.add(f"no headset attached over USB: {PLUG_IN_HINT}")
        for problem in sorted(problems - self.problems):
            self.say(problem)
        self.problems = problems
        ready = {d.serial for d in devices if d.state == "device"}
        for serial in sorted(self.reversed_on - ready):
            self.reversed_on.discard(serial)
            self.say(f"headset {serial} left USB; its port is reversed again when it is back")
        for serial in sorted(ready - self.reversed_on):
            rule = f"tcp:{self.port}"
            code, output = await run_adb(self.adb, "-s", serial, "reverse", rule, rule)
            if code == 0:
                self.reversed_on.add(serial)
                self.say(
                    f"headset {serial}: adb reverse {rule} {rule} done; "
                    f"open {self.page_url} in its browser"
                )
            else:
                self.say(f"headset {serial}: adb reverse failed: {output.strip()}")

    async def run(self, poll_s: float = POLL_S) -> None:
        """Check now and every ``poll_s`` seconds until cancelled."""
        while True:
            await self.check()
            await asyncio.sleep(poll_s)
