"""``python -m legnav_jax.bench NAME [args]``: runs the benchmark module ``bench/NAME.py``.

Each benchmark module has ``main(argv) -> None`` and writes JSON under
``experiments/results/``.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys

import legnav_jax.bench as bench_pkg


def available() -> list[str]:
    """Names of the benchmark modules in this package."""
    return sorted(m.name for m in pkgutil.iter_modules(bench_pkg.__path__) if m.name != "common")


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    names = available()
    if not argv or argv[0] not in names:
        got = f"unknown benchmark {argv[0]!r}; " if argv else ""
        raise SystemExit(f"{got}usage: python -m legnav_jax.bench {{{','.join(names)}}} [options]")
    importlib.import_module(f"legnav_jax.bench.{argv[0]}").main(argv[1:])


if __name__ == "__main__":
    main()
