"""``xvr analyze``'s tables and sentences on the shared synthetic study, pinned file by file.

The files under ``golden/synthetic/`` were written by ``xvr analyze --no-report`` on the
synthetic study of ``conftest.py`` (8 participants, seed 11, the shipped scenarios) before
``analysis/outputs.py`` and ``analysis/pipeline.py`` were split into smaller modules; the
test keeps every number and sentence the same across such refactors. A change that is
meant to alter the output rewrites them: ``.venv/bin/python tests/analysis/test_golden.py``
(then read the diff before committing it).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd
import pytest

from study.cli import main

GOLDEN = Path(__file__).parent / "golden" / "synthetic"
UNPINNED = ("trial_scores.csv", "freeform.csv")
"""Per-trial and free-text dumps: large, and every pinned table is computed from them."""


def _write(study: Path, out: Path) -> None:
    assert main(["analyze", str(study), "--out", str(out), "--quiet", "--no-report"]) == 0


@pytest.mark.slow
def test_tables_and_sentences_are_those_pinned(synthetic_study: Path, tmp_path: Path) -> None:
    _write(synthetic_study, tmp_path)
    pinned = sorted(p.name for p in GOLDEN.iterdir())
    written = sorted(
        p.name for p in tmp_path.iterdir() if p.suffix in (".csv", ".md") and p.name not in UNPINNED
    )
    assert written == pinned
    for name in pinned:
        if name.endswith(".csv"):
            pd.testing.assert_frame_equal(
                pd.read_csv(tmp_path / name),
                pd.read_csv(GOLDEN / name),
                check_exact=False,
                rtol=1e-9,
                obj=name,
            )
        else:
            assert (tmp_path / name).read_text(encoding="utf-8") == (GOLDEN / name).read_text(
                encoding="utf-8"
            ), name


def _regenerate() -> None:
    import tempfile

    from analysis.synthetic import write_synthetic_study
    from study.design.archive import file_hash
    from study.design.scenario_file import DEFAULT_SCENARIOS_PATH, load_scenarios

    with tempfile.TemporaryDirectory() as folder:
        study = write_synthetic_study(
            Path(folder) / "raw",
            8,
            seed=11,
            scenarios=load_scenarios(),
            scenario_set_hash=file_hash(DEFAULT_SCENARIOS_PATH),
        )
        out = Path(folder) / "out"
        _write(study, out)
        for old in GOLDEN.iterdir():
            old.unlink()
        for path in sorted(out.iterdir()):
            if path.suffix in (".csv", ".md") and path.name not in UNPINNED:
                (GOLDEN / path.name).write_bytes(path.read_bytes())


if __name__ == "__main__":
    _regenerate()
    sys.exit(0)
