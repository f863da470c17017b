"""``curriculum.jsonl``: one JSON line per curriculum update record, appended and synced.

Records are strict JSON (an infinite value, convexity inf, as the string "inf"). A resumed run
truncates the file to the records its checkpoint had written (`Curriculum.records`) before it
appends again, so the log of a killed and resumed run is the same, line for line, as an
uninterrupted one.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from marl_evo.plain_json import json_restore, json_safe

__all__ = ["LOG_NAME", "CurriculumLog", "read_log"]

LOG_NAME = "curriculum.jsonl"


class CurriculumLog:
    """Appends records to ``path`` (a run folder's ``curriculum.jsonl``)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def append(self, record: dict[str, Any] | None) -> None:
        if record is None:
            return

        self.path.parent.mkdir(parents=True, exist_ok=True)
        line = json.dumps(json_safe(record), separators=(",", ":"), allow_nan=False)
        with self.path.open("a", encoding="utf-8") as fh:
            fh.write(line + "\n")
            fh.flush()
            os.fsync(fh.fileno())

    def truncate(self, records: int) -> None:
        """Keep the first ``records`` lines (and drop a torn last line)."""
        if not self.path.exists():
            return
        lines = self.path.read_bytes().split(b"\n")
        complete = lines[:-1]  # the part after the last newline is torn or empty
        if len(complete) < records:
            raise ValueError(f"{self.path} holds {len(complete)} records, the checkpoint expects {records}")
        self.path.write_bytes(b"".join(line + b"\n" for line in complete[:records]))


def read_log(path: str | Path) -> list[dict[str, Any]]:
    """Every record of a ``curriculum.jsonl`` (or of the one in a run folder), infinities restored."""
    path = Path(path)
    if path.is_dir():
        path = path / LOG_NAME
    if not path.is_file():
        raise ValueError(f"curriculum log not found: {path} (written by curriculum training)")
    out = []
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.strip():
            try:
                out.append(json_restore(json.loads(line)))
            except json.JSONDecodeError:
                continue  # a torn last line of a killed run
    return out
