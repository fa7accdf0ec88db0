"""The sample description (N, gender, age, experience) and the freeform answers.

Fields come from the protocol's ``demographics``: integer fields are summarised
by M and SD, choice fields by counts.
"""

from __future__ import annotations

import pandas as pd

from study.protocol import DemographicField


def demographics_summary(
    demographics: pd.DataFrame, fields: tuple[DemographicField, ...], participants: list[str]
) -> pd.DataFrame:
    """One row per statistic: field, label, statistic (N, M, SD or a choice), value.

    Only ``participants`` (the analysed sample) are described.
    """
    data = demographics[demographics["participant"].isin(participants)]
    rows: list[dict[str, object]] = [
        {
            "field": "participants",
            "label": "Participants",
            "statistic": "N",
            "value": len(participants),
        }
    ]
    for f in fields:
        answers = data[data["field"] == f.id]
        if f.type == "integer":
            numbers = answers["number"].astype(float)
            rows += [
                {
                    "field": f.id,
                    "label": f.label,
                    "statistic": "n",
                    "value": int(numbers.notna().sum()),
                },
                {"field": f.id, "label": f.label, "statistic": "M", "value": float(numbers.mean())},
                {"field": f.id, "label": f.label, "statistic": "SD", "value": float(numbers.std())},
            ]
        elif f.type == "choice":
            counts = answers["value"].value_counts()
            for choice in f.choices or ():
                rows.append(
                    {
                        "field": f.id,
                        "label": f.label,
                        "statistic": choice,
                        "value": int(counts.get(choice, 0)),
                    }
                )
            for other in sorted(set(counts.index) - set(f.choices or ())):
                rows.append(
                    {
                        "field": f.id,
                        "label": f.label,
                        "statistic": other,
                        "value": int(counts[other]),
                    }
                )
    return pd.DataFrame(rows, columns=["field", "label", "statistic", "value"])


def freeform_answers(freeform: pd.DataFrame, participants: list[str]) -> pd.DataFrame:
    """All freeform answers of ``participants``, one row each, sorted for coding."""
    data = freeform[freeform["participant"].isin(participants)]
    columns = ["question", "text", "participant", "answer"]
    return data.sort_values(["question", "participant"])[columns].reset_index(drop=True)
