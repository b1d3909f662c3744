"""The study folder on disk: the marker ``study.json`` (its format, the study's digest,
axes and run ids), the rows ``runs/<run id>.json`` (:func:`read_row`), and
:func:`check_study_folder`, which refuses an output folder a study may not write into.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from ..errors import OutputError
from .spec import Study

__all__ = ["STUDY_MARKER", "ROWS", "read_row", "check_study_folder"]

STUDY_MARKER = "study.json"
"""The file that marks a folder as a study folder (its digest and run ids)."""
_FORMAT = "lagcons-study"
ROWS = "runs"
"""The subfolder of the study folder holding one JSON row per finished run."""


def _row_path(folder: Path, run_id: str) -> Path:
    return folder / ROWS / f"{run_id}.json"


def read_row(folder: Path, run_id: str) -> dict[str, Any] | None:
    """The row of a finished run, or None when there is none (or it is unreadable)."""
    path = _row_path(folder, run_id)
    try:
        row = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return row if isinstance(row, dict) and row.get("run_id") == run_id else None


def check_study_folder(out_dir: str | os.PathLike[str], study: Study, *, force: bool) -> Path:
    """Refuse an output folder a study may not write into; return it absolute.

    Accepted: a new or empty folder, or a study folder of the same study (its
    ``study.json`` digest equal). Refused (:class:`~lagcons.errors.OutputError`)
    unless ``force``: a study folder of another study file (a changed study),
    and a folder holding anything else (then ``force`` writes the study's files
    beside what is there). A file, a link or a path under a file is always refused.
    """
    from .._io import check_file_target

    p = Path(out_dir).absolute()
    if p.is_symlink() or (p.exists() and not p.is_dir()):
        raise OutputError(
            f"{str(p)!r} is not a folder (a file or a link); choose another --out",
            value=str(p),
            valid="a new folder, an empty one, or a study folder",
        )
    check_file_target(p / STUDY_MARKER)  # parents must be folders
    if not p.exists():
        return p
    present = sorted(q.name for q in p.iterdir())
    if not present:
        return p
    marker = p / STUDY_MARKER
    try:
        doc = json.loads(marker.read_text(encoding="utf-8")) if marker.is_file() else None
    except (OSError, ValueError):
        doc = None
    if not isinstance(doc, dict) or doc.get("format") != _FORMAT:
        if force:
            return p
        raise OutputError(
            f"{str(p)!r} holds files that are not a lagcons study ({', '.join(present[:4])}); "
            "choose another --out, or pass --force to write the study beside them",
            value=str(p),
            valid="a new folder, an empty one, or a study folder",
        )
    if doc.get("digest") != study.digest and not force:
        raise OutputError(
            f"{str(p)!r} holds the study {doc.get('name')!r} of another study file (or of a "
            f"changed one, {doc.get('study_file')!r}); choose another --out, or pass --force "
            "to run this study there (rows of runs with the same scenario are kept)",
            value=str(p),
            valid="the same study file, or --force",
        )
    return p


def _marker(study: Study) -> dict[str, Any]:
    return {
        "format": _FORMAT,
        "version": 1,
        "name": study.name,
        "study_file": str(study.path),
        "scenario": str(study.scenario_path),
        "digest": study.digest,
        "axes": {
            "grid": list(study.grid),
            "sample": list(study.sample),
            "repeat": list(study.repeat),
        },
        "runs": [{"run_id": r.run_id, "varied": dict(r.varied)} for r in study.runs],
    }
