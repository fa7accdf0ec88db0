"""Crash-safe recording of study sessions: one folder per participant under ``data/raw/<study>/``.

:mod:`study.recording.schema` defines the tables (docs/data-format.md);
:mod:`study.recording.writer` writes them durably as the session happens
(docs/recording.md).
"""
