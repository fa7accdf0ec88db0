"""The scenario file: lossless round trip, JSON Schema, and clear errors for damaged files."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest

from study.design.errors import ScenarioFileError
from study.design.scenario_file import (
    SCHEMA_PATH,
    load_scenarios,
    scenario_set_to_dict,
    write_scenarios,
)
from tests.design.conftest import synthetic_set


@pytest.fixture
def written(tmp_path: Path) -> Path:
    path = tmp_path / "scenarios.json"
    write_scenarios(synthetic_set(per_set=2), path)
    return path


def edit(path: Path, change) -> Path:  # type: ignore[no-untyped-def]
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))
    return path


def test_round_trip_is_lossless(written: Path) -> None:
    original = synthetic_set(per_set=2)
    loaded = load_scenarios(written)
    assert loaded == original
    assert loaded.sets == original.sets
    assert scenario_set_to_dict(loaded) == json.loads(written.read_text())


def test_the_file_validates_against_its_published_schema(written: Path) -> None:
    schema = json.loads(SCHEMA_PATH.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(json.loads(written.read_text()), schema)


def test_write_leaves_no_temporary_file(written: Path) -> None:
    assert sorted(p.name for p in written.parent.iterdir()) == ["scenarios.json"]


def test_missing_file_says_how_to_make_one(tmp_path: Path) -> None:
    with pytest.raises(ScenarioFileError, match="not found; generate one with `xvr design"):
        load_scenarios(tmp_path / "nope.json")


def test_invalid_json(tmp_path: Path) -> None:
    path = tmp_path / "bad.json"
    path.write_text("{")
    with pytest.raises(ScenarioFileError, match="not valid JSON"):
        load_scenarios(path)


def test_other_schema_version(written: Path) -> None:
    edit(written, lambda d: d.update(schema_version=2))
    with pytest.raises(ScenarioFileError, match="schema_version 2; this software reads version 1"):
        load_scenarios(written)


def test_schema_violation_names_the_place(written: Path) -> None:
    edit(written, lambda d: d["scenarios"][3].pop("observer"))
    with pytest.raises(ScenarioFileError, match="at 'scenarios/3': 'observer' is a required"):
        load_scenarios(written)


def test_importance_must_name_the_obstacles(written: Path) -> None:
    edit(written, lambda d: d["scenarios"][0]["expected"]["importance"].update(o9=0.5))
    with pytest.raises(ScenarioFileError, match=r"expected\.importance names"):
        load_scenarios(written)


def test_sets_list_must_agree_with_the_scenarios(written: Path) -> None:
    def move(d: dict) -> None:
        d["sets"][0]["scenarios"], d["sets"][1]["scenarios"] = (
            d["sets"][1]["scenarios"], d["sets"][0]["scenarios"],
        )

    edit(written, move)
    with pytest.raises(ScenarioFileError, match="is in set 1 but the 'sets' list puts it in 2"):
        load_scenarios(written)


def test_duplicate_ids(written: Path) -> None:
    edit(written, lambda d: d["scenarios"][3].update(id=d["scenarios"][2]["id"]))
    with pytest.raises(ScenarioFileError, match="duplicate scenario ids"):
        load_scenarios(written)


def test_stability_round_trips_is_validated_and_shown_on_the_sheet(tmp_path: Path) -> None:
    from dataclasses import replace

    from study.design.scenario_file import ScenarioSet
    from study.design.sheet import draw_scenario
    from study.xai.stability import RankingStability, ScenarioStability

    original = synthetic_set(per_set=2)
    stability = ScenarioStability(
        halt=RankingStability(26, 1.0, 1.0, 1.0, 1.0),
        start=RankingStability(6, 4 / 6, 5 / 6, 0.8, 0.4),
    )
    stable = ScenarioSet(
        study=tuple(replace(s, stability=stability) for s in original.study),
        training=original.training,
        seed=0,
        policy_hash=original.policy_hash,
        protocol_hash=original.protocol_hash,
        fov_deg=90.0,
    )
    path = tmp_path / "scenarios.json"
    write_scenarios(stable, path)
    loaded = load_scenarios(path)
    assert loaded == stable and loaded.study[0].stability == stability
    assert loaded.training[0].stability is None
    assert "stability" not in json.loads(path.read_text())["scenarios"][0]  # training: none
    edit(path, lambda d: d["scenarios"][2]["stability"]["halt"].update(ranking_kept=1.5))
    with pytest.raises(ScenarioFileError, match="stability/halt/ranking_kept"):
        load_scenarios(path)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    draw_scenario(ax, stable.study[0], 90.0)
    assert "ranking kept: halt 26/26, start 4/6" in ax.get_title()
    plt.close(fig)
