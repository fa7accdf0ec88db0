"""Hand-built frames shared by the analysis tests."""

from __future__ import annotations

import pandas as pd


def questionnaire_block(participant: str, block: int, answers: list[int]) -> pd.DataFrame:
    """One block's raw answers to Q1-Q8 (condition XAI), as the questionnaire table holds them."""
    return pd.DataFrame(
        {
            "participant": participant,
            "block": block,
            "condition": "XAI",
            "xai": True,
            "lidar": False,
            "item": [f"Q{i}" for i in range(1, 9)],
            "answer": answers,
        }
    )
