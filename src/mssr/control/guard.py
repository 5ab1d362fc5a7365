"""The sonar guard: the paper's sonar obstacle avoidance for any controller's command.

:class:`SonarGuard` stops forward motion while an obstacle ahead is nearer than
``stop_distance`` and allows it again once it is farther than ``clear_distance``
(hysteresis: no chattering at the threshold); turning on the spot and reversing stay
allowed. No sonar data (before the first sweep, or the sensor board silent) counts as
blocked: the guard fails safe; :attr:`SonarGuard.stops` counts obstacles only.

Units: m, rad, m/s, rad/s; REP-103.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

from mssr._validate import check_nonnegative, check_positive
from mssr.errors import ConfigurationError
from mssr.messages import SonarSweep

if TYPE_CHECKING:
    from mssr.drivers.board.regmap import SonarMount

__all__ = ["SonarGuard"]


class SonarGuard:
    """Stop forward motion near an obstacle ahead, with hysteresis.

    The sonars "ahead" are those whose beam points within ``cone`` rad of forward. An
    obstacle nearer than ``stop_distance`` blocks forward motion until every sonar ahead
    reads farther than ``clear_distance`` (or no echo). ``stop_distance = 0`` disables the
    guard.

    Args:
        stop_distance, clear_distance: m, ``clear_distance >= stop_distance``.
        mounts: the sonars' placement (default: the MSSR's eight,
            :data:`mssr.drivers.board.regmap.SONAR_MOUNTS`, imported only then: importing
            :mod:`mssr.control` loads no driver).
        cone: half-angle of "ahead", rad.
    """

    def __init__(
        self,
        stop_distance: float,
        clear_distance: float,
        *,
        mounts: Sequence[SonarMount] | None = None,
        cone: float = math.pi / 4,
    ) -> None:
        self.stop_distance = check_nonnegative(stop_distance, "stop_distance (m)")
        self.clear_distance = check_nonnegative(clear_distance, "clear_distance (m)")
        if self.clear_distance < self.stop_distance:
            raise ConfigurationError(
                f"clear_distance {clear_distance!r} m must be >= stop_distance "
                f"{stop_distance!r} m"
            )
        c = check_positive(cone, "cone (rad)")
        if mounts is None:
            from mssr.drivers.board.regmap import SONAR_MOUNTS

            mounts = SONAR_MOUNTS
        self.ahead = tuple(m.index for m in mounts if abs(math.remainder(m.yaw, math.tau)) <= c)
        self.blocked = False
        #: times an obstacle ahead blocked forward motion (missing data blocks too, uncounted)
        self.stops = 0
        self._obstacle = False
        #: the nearest range ahead in the last sweep, m (+inf: nothing; NaN: no data)
        self.nearest = math.nan

    @property
    def enabled(self) -> bool:
        """False when ``stop_distance`` is 0."""
        return self.stop_distance > 0

    def update(self, sweep: SonarSweep | None) -> bool:
        """Take a sweep (None: no sonar data); returns whether forward motion is blocked."""
        if not self.enabled:
            self.blocked = False
            return False
        if sweep is None:
            near = math.nan
        else:
            d = sweep.distances
            vals = [d[i] for i in self.ahead if i < len(d) and not math.isnan(d[i])]
            near = min(vals) if vals else math.nan
        self.nearest = near
        if math.isnan(near):
            self.blocked = True  # no data: fail safe (no obstacle seen, not a stop)
            return True
        was = self._obstacle
        if was:
            self._obstacle = near <= self.clear_distance
        else:
            self._obstacle = near < self.stop_distance
        if self._obstacle and not was:
            self.stops += 1
        self.blocked = self._obstacle
        return self.blocked

    def apply(self, v: float, omega: float) -> tuple[float, float]:
        """``(v, omega)`` with forward motion removed while blocked (m/s, rad/s)."""
        if self.blocked and v > 0.0:
            return 0.0, omega
        return v, omega
