"""Decision vectors to waypoints: cartesian, line and spherical encodings (docs/model.md §4)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner._jit_cache import IN_2D, compiled, kernel
from planner.errors import InputError
from planner.scenario import ENCODINGS


@dataclass(frozen=True, eq=False)
class Encoding:
    """Maps ``X (pop, 3n)`` in ``[lower, upper]`` to ``n`` waypoints ``(pop, n, 3)`` in metres."""

    name: str
    lower: np.ndarray
    upper: np.ndarray
    n: int

    def __post_init__(self) -> None:
        # read-only: the box is the problem's (PathProblem.lower is this array), changed in place it would move
        # every decoded waypoint
        for name in ("lower", "upper"):
            a = np.array(getattr(self, name), dtype=np.float64)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def decode(self, X: np.ndarray) -> np.ndarray:
        """Waypoints ``(pop, n, 3)``, m, of decision vectors ``X (pop, 3n)``."""
        raise NotImplementedError

    def encode(self, waypoints: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`decode` for ``(pop, n, 3)`` waypoints (not clipped to the bounds)."""
        raise NotImplementedError


class Cartesian(Encoding):
    """Absolute ``(x, y, z)`` per waypoint inside the map box and ``[min(0, ground), ceiling]``."""

    def decode(self, X):
        return X.reshape(X.shape[0], self.n, 3)

    def encode(self, waypoints):
        return np.asarray(waypoints, dtype=float).reshape(-1, self.n * 3)


@dataclass(frozen=True, eq=False)
class Line(Encoding):
    """Offsets ``(along, cross, up)`` from evenly spaced points on the straight start–goal line.

    Waypoint ``k`` (1-based) sits at fraction ``k / (n + 1)`` of the way from start to goal,
    moved ``along`` the line's horizontal direction (at most 45 % of the spacing, so waypoints
    keep their order), ``cross`` to its left, and ``up``. The origin of the decision space is
    the straight path, the point SCHHO's Eq. 22 and 24 pull toward.
    """

    base: np.ndarray = None  # (n, 3)
    along_dir: np.ndarray = None  # (3,)
    cross_dir: np.ndarray = None  # (3,)
    basis: np.ndarray = field(init=False, repr=False)  # (3, 3): rows along_dir, cross_dir and up

    def __post_init__(self) -> None:
        super().__post_init__()
        # the compiled decode takes C-ordered float64 on trust
        object.__setattr__(self, "base", np.ascontiguousarray(self.base, dtype=np.float64))
        object.__setattr__(self, "basis", np.array([self.along_dir, self.cross_dir, [0.0, 0.0, 1.0]], dtype=np.float64))

    def decode(self, X):
        # compiled: a BLAS product and an addition cost ten times the arithmetic on a planner's batch
        X = np.ascontiguousarray(X, dtype=np.float64)
        W = np.empty((X.shape[0], self.n, 3))
        compiled(line_waypoints)(X, self.basis, self.base, W)
        return W

    def encode(self, waypoints):
        d = np.asarray(waypoints, dtype=float) - self.base
        return np.stack([d @ self.along_dir, d @ self.cross_dir, d[..., 2]], axis=-1).reshape(-1, self.n * 3)


@dataclass(frozen=True, eq=False)
class Spherical(Encoding):
    """SPSO's ``(r, ψ, φ)`` per segment chained from the start (Phung & Ha 2021).

    ``x += r cosψ sinφ``, ``y += r cosψ cosφ``, ``z += r sinψ``; ``φ`` is a bearing from north
    (y) towards east (x), bounded to ``φ0 ± π/4`` around the start–goal bearing ``φ0``.
    """

    start: np.ndarray = None

    def decode(self, X):
        S = X.reshape(X.shape[0], self.n, 3)
        r, psi, phi = S[..., 0], S[..., 1], S[..., 2]
        steps = np.stack([r * np.cos(psi) * np.sin(phi), r * np.cos(psi) * np.cos(phi), r * np.sin(psi)], axis=-1)
        return self.start + np.cumsum(steps, axis=1)

    def encode(self, waypoints):
        W = np.asarray(waypoints, dtype=float)
        prev = np.concatenate([np.broadcast_to(self.start, W[:, :1].shape), W[:, :-1]], axis=1)
        d = W - prev
        r = np.linalg.norm(d, axis=-1)
        psi = np.arcsin(np.divide(d[..., 2], r, out=np.zeros_like(r), where=r > 0))
        phi = np.arctan2(d[..., 0], d[..., 1])
        # arctan2 wraps at ±π; put each bearing back in the window around the start-goal bearing
        centre = 0.5 * (self.lower[2] + self.upper[2])
        phi = centre + (phi - centre + np.pi) % (2 * np.pi) - np.pi
        return np.stack([r, psi, phi], axis=-1).reshape(-1, self.n * 3)


@kernel(f"void({IN_2D}, {IN_2D}, {IN_2D}, float64[:, :, ::1])")
def line_waypoints(X, basis, base, W):
    """:class:`Line`'s waypoints ``W (pop, n, 3)`` of ``X (pop, 3 n)``, m.

    Waypoint ``k`` of path ``p`` is ``base[k] + (along basis[0] + cross basis[1] + up basis[2])``,
    rounded after each operation in that order (no fused multiply-adds), so the compiled and
    the Python function agree and a path's waypoints do not depend on the batch it is in.
    """
    for p in range(X.shape[0]):
        for k in range(base.shape[0]):
            along = X[p, 3 * k]
            cross = X[p, 3 * k + 1]
            up = X[p, 3 * k + 2]
            for d in range(3):
                W[p, k, d] = base[k, d] + (along * basis[0, d] + cross * basis[1, d] + up * basis[2, d])


def make_encoding(scenario, name: str | None = None) -> Encoding:
    """Build the named encoding (default: the scenario's ``[planning].encoding``)."""
    name = scenario.planning.encoding if name is None else name
    if name not in ENCODINGS:
        raise InputError(f"unknown encoding '{name}'; expected one of {', '.join(ENCODINGS)}")
    n = scenario.planning.waypoints
    S, G = scenario.start, scenario.goal
    x0, x1, y0, y1 = scenario.terrain.extent
    ceiling = scenario.limits.ceiling
    z_floor = min(0.0, float(scenario.terrain.elevation.min()))
    if name == "cartesian":
        lo = np.tile([x0, y0, z_floor], n)
        hi = np.tile([x1, y1, ceiling], n)
        return Cartesian(name, lo, hi, n)
    if name == "line":
        frac = np.arange(1, n + 1)[:, None] / (n + 1)
        base = S + frac * (G - S)
        h = np.array([G[0] - S[0], G[1] - S[1], 0.0])
        horizontal = float(np.linalg.norm(h))
        # a goal straight above the start has no horizontal direction: offsets run along x and y
        h = h / horizontal if horizontal > 0 else np.array([1.0, 0.0, 0.0])
        cross = np.array([-h[1], h[0], 0.0])
        corners = np.array([[x0, y0], [x0, y1], [x1, y0], [x1, y1]]) - S[:2]
        reach = float(np.abs(corners @ cross[:2]).max())
        spacing = (horizontal if horizontal > 0 else scenario.straight_length) / (n + 1)
        along = 0.45 * spacing
        lo = np.tile([-along, -reach, z_floor - max(S[2], G[2])], n)
        hi = np.tile([along, reach, ceiling - min(S[2], G[2])], n)
        return Line(name, lo, hi, n, base, h, cross)
    L0 = scenario.straight_length
    phi0 = float(np.arctan2(G[0] - S[0], G[1] - S[1]))
    lo = np.tile([0.0, -np.pi / 4, phi0 - np.pi / 4], n)
    hi = np.tile([2 * L0 / n, np.pi / 4, phi0 + np.pi / 4], n)
    return Spherical(name, lo, hi, n, S)
