"""``python -m legnav_jax.study NAME``: a study of many evaluations, run as resumable
cells (:mod:`legnav_jax.study`)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from legnav_jax.study import generalise, knobs, system, transfer


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m legnav_jax.study", description=__doc__)
    sub = parser.add_subparsers(dest="study", required=True)
    system.add_parser(sub)
    generalise.add_parser(sub)
    knobs.add_parser(sub)
    transfer.add_parser(sub)
    args = parser.parse_args(argv)
    try:
        commands = {
            "system": system.main,
            "transfer": transfer.main,
            "families": generalise.main,
            "knobs": knobs.main,
        }
        commands[args.study](args)
    except ValueError as e:
        raise SystemExit(f"error: {e}") from e


if __name__ == "__main__":
    main()
