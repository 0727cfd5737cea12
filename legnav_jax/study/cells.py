"""Resumable cells: a cell is one named evaluation whose report is one JSON file.

A cell whose file exists is done and is read, not run again, so a study cut short (a GPU
call's time limit) goes on where it stopped; files are written atomically, so a cell
killed mid-run leaves nothing behind.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

_NAME = re.compile(r"^[A-Za-z0-9_.+-]+$")


def cell_path(folder: Path, name: str) -> Path:
    """Where cell ``name``'s report lives.

    Raises:
      ValueError: a name that is not a plain file name.
    """
    if not _NAME.match(name):
        raise ValueError(f"cell name {name!r} must be letters, digits and _ . + - only")
    return Path(folder) / f"{name}.json"


def write_json(path: Path, report: dict[str, Any]) -> Path:
    """Writes ``report`` to ``path`` atomically (a temporary file, then a rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(report, indent=2))
    tmp.replace(path)
    return path


def run_cell(
    folder: Path,
    name: str,
    run: Callable[[], dict[str, Any]],
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """The report of cell ``name``: read from its file if done, else ``run()`` and
    written."""
    path = cell_path(folder, name)
    if path.exists():
        log(f"{name}: done before ({path})")
        return json.loads(path.read_text())
    log(f"{name}: running")
    report = run()
    write_json(path, report)
    return report


def supersede(folder: Path, name: str) -> Path:
    """Moves cell ``name``'s report into ``folder/superseded/`` (kept, out of the study:
    a later call runs the cell again); a name superseded before gets a numbered copy.

    Returns:
      where the report now is.
    """
    source = cell_path(folder, name)
    dest_dir = Path(folder) / "superseded"
    dest_dir.mkdir(parents=True, exist_ok=True)
    dest, k = dest_dir / source.name, 1
    while dest.exists():
        dest, k = dest_dir / f"{name}.{k}.json", k + 1
    source.replace(dest)
    return dest
