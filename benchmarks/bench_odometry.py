"""Benchmark of the ``odometry`` logical sensor's consume path (plugins.encoders.odometry).

Workload: ``N_OBS`` wheel-encoder samples at 50 Hz (EncoderCounts, 512 counts/rev, a speed
of 1 to 2 m/s so the 16-bit counter wraps several times) and as many steering readings
(SteeringReading through the thesis calibration, steering swept sinusoidally over +-25 deg),
built outside the timed region. Variants:

- ``consume``: the odometry's ``consume`` alone (steering, then wheel, per tick);
- ``blackboard+consume+pose_track``: per 20 ms tick, post both readings to a
  :class:`framework.blackboard.Blackboard`, ``release`` them, ``consume`` them, post the pose
  the odometry returns, release it, add it to a :class:`framework.pose_track.PoseTrack` and
  interpolate the track at the stamp half a tick earlier (a range view's stamp);
- ``blackboard only`` / ``pose_track only``: the same framework calls without the odometry,
  on the same data, so the rows show where the time goes.

Rates are encoder observations per second of wall time (median of the repetitions). The bar
is 100,000 encoder observations per second for the full path.

Run alone: ``.venv/bin/python benchmarks/bench_odometry.py``.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from framework.blackboard import Blackboard  # noqa: E402
from framework.geometry import Pose2D  # noqa: E402
from framework.observations import PoseObservation  # noqa: E402
from framework.pose_track import PoseTrack  # noqa: E402
from framework.sensors import TOPIC_POSE, SensorContext  # noqa: E402
from plugins.encoders.observations import (  # noqa: E402
    TOPIC_STEERING,
    TOPIC_WHEEL,
    EncoderCounts,
    SteeringReading,
)
from plugins.encoders.odometry import OdometryConfig, OdometrySensor  # noqa: E402
from plugins.encoders.steering import PotentiometerCalibration  # noqa: E402
from plugins.encoders.wheel import COUNTER_MODULUS, metres_per_count  # noqa: E402

N_OBS = 200_000
PERIOD_NS = 20_000_000
REPETITIONS = 3
SEED = 1994
WORKLOAD = "encoders/odometry"
BAR_OBS_PER_S = 100_000


def make_stream(n: int = N_OBS, seed: int = SEED) -> list[tuple[SteeringReading, EncoderCounts]]:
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


def _odometry() -> OdometrySensor:
    context = SensorContext(
        world=None,
        true_pose=lambda stamp: Pose2D(0.0, 0.0, 0.0),
        rng=np.random.default_rng(0),
        grid_resolution_m=0.1,
        config_dir=Path("."),
    )
    return OdometrySensor(
        OdometryConfig.model_validate({"name": "odo", "kind": "odometry"}), context
    )


def _consume(stream: list[tuple[SteeringReading, EncoderCounts]]) -> int:
    consume = _odometry().consume
    posted = 0
    for steering, wheel in stream:
        consume(TOPIC_STEERING, steering)
        posted += len(consume(TOPIC_WHEEL, wheel))
    return posted


def _board() -> Blackboard:
    board = Blackboard(max_buffer=1_000)
    for topic in (TOPIC_WHEEL, TOPIC_STEERING, TOPIC_POSE):
        board.add_topic(topic)
    return board


def _full(stream: list[tuple[SteeringReading, EncoderCounts]]) -> int:
    board, track, odo = _board(), PoseTrack(), _odometry()
    post, release, consume, add, at = board.post, board.release, odo.consume, track.add, track.at
    half = PERIOD_NS // 2
    for steering, wheel in stream:
        stamp = wheel.stamp_ns
        post(TOPIC_STEERING, steering)
        post(TOPIC_WHEEL, wheel)
        for topic, obs in release(stamp):
            for t2, o2 in consume(topic, obs):
                post(t2, o2)
        for _, pose in release(stamp):
            add(pose.stamp_ns, pose.pose, pose.covariance)  # type: ignore[attr-defined]
        if stamp:
            at(stamp - half)
    return len(track)


def _board_only(stream: list[tuple[SteeringReading, EncoderCounts]]) -> int:
    board = _board()
    post, release = board.post, board.release
    cov = np.eye(3)
    for steering, wheel in stream:
        stamp = wheel.stamp_ns
        post(TOPIC_STEERING, steering)
        post(TOPIC_WHEEL, wheel)
        release(stamp)
        post(TOPIC_POSE, PoseObservation(stamp, "odo", Pose2D(0.0, 0.0, 0.0), cov))
        release(stamp)
    return board.released


def _track_only(stream: list[tuple[SteeringReading, EncoderCounts]]) -> int:
    track = PoseTrack()
    add, at = track.add, track.at
    cov = np.eye(3)
    half = PERIOD_NS // 2
    for k, (_, wheel) in enumerate(stream):
        stamp = wheel.stamp_ns
        add(stamp, Pose2D(0.001 * k, 0.0, 0.0), cov)
        if stamp:
            at(stamp - half)
    return len(track)


def _time(fn, stream) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(REPETITIONS):
        t0 = time.perf_counter()
        fn(stream)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def run() -> list[dict]:
    """Time each variant; returns the result rows of ``results.json``."""
    stream = make_stream()
    if _consume(stream[:1000]) != 1000:  # warm-up (numba) and a check: one pose per sample
        raise AssertionError("the odometry did not post one pose per wheel sample")
    variants = [
        ("consume", _consume),
        ("blackboard+consume+pose_track", _full),
        ("blackboard only", _board_only),
        ("pose_track only", _track_only),
    ]
    rows = []
    for variant, fn in variants:
        seconds = _time(fn, stream)
        row = {
            "workload": WORKLOAD,
            "variant": variant,
            "observations_per_s": len(stream) / seconds,
            "us_per_observation": seconds / len(stream) * 1e6,
            "observations": len(stream),
            "seconds_median": seconds,
            "repetitions": REPETITIONS,
            "bar_observations_per_s": BAR_OBS_PER_S,
        }
        rows.append(row)
        print(
            f"{WORKLOAD:<20} {variant:<30} {row['observations_per_s']:>10,.0f} encoder obs/s "
            f"({row['us_per_observation']:.2f} us each)"
        )
    return rows


if __name__ == "__main__":
    run()
