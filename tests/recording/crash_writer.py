"""Run by the crash test in a subprocess: record trials of one participant until killed.

Usage: ``python crash_writer.py ROOT`` records study trials 1, 2, ... with 30
steps each, logging an event per step, printing each finished trial index.
Trials are paced (``PACE_S`` apart) so that even on a fast machine every kill
lands mid-session, and the session is never finished: after the last trial
the writer waits to be killed, as a crashed runner would.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from helpers import record_full_trial

from study.recording.folders import example_info
from study.recording.writer import SessionRecorder

PACE_S = 0.08  # 48 trials take > 3.8 s, longer than the test waits for a mid-write moment


def main(root: str) -> None:
    recorder = SessionRecorder.open(root, "crash", "P001", info=example_info())
    for trial_index in range(1, 49):
        for step in range(5):
            recorder.log_event("headset", "state", {"step": step}, key=f"h:{trial_index}:{step}")
        record_full_trial(recorder, trial_index)
        print(trial_index, flush=True)
        time.sleep(PACE_S)
    time.sleep(3600)  # killed by the test before this ends


if __name__ == "__main__":
    main(sys.argv[1])
