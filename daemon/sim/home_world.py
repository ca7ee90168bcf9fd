"""A scenario's obstacles placed at the autopilot's Home, wherever that is.

A scenario written as ENU offsets from Home flies the same at SITL's default location or any
other: its offsets are taken from the autopilot's Home once the link reports it, while positions
given as latitude/longitude stay where they are on the Earth. Until Home is known the scenario is
placed at its own ``[home]``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from pathguard.logs import get_logger
from pathguard.sim.scenario import Scenario
from pathguard.sim.world import World

log = get_logger("drivers.home_world")


def place_scenario(scenario: Scenario, home: Any) -> Scenario:
    """``scenario`` with its Home at ``home`` (anything with lat_deg, lon_deg and alt_m or alt_amsl_m)."""
    alt = getattr(home, "alt_m", None)
    alt = getattr(home, "alt_amsl_m", None) if alt is None else alt
    return replace(scenario, home=replace(scenario.home, lat_deg=float(home.lat_deg), lon_deg=float(home.lon_deg),
                                          alt_amsl_m=float(alt if alt is not None else scenario.home.alt_amsl_m)))


class HomeWorld:
    """The ``World`` of ``scenario`` placed at ``home()`` (rebuilt when Home moves); same queries as ``World``."""

    def __init__(self, scenario: Scenario, home: Callable[[], Any]) -> None:
        self.scenario = scenario
        self.home = home
        self._key: tuple[float, float, float] | None = None
        self._home: Any = None
        self._world: World = scenario.make_world()

    @property
    def world(self) -> World:
        home = self.home()
        if home is not None and home != self._home:  # asked for every LIDAR batch: placed again only when Home moves
            self._home = home
            placed = place_scenario(self.scenario, home)
            key = placed.home.as_tuple()
            if key != self._key:
                self._key = key
                self._world = placed.make_world()
                log.info("world_placed", lat_deg=key[0], lon_deg=key[1], alt_amsl_m=key[2],
                         obstacles=len(self._world.obstacles))
        return self._world

    @property
    def placed(self) -> bool:
        """Has the world been placed at the autopilot's Home yet?"""
        return self._key is not None

    @property
    def obstacles(self) -> tuple[Any, ...]:
        return self.world.obstacles

    @property
    def ground(self) -> bool:
        return self.world.ground

    def raycast(self, origin_xyz: Sequence[float], direction_xyz: Sequence[float], max_range_m: float) -> float | None:
        return self.world.raycast(origin_xyz, direction_xyz, max_range_m)

    def raycast_many(self, origins: np.ndarray, directions: np.ndarray, max_range_m: float) -> np.ndarray:
        return self.world.raycast_many(origins, directions, max_range_m)

    def clearance(self, xyz: Sequence[float]) -> float:
        return self.world.clearance(xyz)

    def clearance_many(self, points: np.ndarray) -> np.ndarray:
        return self.world.clearance_many(points)
