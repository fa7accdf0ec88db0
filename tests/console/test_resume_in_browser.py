"""The console across a crash of the server, in Chromium: watch a session, SIGKILL the server,
restart it with resume, finish; the final console shows what the console of an uninterrupted
run of the same participant shows.

The server runs in its own process (``tests.console.serve_console``: the real server and its
console on the small test study), the headset is the virtual one with a seeded participant,
whose every answer depends only on the trial, so both runs give the same rankings and answers.
While the server is dead the page says so in one banner, with the headset and the timing
marked unknown.
"""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from study.protocol import load_protocol
from study.recording.reader import read_table
from study.sim.headset import HeadsetCore
from study.sim.link import HeadsetOptions, run_headset
from study.sim.participant import SimulatedParticipant, load_model
from tests.console.conftest import LoopThread, machine_load, scaled
from tests.fixtures import reduced_protocol
from tests.sim.test_faults import free_port

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.subprocess]

REPO = Path(__file__).resolve().parents[2]
TOKEN = "token-for-console-tests"
FOLDER = ("consoletest", "P001")
TIMED = ("aborted attempts", "session", "data")
"""Summary facts that differ between runs by nature: the interrupted attempt, the times, the
folder (each run has its own); the block durations are left out too."""


def start_server(root: Path, protocol: Path, port: int, *, resume: bool) -> subprocess.Popen[str]:
    command = [sys.executable, "-m", "tests.console.serve_console", str(root), str(protocol)]
    command += [str(port), TOKEN, *(["--resume"] if resume else [])]
    process = subprocess.Popen(
        command, cwd=REPO, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    assert process.stdout is not None and process.stdout.readline().strip() == "ready"
    return process


def stop_server(process: subprocess.Popen[str]) -> None:
    assert process.stdin is not None
    process.stdin.close()  # the server stops when its input closes
    process.wait(timeout=scaled(30))


def start_headset(loop: LoopThread, protocol: Path, port: int) -> Any:
    core = HeadsetCore(
        SimulatedParticipant.create(load_model(), seed=0, number=1),
        protocol=load_protocol(protocol),
    )
    options = HeadsetOptions(
        url=f"ws://127.0.0.1:{port}/ws/headset",
        token=TOKEN,
        participant_id="P001",
        speed=80.0 / machine_load(),  # the page keeps pace on a busy machine too
        max_reconnect_s=scaled(120),
    )
    return loop.submit(run_headset(core, options))


def picture(page: Any) -> dict[str, Any]:
    """What the final console shows of the session's data, as text."""
    facts = page.locator("#summary-facts dt").all_inner_texts()
    values = page.locator("#summary-facts dd").all_inner_texts()
    summary = {k: v for k, v in zip(facts, values, strict=True) if not k.startswith("block ")}
    steps = page.locator("#phase-steps li")
    return {
        "trial": page.inner_text("#progress-trial"),
        "phase": page.inner_text("#phase-title"),
        "steps": [
            (steps.nth(i).get_attribute("data-step"), steps.nth(i).get_attribute("class"))
            for i in range(steps.count())
        ],
        "summary": {k: v for k, v in summary.items() if k not in TIMED},
        "aborted attempts": int(summary["aborted attempts"]),
        "tau": page.locator("#tau-table tbody tr").all_inner_texts(),
        "ranking": [page.inner_text("#ranking-label"), page.inner_text("#ranking-tau")],
        "ranking rows": page.locator("#ranking-table tbody tr").all_inner_texts(),
        "questionnaire": page.inner_text("#questionnaire-table"),
        "forms": page.inner_text("#forms"),
        "consent": page.inner_text("#consent-state"),
        "log": [
            line
            for line in page.locator("#event-log li[data-kind='progress'] .msg").all_inner_texts()
        ],
    }


def without_interruption(shown: dict[str, Any]) -> dict[str, Any]:
    """The picture without what an interrupted attempt may change: the count of aborted
    attempts, and every tau (the repeated attempt is a new attempt, which the simulated
    participant ranks afresh); each run's taus are checked against its own recording."""
    summary = {k: v for k, v in shown["summary"].items() if not k.startswith("mean τ")}
    kept = {k: v for k, v in shown.items() if k not in ("aborted attempts", "tau", "ranking")}
    return kept | {"summary": summary, "log": [line for line in shown["log"] if "τ" not in line]}


def recorded_mean_taus(trials: list[dict[str, Any]]) -> dict[str, str]:
    """Mean tau per condition of the completed study trials, as the console prints it."""
    taus: dict[str, list[float]] = {}
    for t in trials:
        if t["phase"] == "study" and t["status"] == "completed" and t["tau"] is not None:
            taus.setdefault(t["condition"], []).append(t["tau"])
    return {c: f"{sum(v) / len(v):.3f}" for c, v in taus.items()}


def run_session(tmp_path: Path, page: Any, *, crash: bool, artifacts: Path) -> dict[str, Any]:
    """One participant's session watched in ``page``; with ``crash``, the server is SIGKILLed in
    block 2 and started again with resume. Returns the final :func:`picture`."""
    tmp_path.mkdir()
    protocol = reduced_protocol(tmp_path, trials_per_block=2)
    root, port = tmp_path / "raw", free_port()
    folder = root.joinpath(*FOLDER)
    loop = LoopThread()
    server = start_server(root, protocol, port, resume=False)
    try:
        page.goto(f"http://127.0.0.1:{port}/?token={TOKEN}")
        page.click("#btn-consent")
        headset = start_headset(loop, protocol, port)
        if crash:
            # Block 2's second trial shown (its attempt is on disk before the page hears of it).
            page.wait_for_function(
                "document.querySelector('#progress-trial').textContent === 'trial 6 of 10'"
            )
            server.send_signal(signal.SIGKILL)  # mid-session: the attempt in progress is lost
            server.wait()
            page.wait_for_selector("#offline-banner", state="visible")
            assert page.inner_text("#headset-text") == "headset unknown (server offline)"
            assert page.inner_text("#progress-end") == "expected end unknown (server offline)"
            assert page.inner_text("#progress-elapsed") == "elapsed unknown"
            assert "Resume" in page.inner_text("#offline-banner")
            page.screenshot(path=str(artifacts / "console_server_offline.png"))
            server = start_server(root, protocol, port, resume=True)
            page.wait_for_selector("#offline-banner", state="hidden")
        page.wait_for_function(
            "document.querySelector('#phase-title').textContent === 'Session complete'",
            timeout=scaled(120) * 1000,
        )
        assert headset.result(timeout=scaled(60)).finished == "done"
        shown = picture(page)
        page.reload()  # a console opened now: the same
        page.wait_for_function(
            "document.querySelector('#phase-title').textContent === 'Session complete'"
        )
        assert picture(page) == shown
        if crash:
            page.screenshot(path=str(artifacts / "console_after_resume.png"))
    finally:
        if server.poll() is None:
            stop_server(server)
        loop.close()
    trials = read_table(folder, "trials").to_pylist()
    aborted = sum(t["status"] in ("aborted", "repeated", "skipped") for t in trials)
    assert shown["aborted attempts"] == aborted  # the interrupted attempt is counted, once
    means = recorded_mean_taus(trials)
    assert len(means) == 4, means  # every condition has scored trials
    assert {c: shown["summary"][f"mean τ {c}"] for c in means} == means  # the recorded taus
    return shown


def test_the_console_after_a_crash_and_resume_shows_what_an_uninterrupted_one_shows(
    tmp_path: Path, page: Any, artifacts_dir: Path
) -> None:
    watched = run_session(tmp_path / "whole", page, crash=False, artifacts=artifacts_dir)
    resumed = run_session(tmp_path / "crashed", page, crash=True, artifacts=artifacts_dir)
    assert watched["aborted attempts"] == 0
    assert without_interruption(resumed) == without_interruption(watched)
    assert watched["consent"] == "consent confirmed"
    assert watched["trial"] == "10 of 10 trials done"
    assert watched["summary"]["trials done"] == "8 of 8"
    assert all(state == "done" for _, state in watched["steps"][:-1])
