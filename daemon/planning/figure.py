"""Route pictures like the paper's Figure 5: one panel per algorithm, titled with time and length."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pathguard.planning.flown import FlownPrediction
from pathguard.planning.obstacles import Obstacle
from pathguard.planning.route import PlannedRoute

NAMES = {"random": "Random", "nn": "Nearest Neighbour", "sga": "Genetic Algorithm"}


def draw_routes(path: str | Path, points_xy: np.ndarray, routes: Sequence[PlannedRoute],
                obstacles: Sequence[Obstacle] = (), home: int = 0,
                predicted: Sequence[FlownPrediction | None] = ()) -> None:
    """Write a PNG with the routes side by side (ENU metres; ``home`` marked), each with the track its
    aircraft is predicted to fly (``predicted[i]`` for ``routes[i]``) when given."""
    import matplotlib

    matplotlib.use("Agg")  # files only: no display on a companion computer
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    fig, axes = plt.subplots(1, len(routes), figsize=(4.5 * len(routes), 4.6), squeeze=False)
    flown = list(predicted) + [None] * (len(routes) - len(predicted))
    for ax, route, letter, pred in zip(axes[0], routes, "abcdefgh", flown, strict=False):
        wp = route.waypoints_xy
        ax.plot(wp[:, 0], wp[:, 1], "-", color="tab:blue", lw=1.0, label="tour")
        if pred is not None:
            ax.plot(pred.track_xy[:, 0], pred.track_xy[:, 1], "--", color="tab:green", lw=0.8,
                    label=f"predicted flight {pred.length_m:.0f} m")
            ax.legend(loc="upper right", fontsize=7)
        ax.plot(points_xy[:, 0], points_xy[:, 1], "o", color="black", ms=3)
        ax.plot(points_xy[home, 0], points_xy[home, 1], "s", color="tab:red", ms=7, label="Home")
        for o in obstacles:
            ax.add_patch(Circle((o.x_m, o.y_m), o.radius_m, color="tab:orange", alpha=0.4))
        ax.set_title(f"({letter}) {NAMES.get(route.algorithm, route.algorithm)}\n"
                     f"t = {route.ms / 1e3:.3f} s, l = {route.length_m:.0f} m", fontsize=10)
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
