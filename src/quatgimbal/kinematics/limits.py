"""Joint limits: what ``policy="error"`` raises and what ``policy="clamp"`` reports.

Angles in radians; messages in degrees, naming the joint, the angle needed and the limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ReachabilityError
from .solve import LIMIT_TOL

POLICIES = ("error", "clamp")


def _deg(x: float) -> str:
    return f"{math.degrees(x):.2f}°"


@dataclass(frozen=True)
class ClampReport:
    """What ``policy="clamp"`` changed. Angles in radians.

    ``names``, ``needed``, ``limit``, ``count`` have one entry per joint that was clamped
    at least once: the joint name, the angle that was needed (the worst over the batch),
    the limit it was clamped to, and how many samples were clamped. ``samples`` is the
    batch size, ``outside_workspace`` the number of samples no joint angles can reach
    (only for axis sets that do not reach every orientation; solved at the nearest edge
    of the workspace). ``mask`` (batch shape + (n,), bool) marks each clamped joint of
    each sample. ``bool(report)`` is True when anything was changed; ``str(report)``
    says what in degrees.
    """

    names: tuple[str, ...] = ()
    needed: tuple[float, ...] = ()
    limit: tuple[float, ...] = ()
    count: tuple[int, ...] = ()
    samples: int = 1
    outside_workspace: int = 0
    mask: np.ndarray | None = field(default=None, compare=False, repr=False)

    def __bool__(self) -> bool:
        return bool(self.names) or self.outside_workspace > 0

    def __str__(self) -> str:
        if not self:
            return "nothing clamped"
        parts = [f"joint {name!r} clamped in {count} of {self.samples} samples "
                 f"(needed {_deg(needed)}, limit {_deg(limit)})"
                 for name, needed, limit, count in zip(self.names, self.needed, self.limit, self.count)]
        if self.outside_workspace:
            parts.append(f"{self.outside_workspace} of {self.samples} samples outside the "
                         f"workspace of the axes (solved at its edge)")
        return "; ".join(parts)


class LimitPolicy:
    """The limit checks of :class:`~.chain.Chain` (a mixin: it uses the chain's limits)."""

    def enforce_limits(self, angles, policy: str = "error"):
        """Check joint angles (..., n) against the limits (no 2π shifting).

        ``policy="error"``: returns ``angles`` (float array) or raises ``ReachabilityError``
        naming the first offending sample and joint. ``"clamp"``: ``(clamped, ClampReport)``.
        """
        self._check_policy(policy)
        angles = self._as_angles(angles)
        flat = np.ascontiguousarray(angles.reshape(-1, self.n).T)
        count = flat.shape[1]
        return self._apply_policy(flat, np.ones(count, bool), np.zeros(count, bool), policy,
                                  "joint angles", None, angles.shape[:-1])

    # ------------------------------------------------------------------ internals: candidates
    # Batches are joint-major: near (n, N), candidates (n, B, N), ok (N,).

    def _nothing_clamped(self) -> ClampReport:
        return ClampReport(samples=1, mask=np.zeros(self.n, bool))

    def _outside(self, angles):
        """(n, N) mask of angles outside the limits (beyond LIMIT_TOL)."""
        return (angles < self._lo[:, None] - LIMIT_TOL) | (angles > self._hi[:, None] + LIMIT_TOL)

    def _apply_policy(self, angles, ok, forced, policy, what, max_jump, batch, inside=False):
        """Raise or clamp joint-major ``angles`` (n, N) (``ok`` False = outside the workspace;
        ``inside``: known to be inside the limits); returns (..., n) angles, with a
        ClampReport for ``policy="clamp"``."""
        shape = batch + (self.n,)
        outside = np.zeros(angles.shape, bool) if inside else self._outside(angles)
        bad = ~ok if inside else outside.any(axis=0) | ~ok
        if policy == "error":
            if bad.any():
                raise ReachabilityError(self._reach_message(angles, outside, ok, forced, bad, what, max_jump))
            return np.ascontiguousarray(angles.T).reshape(shape)
        clamped = np.clip(angles, self._lo[:, None], self._hi[:, None])
        counts = outside.sum(axis=1)
        joints = np.flatnonzero(counts)
        needed, limit = [], []
        for j in joints:
            excess = np.maximum(angles[j] - self._hi[j], self._lo[j] - angles[j])
            worst = int(np.argmax(excess))
            needed.append(float(angles[j, worst]))
            limit.append(float(clamped[j, worst]))
        report = ClampReport(names=tuple(self.names[j] for j in joints), needed=tuple(needed),
                             limit=tuple(limit), count=tuple(int(counts[j]) for j in joints),
                             samples=angles.shape[1], outside_workspace=int(np.count_nonzero(~ok)),
                             mask=np.ascontiguousarray(outside.T).reshape(shape))
        return np.ascontiguousarray(clamped.T).reshape(shape), report

    def _reach_message(self, angles, outside, ok, forced, bad, what, max_jump):
        rows = np.flatnonzero(bad)
        i, total = rows[0], angles.shape[1]
        if not ok[i]:
            return self._workspace_message(rows, total, what)
        where = "" if total == 1 else f"sample {i} of {total} ({len(rows)} out of reach): "
        text = "; ".join(f"joint {self.names[j]!r} needs {_deg(angles[j, i])} but its limits are "
                         f"[{_deg(self._lo[j])}, {_deg(self._hi[j])}]" for j in np.flatnonzero(outside[:, i]))
        if forced[i]:
            text = (f"{where}to stay continuous, {text}; the nearest solution inside the limits is a "
                    f"jump of more than max_jump = {_deg(max_jump)}")
        else:
            text = f"{where}{what} out of reach: {text}"
        return f"{text}. Command a reachable {what}, or pass policy='clamp' to clamp and get a ClampReport"

    def _workspace_message(self, rows, total, what):
        where = "" if total == 1 else f"sample {rows[0]} of {total} ({len(rows)} such): "
        return (f"{where}{what} outside the workspace of the joint axes {self.axes.tolist()} "
                f"({', '.join(map(repr, self.names))}): no joint angles reach it; command another {what}")

    def _singular_message(self, angles, dist, i, tol):
        flat = angles.reshape(-1, self.n)
        pose = ", ".join(f"{name} {_deg(a)}" for name, a in zip(self.names, flat[min(i, len(flat) - 1)]))
        inner = f"inner axis {self.names[-1]!r}" if self.n == 3 else "the pointing direction"
        return (f"joint rates are singular at {pose} (gimbal lock: outer axis {self.names[0]!r} aligned "
                f"with {inner}, singularity_distance {float(dist.reshape(-1)[i]):.3g} < {tol:g}); "
                f"slow down near the singularity or pass least_squares=True for a damped answer")

    @staticmethod
    def _check_policy(policy):
        if policy not in POLICIES:
            raise ValueError(f"policy: expected one of {', '.join(map(repr, POLICIES))}, got {policy!r}")
