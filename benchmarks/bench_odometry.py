"""Benchmark of the encoder feed path (issue 4): wheel-encoder and steering-pot observations
through the blackboard into the ``odometry`` sensor, its poses into the pose track, which is
interpolated at a range view's stamp, with the calls and in the order of
:mod:`framework.runner`.

Workload: ``N_TICKS`` ticks at 50 Hz, each a :class:`SteeringReading` (thesis calibration,
steering swept sinusoidally over +-25 deg) and an :class:`EncoderCounts` sample (512
counts/rev, 1 to 2 m/s, so the 16-bit counter wraps several times) with the same stamp:
two encoder observations per tick, built outside the timed region. Per tick, as the runner
does (``Runner.run``, ``_post_all``, ``_deliver``, ``_accept_pose``, ``_fuse``):

1. ``board.post`` the wheel sample, then the steering reading (the runner's schedule order);
2. ``board.release(now)`` and hand each observation to ``odometry.consume``; the pose it
   posts goes straight to ``PoseTrack.add`` (the runner keeps poses off the blackboard);
3. ``board.release(now)`` again (``_deliver`` releases what consumers posted; here nothing);
4. one range view half a tick earlier: ``track.at`` and ``track.covariance_at`` at its stamp.
   The room pipeline has one view per 15 encoder ticks; one per tick is the conservative case.

The blackboard has the runner's topics (``range``, ``pose``, ``raw`` and the two encoder
topics). Variants:

- ``blackboard + odometry``: steps 1-3, no view: the bar's row. Issue 4 puts "the
  blackboard plus odometry" under the bar and has the pose interpolation's cost printed
  beside it, so interpolation is timed on its own (``pose interpolation``, microseconds per
  view) and in the two mixes below;
- ``+ a view per 15 ticks (room)``: with step 4 at the rate of pipelines/room.yaml;
- ``+ a view every tick``: step 4 at every tick, the conservative case, with ``ratio`` = its
  rate over the baseline's, timed in alternating repetitions in the same process;
- ``+ a view every tick, 02609a1``: the same with the code before issue 4's speed work
  (:mod:`_baseline_odometry_path`); the current path with ``steering_interpolation: hold``
  (the baseline's step; the timed rows run the default, ``mean``) must end with identical
  poses and covariances;
- ``consume only`` / ``blackboard only`` / ``pose_track only``: the pieces on the same data.

Figures: ``observations_per_s`` counts encoder observations (two per tick; the bar is
100,000 of them per second of wall time), ``ticks_per_s`` counts ticks; medians of the
repetitions. ``cpu_share``: CPU time over wall time of the repetitions; well below 1, other
processes had the CPU and the absolute figures are low (the ratio is still fair: both
paths ran interleaved under the same load).

Run alone: ``.venv/bin/python benchmarks/bench_odometry.py``.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _baseline_odometry_path import (  # noqa: E402
    BaselineBlackboard,
    BaselineOdometrySensor,
    BaselinePoseTrack,
)

from framework.blackboard import Blackboard, DropCounter  # noqa: E402
from framework.geometry import Pose2D  # noqa: E402
from framework.pose_track import PoseTrack  # noqa: E402
from framework.sensors import TOPIC_POSE, TOPIC_RANGE, TOPIC_RAW, SensorContext  # noqa: E402
from plugins.encoders.observations import (  # noqa: E402
    TOPIC_STEERING,
    TOPIC_WHEEL,
    EncoderCounts,
    SteeringReading,
)
from plugins.encoders.odometry import OdometryConfig, OdometrySensor  # noqa: E402
from plugins.encoders.steering import PotentiometerCalibration  # noqa: E402
from plugins.encoders.wheel import COUNTER_MODULUS, metres_per_count  # noqa: E402

N_TICKS = 200_000
OBS_PER_TICK = 2
PERIOD_NS = 20_000_000
REPETITIONS = 3
SEED = 1994
WORKLOAD = "encoders/odometry"
BAR_OBS_PER_S = 100_000
TOPICS = (TOPIC_RANGE, TOPIC_POSE, TOPIC_RAW, TOPIC_WHEEL, TOPIC_STEERING)

Stream = list[tuple[SteeringReading, EncoderCounts]]


def make_stream(n: int = N_TICKS, seed: int = SEED) -> Stream:
    """``n`` ticks of (steering reading, wheel counter) with the same stamp."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * (PERIOD_NS * 1e-9)
    speed = 1.5 + 0.5 * np.sin(2 * math.pi * t / 17.0)
    travel = np.cumsum(speed * PERIOD_NS * 1e-9)
    counts = np.floor(travel / metres_per_count(0.20, 512)).astype(np.int64) % COUNTER_MODULUS
    cal = PotentiometerCalibration()
    steer = np.radians(25.0) * np.sin(2 * math.pi * t / 11.0)
    noise = rng.normal(0.0, 2.0 * cal.lsb_v, n)
    sigma = cal.angle_sigma_rad(2.0)
    out = []
    for k in range(n):
        code = cal.adc_code(cal.volts_for_steering(float(steer[k])) + float(noise[k]))
        volts = cal.code_volts(code)
        stamp = k * PERIOD_NS
        reading = SteeringReading(stamp, "steer", code, volts, cal.steering_rad(volts), sigma)
        out.append((reading, EncoderCounts(stamp, "wheel", int(counts[k]), 512)))
    return out


def _odometry(
    cls: type[OdometrySensor] = OdometrySensor, interpolation: str = "mean"
) -> OdometrySensor:
    context = SensorContext(
        world=None,
        true_pose=lambda stamp: Pose2D(0.0, 0.0, 0.0),
        rng=np.random.default_rng(0),
        grid_resolution_m=0.1,
        config_dir=Path("."),
    )
    config = {"name": "odo", "kind": "odometry", "steering_interpolation": interpolation}
    return cls(OdometryConfig.model_validate(config), context)


def _board(cls: type = Blackboard) -> Blackboard:
    board = cls(max_buffer=10_000)
    for topic in TOPICS:
        board.add_topic(topic)
    return board


def _feed(
    stream: Stream,
    board: Blackboard,
    odo: OdometrySensor,
    track: PoseTrack,
    view_every: int | None = 1,
) -> PoseTrack:
    """The runner's calls for each tick (module docstring), on the given components; a range
    view is registered every ``view_every`` ticks (None: none)."""
    post, release, consume = board.post, board.release, odo.consume
    add, at, covariance_at = track.add, track.at, track.covariance_at
    half = PERIOD_NS // 2
    every = view_every or 0
    for k, (steering, wheel) in enumerate(stream):
        now = wheel.stamp_ns
        post(TOPIC_WHEEL, wheel)
        post(TOPIC_STEERING, steering)
        for topic, obs in release(now):
            for _, pose in consume(topic, obs):
                add(pose.stamp_ns, pose.pose, pose.covariance)  # type: ignore[attr-defined]
        release(now)
        if every and now and k % every == 0:
            at(now - half)
            covariance_at(now - half)
    return track


def _feed_current(stream: Stream) -> PoseTrack:
    return _feed(stream, _board(), _odometry(), PoseTrack(drops=DropCounter()))


def _feed_current_hold(stream: Stream) -> PoseTrack:
    """The current path with the held steering reading, the baseline's step (02609a1 came
    before ``steering_interpolation: mean``): the two must agree exactly."""
    return _feed(stream, _board(), _odometry(interpolation="hold"), PoseTrack(drops=DropCounter()))


def _feed_no_views(stream: Stream) -> PoseTrack:
    """Blackboard + odometry, its poses into the track: the bar's subject."""
    return _feed(stream, _board(), _odometry(), PoseTrack(drops=DropCounter()), None)


def _feed_room_mix(stream: Stream) -> PoseTrack:
    """As in pipelines/room.yaml: one IR view per 15 encoder ticks."""
    return _feed(stream, _board(), _odometry(), PoseTrack(drops=DropCounter()), 15)


def _interpolation_us(stream: Stream) -> float:
    """Median microseconds of ``at`` + ``covariance_at`` at a stamp half a tick before each
    pose still in a full track (the registration cost of one view)."""
    track = _feed_no_views(stream)
    at, covariance_at = track.at, track.covariance_at
    half = PERIOD_NS // 2
    stamps = [w.stamp_ns - half for _, w in stream if track.covers(w.stamp_ns - half)]
    times = []
    for _ in range(REPETITIONS):
        t0 = time.perf_counter()
        for t in stamps:
            at(t)
            covariance_at(t)
        times.append((time.perf_counter() - t0) / len(stamps))
    return float(np.median(times)) * 1e6


def _feed_baseline(stream: Stream) -> PoseTrack:
    board = _board(BaselineBlackboard)
    return _feed(stream, board, _odometry(BaselineOdometrySensor), BaselinePoseTrack())


def _consume(stream: Stream) -> int:
    consume = _odometry().consume
    posted = 0
    for steering, wheel in stream:
        consume(TOPIC_STEERING, steering)
        posted += len(consume(TOPIC_WHEEL, wheel))
    return posted


def _board_only(stream: Stream) -> int:
    board = _board()
    post, release = board.post, board.release
    for steering, wheel in stream:
        now = wheel.stamp_ns
        post(TOPIC_WHEEL, wheel)
        post(TOPIC_STEERING, steering)
        release(now)
        release(now)
    return board.released


def _track_only(stream: Stream) -> int:
    track = PoseTrack(drops=DropCounter())
    add, at, covariance_at = track.add, track.at, track.covariance_at
    cov = np.eye(3)
    half = PERIOD_NS // 2
    for k, (_, wheel) in enumerate(stream):
        now = wheel.stamp_ns
        add(now, Pose2D(0.001 * k, 0.0, 0.0), cov)
        if now:
            at(now - half)
            covariance_at(now - half)
    return len(track)


def _same_track(a: PoseTrack, b: PoseTrack) -> bool:
    """Same samples, poses and covariances (bit for bit) in both tracks."""
    return (
        a._t == b._t
        and a._p == b._p
        and all(
            x is y is None or (x is not None and y is not None and np.array_equal(x, y))
            for x, y in zip(a._cov, b._cov, strict=True)
        )
    )


def _medians(fns: list[Callable[[Stream], object]], stream: Stream) -> list[tuple[float, float]]:
    """Median wall seconds of each function, the repetitions of all of them interleaved, and
    the share of that wall time the process had the CPU (below ~0.95: the machine was busy)."""
    times: list[list[tuple[float, float]]] = [[] for _ in fns]
    for _ in range(REPETITIONS):
        for fn, ts in zip(fns, times, strict=True):
            w0, c0 = time.perf_counter(), time.process_time()
            fn(stream)
            ts.append((time.perf_counter() - w0, time.process_time() - c0))
    out = []
    for ts in times:
        wall = float(np.median([w for w, _ in ts]))
        out.append((wall, sum(c for _, c in ts) / sum(w for w, _ in ts)))
    return out


def _row(variant: str, timing: tuple[float, float], ticks: int, **extra: object) -> dict:
    seconds, cpu_share = timing
    row = {
        "workload": WORKLOAD,
        "variant": variant,
        "observations_per_s": ticks * OBS_PER_TICK / seconds,
        "ticks_per_s": ticks / seconds,
        "us_per_tick": seconds / ticks * 1e6,
        "observations": ticks * OBS_PER_TICK,
        "ticks": ticks,
        "seconds_median": seconds,
        "repetitions": REPETITIONS,
        "cpu_share": cpu_share,
        **extra,
    }
    print(
        f"{WORKLOAD:<18} {variant:<30} {row['observations_per_s']:>9,.0f} encoder obs/s "
        f"{row['ticks_per_s']:>9,.0f} ticks/s ({row['us_per_tick']:.2f} us per tick)"
        + (f"  ratio {extra['ratio']:.2f}" if "ratio" in extra else "")
        + (
            f"  bar {BAR_OBS_PER_S:,}: {'met' if extra['meets_bar'] else 'NOT met'}"
            if "meets_bar" in extra
            else ""
        )
        + (f"  [busy machine: cpu share {cpu_share:.2f}]" if cpu_share < 0.95 else "")
    )
    return row


def run() -> list[dict]:
    """Time each variant; returns the result rows of ``results.json``."""
    stream = make_stream()
    warm = stream[:1000]  # numba compile or cache load, outside the timed region
    if _consume(warm) != len(warm):
        raise AssertionError("the odometry did not post one pose per wheel sample")
    if not _same_track(_feed_current_hold(warm), _feed_baseline(warm)):
        raise AssertionError("the current and the baseline feed paths disagree")
    if not _same_track(_feed_no_views(warm), _feed_current(warm)):
        raise AssertionError("registering views changed the track")
    bar, mix, new, old = _medians(
        [_feed_no_views, _feed_room_mix, _feed_current, _feed_baseline], stream
    )
    n = len(stream)
    rows = [
        _row(
            "blackboard + odometry",
            bar,
            n,
            bar_observations_per_s=BAR_OBS_PER_S,
            meets_bar=n * OBS_PER_TICK / bar[0] >= BAR_OBS_PER_S,
        ),
        _row("+ a view per 15 ticks (room)", mix, n),
        _row("+ a view every tick", new, n, ratio=old[0] / new[0]),
        _row("+ a view every tick, 02609a1", old, n),
    ]
    per_view_us = _interpolation_us(stream)
    print(f"{WORKLOAD:<18} {'pose interpolation':<30} {per_view_us:.2f} us per view")
    rows.append(
        {"workload": WORKLOAD, "variant": "pose interpolation", "us_per_view": per_view_us,
         "views_per_s": 1e6 / per_view_us, "repetitions": REPETITIONS}
    )  # fmt: skip
    pieces = [("consume only", _consume), ("blackboard only", _board_only)]
    pieces.append(("pose_track only", _track_only))
    for (variant, _), timing in zip(pieces, _medians([f for _, f in pieces], stream), strict=True):
        rows.append(_row(variant, timing, n))
    return rows


if __name__ == "__main__":
    run()
