"""Run by the crash test in a subprocess: record trials of one participant until killed.

Usage: ``python crash_writer.py ROOT [--block-in-write N]`` records study
trials 1, 2, ... with 30 steps each, logging an event per step, printing each
finished trial index. Trials are paced (``PACE_S`` apart) so that even on a
fast machine every kill lands mid-session, and the session is never finished:
after the last trial the writer waits to be killed, as a crashed runner would.

With ``--block-in-write N`` the writer stops inside the N-th part-file write
(its bytes in the temporary file, before the fsync and the rename that make
it the part), prints ``mid-write <temporary file>`` and waits there to be
killed: the test then kills it during a write for certain, not by timing.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from helpers import record_full_trial

from study.recording.durable import TEMP_SUFFIX
from study.recording.folders import example_info
from study.recording.writer import SessionRecorder

PACE_S = 0.08  # 48 trials take > 3.8 s: random kills land mid-session


def block_in_part_write(count: int) -> None:
    """Make the ``count``-th fsync of a part's temporary file print its path and hang."""
    real_fsync = os.fsync
    seen = 0

    def fsync(fd: int) -> None:
        nonlocal seen
        target = os.readlink(f"/proc/self/fd/{fd}")
        if target.endswith(TEMP_SUFFIX) and Path(target).parent.name in ("steps", "trials"):
            seen += 1
            if seen == count:
                print(f"mid-write {target}", flush=True)
                time.sleep(3600)  # killed here, inside write_atomic
        real_fsync(fd)

    os.fsync = fsync


def main(root: str, *, blocking: bool) -> None:
    recorder = SessionRecorder.open(root, "crash", "P001", info=example_info())
    for trial_index in range(1, 49):
        for step in range(5):
            recorder.log_event("headset", "state", {"step": step}, key=f"h:{trial_index}:{step}")
        record_full_trial(recorder, trial_index)
        print(trial_index, flush=True)
        time.sleep(PACE_S)
    if blocking:  # the test waits for "mid-write": end, so it fails rather than hangs
        sys.exit("the part write to block in never came")
    time.sleep(3600)  # killed by the test before this ends


if __name__ == "__main__":
    blocking = "--block-in-write" in sys.argv
    if blocking:
        block_in_part_write(int(sys.argv[sys.argv.index("--block-in-write") + 1]))
    main(sys.argv[1], blocking=blocking)
