"""Running the repository's shell scripts in tests, as a GPU call runs them."""

from __future__ import annotations

import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def run_bash(
    script: str, *args: object, env: dict[str, str], timeout: float
) -> subprocess.CompletedProcess:
    """``bash <REPO>/script args`` from the repository root with only ``env`` (so that
    nothing of the test's environment leaks in), its output captured as text."""
    return subprocess.run(
        ["bash", str(REPO / script), *map(str, args)],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
