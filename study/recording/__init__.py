"""Crash-safe recording of study sessions: one folder per participant under ``data/raw/<study>/``.

:mod:`study.recording.schema` defines the tables (docs/data-format.md);
:mod:`study.recording.writer` writes them durably as the session happens, with
its event log (:mod:`~study.recording.events`), folders
(:mod:`~study.recording.folders`) and resume point (:mod:`~study.recording.resume`)
(docs/recording.md).
"""
