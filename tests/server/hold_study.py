"""Test helper process: take a study's lock as ``xvr serve`` does, say so, hold it until killed.

Usage: ``python tests/server/hold_study.py DATA_DIR STUDY PORT``.
"""

from __future__ import annotations

import sys
import threading

from study.server.ownership import StudyLock

if __name__ == "__main__":
    data_dir, study, port = sys.argv[1], sys.argv[2], int(sys.argv[3])
    lock = StudyLock.acquire(data_dir, study, host="127.0.0.1", port=port)
    print("held", flush=True)
    threading.Event().wait()  # until the test kills this process
