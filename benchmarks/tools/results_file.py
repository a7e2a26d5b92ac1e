"""One results file per benchmark script: its runs as sections, each replaced by the next run
of the same kind (``key``), the others kept; git keeps what a section said before.

A section starts with the line ``<!-- run: KEY -->``; a file without one is a single run of
key ``default``. Imported by the scripts that have runs of more than one kind (``--method
paper``, ``--window auto``, a run of an earlier revision kept for comparison).
"""

from __future__ import annotations

import re
from pathlib import Path

MARK = "<!-- run: {} -->"
_MARK = re.compile(r"^<!-- run: (.+?) -->$", re.M)


def read_runs(path: Path) -> dict[str, str]:
    """The sections of ``path`` by key, in the file's order."""
    text = Path(path).read_text(encoding="utf-8")
    marks = list(_MARK.finditer(text))
    if not marks:
        return {"default": text}
    ends = [m.start() for m in marks[1:]] + [len(text)]
    return {
        m[1]: text[m.end() : end].strip("\n") + "\n" for m, end in zip(marks, ends, strict=True)
    }


def write_run(path, key: str, text: str) -> Path:
    """Write one run's ``text`` as the section ``key`` of ``path`` (added last if new)."""
    path = Path(path)
    runs = read_runs(path) if path.exists() else {}
    runs[key] = text.strip("\n") + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(f"{MARK.format(k)}\n{v}" for k, v in runs.items()), encoding="utf-8")
    return path
