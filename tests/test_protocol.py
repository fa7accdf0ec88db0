"""The study protocol loader: the shipped file loads, each bad file names its mistake."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from study.errors import ProtocolError
from study.protocol import DEFAULT_PROTOCOL_PATH, load_protocol


def test_shipped_protocol_holds_the_papers_study():
    p = load_protocol()
    assert [(c.name, c.xai, c.lidar) for c in p.conditions] == [
        ("None", False, False),
        ("XAI", True, False),
        ("Lidar", False, True),
        ("XAI+Lidar", True, True),
    ]
    assert (p.blocks, p.design.trials_per_block, p.design.training_trials) == (4, 12, 2)
    assert p.study_trials == 48
    assert (p.timing.drive_s, p.timing.hold_s, p.timing.policy_hz, p.timing.drive_steps) == (
        3.0,
        1.0,
        10.0,
        30,
    )
    assert (p.lidar.rays, p.lidar.range_m, p.lidar.sectors) == (360, 6.0, 15)
    q = p.questionnaire
    assert q.item_ids == tuple(f"Q{i}" for i in range(1, 9))
    assert q.reverse_coded == ("Q2", "Q4", "Q6")
    assert q.scales[0].items == ("Q1", "Q2", "Q3", "Q4", "Q5", "Q6")
    assert q.scale.reverse(2) == 6 and q.scale.reverse(7) == 1
    assert [f.id for f in p.freeform] == ["FQ1", "FQ2"]
    assert p.content_hash.startswith("sha256:") and p.source == str(DEFAULT_PROTOCOL_PATH)


def test_content_hash_ignores_layout_but_not_content(tmp_path: Path):
    data = yaml.safe_load(DEFAULT_PROTOCOL_PATH.read_text())
    same = tmp_path / "same.yaml"
    same.write_text("# a comment\n" + yaml.safe_dump(data, sort_keys=False))
    assert load_protocol(same).content_hash == load_protocol().content_hash
    data["timing"]["hold_s"] = 1.5
    changed = tmp_path / "changed.yaml"
    changed.write_text(yaml.safe_dump(data))
    assert load_protocol(changed).content_hash != load_protocol().content_hash


def write_variant(tmp_path: Path, mutate) -> Path:
    data = yaml.safe_load(DEFAULT_PROTOCOL_PATH.read_text())
    mutate(data)
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


BAD_FILES = [
    (
        "unknown key",
        lambda d: d["timing"].update(drive_seconds=3),
        "timing.drive_seconds",
        "unknown key",
    ),
    (
        "wrong type",
        lambda d: d["design"].update(trials_per_block="twelve"),
        "design.trials_per_block",
        "expected an integer",
    ),
    (
        "bool as number",
        lambda d: d["timing"].update(hold_s=True),
        "timing.hold_s",
        "expected a number",
    ),
    (
        "missing item",
        lambda d: d["questionnaire"]["items"][2].pop("text"),
        "questionnaire.items[2].text",
        "missing",
    ),
    ("missing section", lambda d: d.pop("reward"), "reward", "missing"),
    (
        "scale without labels",
        lambda d: d["questionnaire"]["scale"].update(labels=[]),
        "questionnaire.scale.labels",
        "labels for both ends",
    ),
    (
        "reverse-coded item that does not exist",
        lambda d: d["questionnaire"].update(reverse_coded=["Q2", "Q9"]),
        "questionnaire.reverse_coded[1]",
        "'Q9' does not exist",
    ),
    (
        "negative duration",
        lambda d: d["timing"].update(drive_s=-3.0),
        "timing.drive_s",
        "positive duration",
    ),
    ("negative hold", lambda d: d["timing"].update(hold_s=-1.0), "timing.hold_s", "zero or more"),
    (
        "scale item that does not exist",
        lambda d: d["questionnaire"]["scales"][0]["items"].append("Q12"),
        "questionnaire.scales[0].items[6]",
        "does not exist",
    ),
    (
        "duplicate condition",
        lambda d: d["conditions"].append(dict(d["conditions"][0])),
        "conditions[4].name",
        "duplicate",
    ),
    (
        "literal out of set",
        lambda d: d["demographics"][0].update(type="date"),
        "demographics[0].type",
        "expected one of",
    ),
    (
        "choice without choices",
        lambda d: d["demographics"][1].pop("choices"),
        "demographics[1].choices",
        "needs choices",
    ),
    (
        "sectors not dividing rays",
        lambda d: d["lidar"].update(sectors=7),
        "lidar.sectors",
        "multiple",
    ),
]


@pytest.mark.parametrize(
    ("case", "mutate", "key_path", "message"), BAD_FILES, ids=[c[0] for c in BAD_FILES]
)
def test_bad_file_raises_one_error_naming_file_key_and_expectation(
    tmp_path, case, mutate, key_path, message
):
    path = write_variant(tmp_path, mutate)
    with pytest.raises(ProtocolError) as info:
        load_protocol(path)
    error = info.value
    assert error.file == str(path)
    assert error.key_path == key_path
    assert message in error.problem
    assert str(path) in str(error) and key_path in str(error)


def test_missing_and_non_mapping_files(tmp_path: Path):
    with pytest.raises(ProtocolError, match="file not found"):
        load_protocol(tmp_path / "nope.yaml")
    listing = tmp_path / "list.yaml"
    listing.write_text("- a\n- b\n")
    with pytest.raises(ProtocolError, match="mapping"):
        load_protocol(listing)
    broken = tmp_path / "broken.yaml"
    broken.write_text("timing: [unclosed\n")
    with pytest.raises(ProtocolError, match="not valid YAML"):
        load_protocol(broken)


def test_loaded_protocol_is_frozen():
    p = load_protocol()
    with pytest.raises(AttributeError):
        p.timing.drive_s = 5.0  # type: ignore[misc]
