"""Reading a participant folder back: each table as one validated Arrow table.

A table is one file ``<table>.parquet`` or a folder ``<table>/`` of part files
(docs/data-format.md); both read the same. Files whose names start with ``.``
(the recorder's unfinished temporary files) are ignored, as pyarrow's dataset
reader does by default.
"""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from study.recording.schema import schema, table_file, upgraded, validate_table


def part_files(folder: Path, name: str) -> list[Path]:
    """The parquet files holding table ``name`` in a participant folder, in name order."""
    single = folder / table_file(name)
    parts = sorted(
        p for p in (folder / name).glob("*.parquet") if not p.name.startswith((".", "_"))
    )
    return ([single] if single.is_file() else []) + parts


def read_table(folder: str | Path, name: str) -> pa.Table:
    """Table ``name`` of a participant folder; every file is validated, an absent table is empty.

    Files of an earlier format version read in the current one (:func:`upgraded`): the
    columns added since are null.
    """
    files = part_files(Path(folder), name)
    if not files:
        return schema(name).empty_table()
    tables = []
    for path in files:
        table = pq.read_table(path)
        validate_table(name, table, source=str(path))
        tables.append(upgraded(name, table))
    return pa.concat_tables(tables)
