"""Draws generated scenes with the inflated free space: ``python experiments/plot_scenes.py``.

Writes a PNG grid of layouts (boxes in black, the robot's free space shaded, one goal's
geodesic field as contours) to ``--out``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from legnav_jax import episode_plot, robots  # noqa: E402
from legnav_jax.scenes import geodesic, grid, layout  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, nargs="+", default=list(range(9)))
    parser.add_argument("--robot", default="spot")
    parser.add_argument("--out", type=Path, default=Path("experiments/results/scenes.png"))
    args = parser.parse_args()
    robot = robots.load(args.robot)
    cols = 3
    rows = -(-len(args.seeds) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 4 * rows), squeeze=False)
    size = grid.MAX_EXTENT
    for ax, seed in zip(axes.flat, args.seeds, strict=False):
        lay = layout.generate(seed)
        free = grid.inflated_free(lay.boxes, lay.extent, robot.footprint.inscribed_radius)
        ax.imshow(free, origin="lower", extent=(0, size, 0, size), cmap="Greens", alpha=0.4)
        cells = np.argwhere(free)
        goal = (cells[len(cells) // 2][::-1] + 0.5) * grid.RESOLUTION
        field = geodesic.distance_field(free, goal, grid.RESOLUTION)
        masked = np.ma.masked_where(~free, field)
        x, y = grid.cell_centres()
        ax.contour(x, y, masked, levels=np.arange(0.5, 30, 1.0), linewidths=0.5)
        ax.plot(*goal, "r*")
        episode_plot.draw_obstacles(ax, lay.boxes, color="k")
        width, depth = lay.extent
        ax.set_title(f"seed {seed}: {lay.num_boxes} boxes, {width:.2f} x {depth:.2f} m")
        ax.set_xlim(0, size)
        ax.set_ylim(0, size)
        ax.set_aspect("equal")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
