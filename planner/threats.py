"""Radar threats: hemispheres on the ground and infinite no-fly cylinders (docs/model.md §3)."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from planner.errors import InputError

SHAPES = ("hemisphere", "cylinder")


def finite_real(v) -> float | None:
    """``v`` as a float when it is a finite real number (numpy's included, bool not), else None."""
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
        return None
    return float(v)


@dataclass(frozen=True)
class Threat:
    """One threat zone.

    Attributes
    ----------
    center : tuple of float
        ``(x, y, z)``, m. For a hemisphere the dome stands on ``z``; a cylinder ignores ``z``.
    radius : float
        m.
    index : float
        Threat index ``Q`` weighting it in the cost (dimensionless, default 1).
    shape : str
        ``"hemisphere"`` (inside when ``|p - c| < R`` and ``z >= c_z``) or ``"cylinder"``
        (inside when the horizontal distance to the axis is ``< R``, at any height).
    """

    center: tuple[float, float, float]
    radius: float
    index: float = 1.0
    shape: str = "hemisphere"

    def __post_init__(self) -> None:
        # the scenario file's checks, for a threat built in code
        try:
            center = tuple(float(c) for c in self.center)
        except (TypeError, ValueError):
            center = ()
        if len(center) != 3 or not all(math.isfinite(c) for c in center):
            raise InputError(f"Threat.center must be three finite numbers (x, y, z) in m, got {self.center!r}")
        object.__setattr__(self, "center", center)
        for name in ("radius", "index"):
            v = finite_real(getattr(self, name))
            if v is None or not v > 0:
                raise InputError(f"Threat.{name} must be a finite number above 0, got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        if self.shape not in SHAPES:
            raise InputError(f"Threat.shape must be one of {', '.join(SHAPES)}, got {self.shape!r}")

    def describe(self) -> str:
        x, y, z = self.center
        return f"{self.shape} r={self.radius:g} m at ({x:.0f}, {y:.0f}, {z:.0f})"

    def distance(self, points) -> np.ndarray:
        """Distance of each point ``(..., 3)`` outside the zone (negative inside), m; shape ``(...)``.

        Horizontal to a cylinder's wall. To a dome's surface at or above its base, and below the
        base to the base disc (the dome's nearest part to a point under it), so a track that
        passes beneath a raised dome has its true distance, not none.
        """
        p = np.asarray(points, dtype=float)
        d = p - np.asarray(self.center)
        horizontal = np.hypot(d[..., 0], d[..., 1])
        if self.shape == "cylinder":
            return horizontal - self.radius
        above = np.linalg.norm(d, axis=-1) - self.radius
        below = np.hypot(np.maximum(horizontal - self.radius, 0.0), -d[..., 2])
        return np.where(d[..., 2] >= 0, above, below)

    def contains(self, points) -> np.ndarray:
        """True for points ``(..., 3)`` strictly inside the zone."""
        p = np.asarray(points, dtype=float)
        d = p - np.asarray(self.center)
        if self.shape == "cylinder":
            return np.hypot(d[..., 0], d[..., 1]) < self.radius
        return (np.linalg.norm(d, axis=-1) < self.radius) & (d[..., 2] >= 0)


@dataclass(frozen=True, eq=False)
class ThreatArrays:
    """The threats as arrays for the vectorised kernels.

    Attributes
    ----------
    center : ndarray, shape (m, 3)
        m.
    radius : ndarray, shape (m,)
        m.
    index : ndarray, shape (m,)
        Threat index ``Q``.
    cylinder : ndarray, shape (m,)
        1 for a cylinder, 0 for a hemisphere (uint8 for numba).
    """

    center: np.ndarray
    radius: np.ndarray
    index: np.ndarray
    cylinder: np.ndarray

    @classmethod
    def of(cls, threats: tuple[Threat, ...]) -> ThreatArrays:
        m = len(threats)
        arrays = (
            np.array([t.center for t in threats], dtype=float).reshape(m, 3),
            np.array([t.radius for t in threats], dtype=float).reshape(m),
            np.array([t.index for t in threats], dtype=float).reshape(m),
            np.array([t.shape == "cylinder" for t in threats], dtype=np.uint8).reshape(m),
        )
        for a in arrays:
            a.setflags(write=False)  # a frozen scenario's threats, as its start and goal
        return cls(*arrays)
