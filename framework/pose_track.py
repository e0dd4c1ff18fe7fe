"""The vehicle's pose track: poses at any stamp, interpolated (thesis 2.1.2 item 2).

Observations are made commensurate before fusion by registering each one with the vehicle
pose *at its stamp*, never "the latest pose". The track keeps a bounded, strictly increasing
sequence of pose samples and interpolates between them: linear in x and y, the heading along
the shorter arc (:func:`framework.geometry.interpolate_pose`); exact at the samples.

Policy:

- ``add`` accepts only stamps strictly after the last sample. A repeated stamp is rejected as
  ``duplicate``, an older one as ``out_of_order``; both are counted in :attr:`PoseTrack.rejected`
  (and in the shared :class:`~framework.blackboard.DropCounter` when one is given).
- When ``max_samples`` are held the oldest sample is dropped, counted in ``evicted``.
- A stamp outside ``[first, last]`` has no pose (:class:`PoseUnavailable`), except within
  ``max_extrapolation_ns`` of either end, where the end pose is *held* (not extrapolated):
  a static vehicle posts its pose at a lower rate than the sensors sample. With one sample,
  only its stamp (plus that tolerance) is covered.

Storage is Python lists used as a sliding window (amortised O(1) ``add``); lookups are binary
searches (``bisect``), O(log n), except between the two newest samples (where a view's stamp
usually is), which is checked first; ``at_many`` is vectorised over arrays built from the
samples the query spans. The per-sample work on 3x3 covariances (finiteness, interpolation)
is compiled (:mod:`framework.kernels._pose_track`).
"""

from __future__ import annotations

import math
import operator
from bisect import bisect_left
from math import isfinite

import numpy as np

from framework.blackboard import DropCounter
from framework.geometry import Pose2D
from framework.kernels._pose_track import finite_3x3, lerp_3x3
from framework.observations import make_pose

_F64 = np.dtype(np.float64)
_PI = math.pi
_TAU = 2.0 * math.pi  # wrap_angle's 2 pi, the same float
_OUT_BLOCK = 256  # interpolated covariances per preallocated (n, 3, 3) block


class PoseUnavailable(LookupError):
    """No pose at ``stamp_ns``; ``interval`` is the covered ``(first, last)`` (None: empty)."""

    def __init__(self, stamp_ns: int, interval: tuple[int, int] | None, hold_ns: int = 0) -> None:
        self.stamp_ns = stamp_ns
        self.interval = interval
        if interval is None:
            msg = f"no pose at stamp {stamp_ns} ns: the pose track is empty"
        else:
            msg = (
                f"no pose at stamp {stamp_ns} ns: the pose track covers "
                f"[{interval[0]}, {interval[1]}] ns (max_extrapolation_ns={hold_ns})"
            )
        super().__init__(msg)


class PoseTrack:
    """Bounded, append-only pose samples in stamp order, interpolated at any covered stamp.

    ``max_samples``: samples kept (oldest dropped first; 20,000 is 100 s at 200 Hz, far more
    than a view waits for its pose, and bounds the track's memory at about 16 MB).
    ``max_extrapolation_ns``: how far
    before the first / after the last sample the end pose is held. ``drops`` and ``source``:
    where rejected samples are also reported, under ``source``.
    """

    def __init__(
        self,
        max_samples: int = 20_000,
        *,
        max_extrapolation_ns: int = 0,
        drops: DropCounter | None = None,
        source: str = "pose_track",
    ) -> None:
        if max_samples < 1:
            raise ValueError(f"max_samples must be >= 1, got {max_samples}")
        if max_extrapolation_ns < 0:
            raise ValueError(f"max_extrapolation_ns must be >= 0, got {max_extrapolation_ns}")
        self.max_samples = int(max_samples)
        self.max_extrapolation_ns = int(max_extrapolation_ns)
        self.drops = drops
        self.source = source
        self.rejected: dict[str, int] = {"duplicate": 0, "out_of_order": 0}
        self.evicted = 0
        # Python lists from index _lo on (compacted when half dead): per-sample lookups on
        # Python floats cost a few microseconds, numpy scalars several times more
        self._t: list[int] = []
        self._p: list[Pose2D] = []
        self._cov: list[np.ndarray | None] = []
        self._lo = 0
        self._last: int | None = None
        self._memo: tuple[int, tuple[int, int, float]] | None = None
        self._out = np.empty((_OUT_BLOCK, 3, 3))  # interpolated covariances, one slot each
        self._n_out = 0

    # -- adding ---------------------------------------------------------------------------

    def add(self, stamp_ns: int, pose: Pose2D, covariance: np.ndarray | None = None) -> bool:
        """Append a sample; ``False`` (counted) when ``stamp_ns`` is not after the last one."""
        stamp = stamp_ns if stamp_ns.__class__ is int else operator.index(stamp_ns)
        x, y, th = pose.x, pose.y, pose.theta
        if not (isfinite(x) and isfinite(y) and isfinite(th)):
            raise ValueError(f"pose at stamp {stamp} ns is not finite: {pose}")
        cov = covariance
        if cov is not None:
            if cov.__class__ is not np.ndarray or cov.dtype != _F64:
                cov = np.asarray(cov, dtype=np.float64)
            if cov.shape != (3, 3) or not finite_3x3(cov):
                raise ValueError(f"covariance must be a finite 3x3 array, got shape {cov.shape}")
        last = self._last
        if last is not None and stamp <= last:
            reason = "duplicate" if stamp == last else "out_of_order"
            self.rejected[reason] += 1
            if self.drops is not None:
                self.drops.add(self.source, reason)
            return False
        self._memo = None
        if len(self._t) - self._lo == self.max_samples:
            self._lo += 1
            self.evicted += 1
            if self._lo > self.max_samples:
                self._compact()
        self._t.append(stamp)
        self._p.append(pose if pose.__class__ is Pose2D else Pose2D(float(x), float(y), float(th)))
        self._cov.append(cov)
        self._last = stamp
        return True

    def _compact(self) -> None:
        lo = self._lo
        del self._t[:lo], self._p[:lo], self._cov[:lo]
        self._lo = 0

    # -- coverage -------------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self._t) - self._lo

    @property
    def first_stamp(self) -> int | None:
        return self._t[self._lo] if len(self) else None

    @property
    def last_stamp(self) -> int | None:
        return self._last

    @property
    def interval(self) -> tuple[int, int] | None:
        """``(first_stamp, last_stamp)`` in ns, or ``None`` when empty (tolerance excluded)."""
        return (self._t[self._lo], self._t[-1]) if len(self) else None

    def covers(self, stamp_ns: int) -> bool:
        """Whether :meth:`at` gives a pose at ``stamp_ns`` (the hold tolerance included)."""
        if len(self._t) == self._lo:
            return False
        s, h = operator.index(stamp_ns), self.max_extrapolation_ns
        return self._t[self._lo] - h <= s <= self._t[-1] + h

    # -- lookups --------------------------------------------------------------------------

    def _locate(self, stamp_ns: int) -> tuple[int, int, float]:
        """Absolute indices ``(a, b)`` and weight ``w`` of ``stamp``; ``a == b``: exact or held.

        The last answer is remembered until the next ``add``: the runner asks for the pose
        and then the covariance at the same stamp."""
        stamp = stamp_ns if stamp_ns.__class__ is int else operator.index(stamp_ns)
        memo = self._memo
        if memo is not None and memo[0] == stamp:
            return memo[1]
        t, lo = self._t, self._lo
        hi = len(t)
        if hi - lo > 1:
            ta, tb = t[-2], t[-1]
            if ta < stamp < tb:  # between the two newest poses: the common case, no search
                loc = (hi - 2, hi - 1, (stamp - ta) / (tb - ta))
                self._memo = (stamp, loc)
                return loc
        h = self.max_extrapolation_ns
        if hi == lo or not t[lo] - h <= stamp <= t[-1] + h:
            raise PoseUnavailable(stamp, self.interval, h)
        k = bisect_left(t, stamp, lo, hi)
        if k < hi and t[k] == stamp:
            loc = (k, k, 0.0)
        elif k == lo:
            loc = (lo, lo, 0.0)
        elif k == hi:
            loc = (hi - 1, hi - 1, 0.0)
        else:
            ta = t[k - 1]
            loc = (k - 1, k, (stamp - ta) / (t[k] - ta))
        self._memo = (stamp, loc)
        return loc

    def at(self, stamp_ns: int) -> Pose2D:
        """The pose at ``stamp_ns``, interpolated; raises :class:`PoseUnavailable` if uncovered.

        Same values as :func:`framework.geometry.interpolate_pose` of the bracketing samples
        (its arithmetic, inlined: this is called once per sensor view)."""
        a, b, w = self._locate(stamp_ns)
        p = self._p
        pa = p[a]
        if a == b:
            return pa
        pb = p[b]
        ax, ay, ath = pa.x, pa.y, pa.theta
        dth = (pb.theta - ath + _PI) % _TAU - _PI
        th = (ath + w * dth + _PI) % _TAU - _PI
        return make_pose(ax + w * (pb.x - ax), ay + w * (pb.y - ay), th)

    def covariance_at(self, stamp_ns: int) -> np.ndarray | None:
        """The 3x3 covariance at ``stamp_ns``, linearly interpolated; None if a sample has none.

        A new array each call (interpolated ones are views of preallocated blocks, each
        handed out once): ``(1 - w) ca + w cb`` between the bracketing samples."""
        a, b, w = self._locate(stamp_ns)
        ca, cb = self._cov[a], self._cov[b]
        if ca is None or cb is None:
            return None
        if a == b:
            return ca.copy()
        i = self._n_out
        if i == _OUT_BLOCK:
            self._out, i = np.empty((_OUT_BLOCK, 3, 3)), 0
        self._n_out = i + 1
        out = self._out[i]
        lerp_3x3(ca, cb, w, out)
        return out

    def at_many(self, stamps_ns: np.ndarray) -> np.ndarray:
        """Poses ``(n, 3)`` (x m, y m, theta rad) at integer ``stamps_ns`` (n,), vectorised.

        Same values as :meth:`at`; raises :class:`PoseUnavailable` naming the first uncovered stamp.
        """
        s = np.asarray(stamps_ns)
        if s.size and not np.issubdtype(s.dtype, np.integer):
            raise TypeError(f"stamps must be integer nanoseconds, got dtype {s.dtype}")
        s = s.astype(np.int64).reshape(-1)
        if s.size == 0:
            return np.empty((0, 3), dtype=np.float64)
        iv, h = self.interval, self.max_extrapolation_ns
        bad = np.ones(s.shape, bool) if iv is None else (s < iv[0] - h) | (s > iv[1] + h)
        if bad.any():
            raise PoseUnavailable(int(s[np.argmax(bad)]), iv, h)
        # only the samples that bracket the query: O(k + log n), not a copy of the track
        lo, hi = self._lo, len(self._t)
        first = max(bisect_left(self._t, int(s.min()), lo, hi) - 1, lo)
        last = min(bisect_left(self._t, int(s.max()), lo, hi) + 1, hi)
        t = np.array(self._t[first:last], dtype=np.int64)
        p = np.array([(q.x, q.y, q.theta) for q in self._p[first:last]], dtype=np.float64)
        n = len(t)
        k = np.searchsorted(t, s, side="left")
        exact = (k < n) & (t[np.minimum(k, n - 1)] == s)
        a = np.clip(k - 1, 0, n - 1)
        b = np.clip(k, 0, n - 1)
        hold = exact | (k == 0) | (k == n)
        b_end = np.where(k == 0, 0, n - 1)
        idx_hold = np.where(exact, np.minimum(k, n - 1), b_end)
        span = (t[b] - t[a]).astype(np.float64)
        w = np.where(hold, 0.0, (s - t[a]).astype(np.float64) / np.where(hold, 1.0, span))
        pa, pb = p[a], p[b]
        out = np.empty((s.size, 3), dtype=np.float64)
        out[:, :2] = pa[:, :2] + w[:, None] * (pb[:, :2] - pa[:, :2])
        dth = _wrap(pb[:, 2] - pa[:, 2])
        out[:, 2] = _wrap(pa[:, 2] + w * dth)
        out[hold] = p[idx_hold[hold]]
        return out


def _wrap(a: np.ndarray) -> np.ndarray:
    """Vectorised :func:`framework.geometry.wrap_angle`: radians to ``[-pi, pi)``."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi
