"""Route planning: tours over target points (nearest neighbour, SGA with local search).

Public API (``from pathguard.planning import ...``): ``plan_tour``, ``plan_route``,
``PlannedRoute``, ``nearest_neighbour``, ``tour_length``, ``Obstacle``, ``SgaParams``,
``PRESETS``, ``sga_params_from_config``, ``FlownSearch``. See README.md beside this file.
"""

from __future__ import annotations

from pathguard.planning.flown_order import FlownSearch
from pathguard.planning.obstacles import Obstacle
from pathguard.planning.route import ALGORITHMS, PlannedRoute, nearest_neighbour, plan_route, plan_tour, tour_length
from pathguard.planning.sga import DEFAULT, PAPER, PRESETS, SgaParams, sga_params_from_config

__all__ = [
    "ALGORITHMS",
    "DEFAULT",
    "PAPER",
    "PRESETS",
    "FlownSearch",
    "Obstacle",
    "PlannedRoute",
    "SgaParams",
    "nearest_neighbour",
    "plan_route",
    "plan_tour",
    "sga_params_from_config",
    "tour_length",
]
