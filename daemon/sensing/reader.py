"""The sweep reader: bins a driver's readings into the five sectors and keeps the latest ``Sweep``.

One task consumes ``driver.readings()`` as fast as they come (the driver's bounded buffer counts
what is dropped if we ever fall behind); a timer marks directions stale when readings stop.
Nothing here raises out of ``run()``: bad readings are counted, and a driver failure restarts
the stream after a short pause.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections import Counter
from collections.abc import Callable
from types import MappingProxyType
from typing import Any

from pathguard.configuration import SECTOR_NAMES, LidarConfig
from pathguard.drivers.base import DriverStatus, LidarDriver, Reading
from pathguard.logs import get_logger
from pathguard.sensing.blocking import Attitude, BlockDebouncer, ground_range_m, is_ground_return
from pathguard.sensing.sweep import Ray, SectorState, SensorHealth, Sweep

AttitudeSource = Callable[[], Attitude | None]
AirspeedSource = Callable[[], float | None]


class _Sector:
    __slots__ = ("azimuth_deg", "caz", "cel", "cos_off_nose", "debouncer", "ground", "half_width", "last_valid_t",
                 "name", "range_m", "rays")

    def __init__(self, name: str, azimuth_deg: float, elevation_deg: float, half_width_deg: float,
                 debounce: int, hysteresis_m: float) -> None:
        self.name = name
        self.caz, self.cel, self.half_width = azimuth_deg, elevation_deg, half_width_deg
        self.cos_off_nose = max(0.0, math.cos(math.radians(azimuth_deg)) * math.cos(math.radians(elevation_deg)))
        self.debouncer = BlockDebouncer(debounce, hysteresis_m)
        self.range_m: float | None = None
        self.azimuth_deg: float | None = None  # of the latest reading, body frame
        self.rays: dict[int, tuple[float, float | None, float]] = {}  # part -> (azimuth, range, t) latest
        self.last_valid_t: float | None = None
        self.ground = False

    def part(self, azimuth_deg: float) -> int:
        """Which third of the window a direction (aim taken off) falls in: -1 left, 0 centre, 1 right."""
        off = (azimuth_deg - self.caz + 180.0) % 360.0 - 180.0
        third = self.half_width / 3.0
        return -1 if off < -third else (1 if off > third else 0)


class SweepReader:
    """``reader.sweep`` is always the newest snapshot; ``await reader.changed()`` waits for the next.

    ``attitude()`` gives height above ground and pitch/roll for the ground-return test (omitted:
    no ground filtering); ``airspeed()`` gives m/s for ``block_mode = 'ttc'`` (omitted or None:
    the fixed ``block_range_m``); ``avoid_distance()`` gives the metres a turn needs now, for
    ``block_mode = 'turn'`` (omitted or None: ``block_range_m``). ``on_update(sweep)`` is called
    synchronously for every new snapshot (for recording and latency measurement; keep it cheap).
    """

    def __init__(self, config: LidarConfig, *, attitude: AttitudeSource | None = None,
                 airspeed: AirspeedSource | None = None, ground_sectors: tuple[str, ...] = ("down",),
                 on_update: Callable[[Sweep], None] | None = None,
                 avoid_distance: Callable[[], float | None] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.config = config
        self.avoid_distance = avoid_distance
        self.attitude = attitude
        self.airspeed = airspeed
        self.ground_sectors = frozenset(ground_sectors)
        self.on_update = on_update
        self.clock = clock
        self.stale_s = config.stale_ms / 1000.0
        self.max_range_m = config.max_range_m
        self._sectors = [
            _Sector(name, config.sectors[name].azimuth_deg, config.sectors[name].elevation_deg,
                    config.sectors[name].half_width_deg, config.debounce_readings, config.clear_hysteresis_m)
            for name in SECTOR_NAMES if name in config.sectors]
        self._by_name = {s.name: s for s in self._sectors}
        self.errors: Counter[str] = Counter()  # reader-side: invalid_range, reader_exception, ...
        self.unbinned = 0  # readings outside every sector (a scanner's sweep between windows)
        self.ground_returns = 0
        self.readings = 0
        self.driver_status = DriverStatus()
        self._seq = 0
        self._dirty_t: float | None = None  # a reading since the snapshot that changed no bit: rebuilt on demand
        self._changed: asyncio.Event | None = None
        self._bits_changed: asyncio.Event | None = None
        self._last_health_key: tuple[object, ...] = ()
        self._prev_unhealthy: tuple[str, ...] = ()
        self.log = get_logger("sensing.sweep")
        self._sweep = self._snapshot(None)
        self._bits_sweep = self._sweep  # the newest snapshot in which a bit or the health changed
        self._blocked_seen: dict[str, float | None] = {}  # sector -> range, blocked since blocked_recently()

    # -- reading side ------------------------------------------------------------------
    @property
    def sweep(self) -> Sweep:
        if self._dirty_t is not None:
            self._sweep = self._snapshot(self._dirty_t)
        return self._sweep

    def sector_for(self, azimuth_deg: float, elevation_deg: float) -> str | None:
        """The sector whose window holds this direction (nearest centre on overlap)."""
        best, best_off = None, math.inf
        for s in self._sectors:
            daz = abs((azimuth_deg - s.caz + 180.0) % 360.0 - 180.0)
            de = abs(elevation_deg - s.cel)
            if daz <= s.half_width and de <= s.half_width:
                off = max(daz, de)
                if off < best_off:
                    best, best_off = s.name, off
        return best

    def threshold_m(self, sector: str) -> float:
        cfg = self.config
        if cfg.block_mode == "turn" and sector == "head" and self.avoid_distance is not None:
            distance = self._call(self.avoid_distance, "avoid_distance_error")
            if distance is not None and math.isfinite(distance):
                return max(cfg.block_range_m, distance)
        if cfg.block_mode == "ttc" and self.airspeed is not None:
            speed = self._call(self.airspeed, "airspeed_error")
            if speed is not None and math.isfinite(speed) and speed > 0:
                return speed * cfg.block_ttc_s * self._by_name[sector].cos_off_nose
        return cfg.block_range_m

    def _call(self, source: Callable[[], object], kind: str) -> Any:
        try:
            return source()
        except Exception:  # vehicle state is best effort; a broken source must not stop sensing
            self.errors[kind] += 1
            return None

    def update(self, reading: Reading) -> bool:
        """Apply one reading; True if it produced a new snapshot."""
        rng = reading.range_m
        if rng is not None:
            if not math.isfinite(rng) or rng < 0:
                self.errors["invalid_range"] += 1
                return False
            if rng > self.max_range_m:
                rng = None  # beyond the rated range: nothing seen within range
        in_pattern = reading.azimuth_deg - reading.aim_deg  # where the pointer's pattern puts it
        name = self.sector_for(in_pattern, reading.elevation_deg)
        if name is None:
            self.unbinned += 1
            return False
        s = self._by_name[name]
        self.readings += 1
        effective = rng
        s.ground = False
        if rng is not None and name in self.ground_sectors and self.attitude is not None:
            att = self._call(self.attitude, "attitude_error")
            if att is not None and is_ground_return(
                    rng, ground_range_m(reading.azimuth_deg, reading.elevation_deg, att)):
                s.ground = True
                self.ground_returns += 1
                effective = None
        bits_changed = s.debouncer.update(effective, self.threshold_m(name))
        was_valid = s.last_valid_t is not None and reading.t_monotonic - s.last_valid_t <= self.stale_s
        s.range_m = rng
        s.azimuth_deg = reading.azimuth_deg
        s.rays[s.part(in_pattern)] = (reading.azimuth_deg, effective, reading.t_monotonic)
        s.last_valid_t = reading.t_monotonic
        if bits_changed or not was_valid or self.on_update is not None:
            self._publish(reading.t_monotonic, True)
        else:
            # Most readings change nothing the decision acts on: at 500 Hz x 5 directions a
            # snapshot each would be the reader's main cost, so it is built when someone reads it.
            self._dirty_t = reading.t_monotonic
            if self._changed is not None:
                self._changed.set()
                self._changed = None
        return True

    def tick(self) -> None:
        """Re-evaluate staleness and sensor health; publishes only if either changed."""
        key = self._health_key(self.clock())
        if key != self._last_health_key:
            self._publish(None, True)

    # -- snapshots ---------------------------------------------------------------------
    def _health_key(self, now: float) -> tuple[object, ...]:
        st = self.driver_status
        stale = tuple(s.last_valid_t is None or now - s.last_valid_t > self.stale_s for s in self._sectors)
        return (st.connected, st.healthy(now, self.stale_s), stale)

    def _snapshot(self, reading_t: float | None) -> Sweep:
        now = self.clock()
        stale_s = self.stale_s
        states = {}
        unhealthy = []
        for s in self._sectors:
            age = math.inf if s.last_valid_t is None else max(0.0, now - s.last_valid_t)
            valid = age <= stale_s
            if not valid:
                unhealthy.append(s.name)
            rays = tuple(Ray(k, az, r) for k, (az, r, t) in sorted(s.rays.items()) if now - t <= stale_s)
            states[s.name] = SectorState(s.name, s.range_m, age, valid, s.debouncer.blocked, s.ground, s.azimuth_deg,
                                         rays)
        st = self.driver_status
        errors = dict(st.errors)
        for kind, n in self.errors.items():
            errors[kind] = errors.get(kind, 0) + n
        health = SensorHealth(connected=st.connected, healthy=st.healthy(now, stale_s),
                              readings_per_s=st.readings_per_s, error_ratio=st.error_ratio,
                              errors=MappingProxyType(errors), dropped=st.dropped,
                              unhealthy_sectors=tuple(unhealthy))
        self._seq += 1
        self._dirty_t = None
        self._last_health_key = self._health_key(now)
        return Sweep(self._seq, now, reading_t, MappingProxyType(states), health)

    def _publish(self, reading_t: float | None, bits_or_health_changed: bool) -> None:
        before = self._bits_sweep
        self._sweep = sweep = self._snapshot(reading_t)
        if self._changed is not None:
            self._changed.set()
            self._changed = None
        if bits_or_health_changed and (sweep.bits != before.bits or sweep.healthy != before.healthy
                                       or sweep.health.unhealthy_sectors != self._prev_unhealthy):
            self._bits_sweep = sweep
            for name, state in sweep.sectors.items():
                if state.blocked:
                    self._note_blocked(name, state.range_m)
            if self._bits_changed is not None:
                self._bits_changed.set()
                self._bits_changed = None
        self._prev_unhealthy = sweep.health.unhealthy_sectors
        if self.on_update is not None:
            self.on_update(sweep)

    def blocked_recently(self) -> dict[str, float | None]:
        """Sectors blocked now or at any moment since the last call, with the nearest range they were
        blocked at: a display redrawn a few times a second still shows a block of a few ms."""
        for name, state in self.sweep.sectors.items():
            if state.blocked:
                self._note_blocked(name, state.range_m)
        seen, self._blocked_seen = self._blocked_seen, {}
        return seen

    def _note_blocked(self, name: str, range_m: float | None) -> None:
        # the nearest range it was blocked at: a block held on after its return has gone keeps its number
        old = self._blocked_seen.get(name)
        self._blocked_seen[name] = range_m if old is None else old if range_m is None else min(old, range_m)

    async def changed(self, after_seq: int | None = None, *, bits_only: bool = False) -> Sweep:
        """The first snapshot newer than ``after_seq`` (default: the current one).

        ``bits_only``: wait until a blocked bit, a sector's health or the sensor's health changes
        (what the decision task acts on) instead of for any new reading.
        """
        seq = self.sweep.seq if after_seq is None else after_seq
        while True:
            if bits_only:
                if self._bits_sweep.seq > seq:
                    return self._bits_sweep  # the snapshot the change happened in: its reading_t is the cause
                if self._bits_changed is None:
                    self._bits_changed = asyncio.Event()
                await self._bits_changed.wait()
                continue
            if self.sweep.seq > seq:
                return self.sweep
            if self._changed is None:
                self._changed = asyncio.Event()
            await self._changed.wait()

    # -- running -----------------------------------------------------------------------
    async def run(self, driver: LidarDriver) -> None:
        """Read ``driver`` until cancelled; never raises because of the sensor."""
        self.driver_status = driver.status
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self._consume(driver), name="sweep-consume")
            tg.create_task(self._tick_forever(), name="sweep-health")

    async def _consume(self, driver: LidarDriver) -> None:
        update = self.update
        while True:
            try:
                async for reading in driver.readings():
                    update(reading)
            except asyncio.CancelledError:
                raise
            except Exception as exc:
                self.errors["reader_exception"] += 1
                self.log.error("sweep_reader_failed", error=repr(exc))
            await asyncio.sleep(0.1)

    async def _tick_forever(self) -> None:
        period = max(0.005, self.stale_s / 4)
        while True:
            await asyncio.sleep(period)
            with contextlib.suppress(Exception):
                self.tick()
