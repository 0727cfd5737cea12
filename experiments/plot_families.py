"""Draws example layouts of every family: ``python experiments/plot_families.py``.

Writes a PNG grid (one row per family of :mod:`legnav_jax.scenes.families`, ``--examples``
train-split layouts each): obstacles drawn as the simulators see them (turned boxes,
cylinders), the free space of ``--robot`` (its inscribed radius) shaded.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from legnav_jax import robots  # noqa: E402
from legnav_jax.episode_plot import draw_obstacles  # noqa: E402
from legnav_jax.scenes import families, grid  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--families", nargs="+", default=list(families.FAMILIES))
    parser.add_argument("--examples", type=int, default=3)
    parser.add_argument("--robot", default="spot")
    parser.add_argument(
        "--out", type=Path, default=Path("experiments/results/families/families.png")
    )
    args = parser.parse_args()
    radius = robots.load(args.robot).footprint.inscribed_radius
    rows, cols = len(args.families), args.examples
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.4 * rows), squeeze=False)
    size = grid.MAX_EXTENT
    for name, line in zip(args.families, axes, strict=True):
        for k, ax in enumerate(line):
            lay = families.generate(name, families.family_seed(name, "train", k))
            free = grid.inflated_free(lay.boxes, lay.extent, radius)
            ax.imshow(free, origin="lower", extent=(0, size, 0, size), cmap="Greens", alpha=0.35)
            draw_obstacles(ax, lay.boxes, color="0.2")
            width, depth = lay.extent
            ax.set_title(
                f"{name} #{k}: {lay.num_boxes} rows, {width:.1f} x {depth:.1f} m", fontsize=9
            )
            ax.set_xlim(0, size)
            ax.set_ylim(0, size)
            ax.set_aspect("equal")
            ax.tick_params(labelsize=7)
    fig.suptitle(f"layout families (green: free space of {args.robot}, r = {radius} m)")
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.5 / fig.get_figheight()))  # room for the title
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
