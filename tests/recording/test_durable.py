"""The durable primitives' JSON values: what the event log, session.json and the console send."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from study.recording.durable import json_safe, to_json_line


def test_json_safe_turns_non_finite_floats_into_null_and_numpy_into_python() -> None:
    value = json_safe(
        {
            "tau": math.nan,
            "g": np.array([1.0, np.inf]),
            "n": np.int64(3),
            "x": np.float32(0.5),
            "ok": (1.5, True),
            7: {"nested": -math.inf},
        }
    )
    assert value == {"tau": None, "g": [1.0, None], "n": 3, "x": 0.5, "ok": [1.5, True],
                     "7": {"nested": None}}  # fmt: skip
    assert type(value["n"]) is int and type(value["x"]) is float
    json.dumps(value, allow_nan=False)


def test_a_json_line_refuses_nan_that_was_not_cleaned() -> None:
    assert to_json_line(json_safe({"tau": math.nan})) == b'{"tau":null}\n'
    with pytest.raises(ValueError, match="JSON"):
        to_json_line({"tau": math.nan})
