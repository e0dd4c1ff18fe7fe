"""Seeded fault injection through the runner (issue 8 items 1-4): each case injects one kind
of fault from a throwaway sensor plugin, asserts what the runner did and that every drop is
counted exactly once under its reason (the sensor logs what it injected), while a healthy
sensor beside it keeps being fused. The accounting identity is checked by every run (strict,
tests/conftest.py)."""

from __future__ import annotations

import dataclasses
import textwrap
import threading
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pytest
from pydantic import Field

from framework.accounting import AccountingError
from framework.assembly import AssemblyError, assemble
from framework.clock import WallClock
from framework.config.pipeline import load_pipeline
from framework.fusion.base import FusionStep
from framework.geometry import Pose2D
from framework.health import FaultPolicy
from framework.hookspecs import hookimpl
from framework.observations import RangeObservation, RawReading
from framework.plugin_manager import load_plugins
from framework.recording import Recorder
from framework.runner import Runner
from framework.sensor_model_config import SensorModelConfig, build_sensor_model
from framework.sensors import TOPIC_RANGE, TOPIC_RAW, LogicalSensor, SensorConfig
from tests.line_vehicle import LineVehicle

FAULTS = Literal[
    "none", "raise", "silent", "backwards", "duplicate", "future", "zero", "wrong_type",
    "bad_shape", "wrong_source", "float_stamp", "slow", "stuck", "hang", "text_ranges",
    "raw_on_range", "text_raw", "nan_angle", "nan_origin", "nan_range", "init_raise",
    "close_raise",
]  # fmt: skip
RELEASE_HANG = threading.Event()  # a "hang" poll blocks until the test sets it
CLOSED: list[str] = []  # the test_faulty sensors closed, in order


class FaultyConfig(SensorConfig):
    kind: Literal["test_faulty"] = Field(description="One beam ahead, with injected faults.")
    model: SensorModelConfig = Field(description="p(r|d)")
    fault: FAULTS = Field("none", description="The fault to inject.")
    p: float = Field(1.0, ge=0, le=1, description="Probability per poll (seeded).")
    from_s: float = Field(0.0, description="Faults from this time, s.")
    until_s: float = Field(1e9, description="Faults before this time, s.")
    cost_ms: float = Field(0.0, description="Cost a slow poll reports, ms.")


class FaultySensor(LogicalSensor):
    kind = "test_faulty"
    Config = FaultyConfig
    posts = (TOPIC_RANGE, TOPIC_RAW)

    def __init__(self, config: FaultyConfig, context: Any) -> None:
        super().__init__(config, context)
        if config.fault == "init_raise":
            raise RuntimeError("injected fault in the constructor")
        self._model = build_sensor_model(config.model, context.grid_resolution_m)
        self.injected: list[int] = []
        self._cost = 0

    def sensor_model(self) -> Any:
        return self._model

    def close(self) -> None:
        CLOSED.append(self.name)
        if self.config.fault == "close_raise":
            raise OSError("injected fault in close")

    def poll_cost_ns(self) -> int | None:
        return self._cost

    def _view(self, stamp: Any, origins: np.ndarray | None = None) -> RangeObservation:
        o = np.zeros((1, 2)) if origins is None else origins
        return RangeObservation(stamp, self.name, o, np.zeros(1), np.ones(1), np.ones(1, bool))

    def poll(self, stamp_ns: int) -> Any:
        cfg: FaultyConfig = self.config
        in_window = cfg.from_s * 1e9 <= stamp_ns < cfg.until_s * 1e9
        active = in_window and self.context.rng.random() < cfg.p and cfg.fault != "none"
        self._cost = int(cfg.cost_ms * 1e6) if active and cfg.fault == "slow" else 0
        raw = float(stamp_ns % 7919) if not (cfg.fault == "stuck" and in_window) else 42.0
        out: list[Any] = [(TOPIC_RAW, RawReading(stamp_ns, self.name, np.array([raw, 0.0])))]
        if not active:
            return [*out, (TOPIC_RANGE, self._view(stamp_ns))]
        self.injected.append(stamp_ns)
        f, period = cfg.fault, self.period_ns or 0
        if f == "raise":
            raise RuntimeError("injected fault")
        if f == "silent":
            return []
        if f == "hang":
            RELEASE_HANG.wait(timeout=30.0)  # a driver stuck in a read
            return [*out, (TOPIC_RANGE, self._view(stamp_ns))]
        if f == "wrong_type":
            return {"range": self._view(stamp_ns)}
        if f == "text_ranges":  # numbers as text: an object array
            v = self._view(stamp_ns)
            text = np.array(["x"], dtype=object)
            bad = RangeObservation(stamp_ns, self.name, v.origins_m, v.angles_rad, text, v.valid)
            return [*out, (TOPIC_RANGE, bad)]
        if f == "raw_on_range":  # a raw reading posted on the range topic
            return [*out, (TOPIC_RANGE, RawReading(stamp_ns, self.name, np.ones(2)))]
        if f == "text_raw":  # the raw reading's values as text, the view sound
            raw_text = RawReading(stamp_ns, self.name, np.array(["12", "x"]))
            return [(TOPIC_RAW, raw_text), (TOPIC_RANGE, self._view(stamp_ns))]
        if f in ("nan_angle", "nan_origin", "nan_range"):  # one beam of two placed nowhere
            origins, angles, ranges = np.zeros((2, 2)), np.zeros(2), np.ones(2)
            {"nan_angle": angles, "nan_origin": origins[1], "nan_range": ranges}[f][-1] = np.nan
            view = RangeObservation(stamp_ns, self.name, origins, angles, ranges,
                                    np.ones(2, bool))  # fmt: skip
            return [*out, (TOPIC_RANGE, view)]
        stamp = {
            "backwards": stamp_ns - 3 * period // 2, "future": stamp_ns + 10**10, "zero": 0,
            "float_stamp": float(stamp_ns),
        }.get(f, stamp_ns)  # fmt: skip
        view = self._view(stamp, np.zeros((1, 3)) if f == "bad_shape" else None)
        if f == "wrong_source":
            view = RangeObservation(stamp_ns, "someone_else", *(np.zeros((1, 2)), np.zeros(1)))
        if f == "duplicate":
            return [*out, (TOPIC_RANGE, view), (TOPIC_RANGE, view)]
        return [*out, (TOPIC_RANGE, view)]


class FaultPlugin:
    @hookimpl
    def gridfuse_register_sensors(self, registry: Any) -> None:
        registry.add(FaultySensor)

    @hookimpl
    def gridfuse_register_vehicles(self, registry: Any) -> None:
        registry.add(LineVehicle)


PIPELINE = """\
name: faults
grid: {{resolution_m: 0.1, width_cells: 41, height_cells: 41, origin_m: [-2.05, -2.05]}}
vehicle: {{kind: test_line, speed_m_s: 0.5}}
sensors:
  - {{name: pose, kind: true_pose, period_s: 0.05}}
  - {{name: good, kind: test_faulty, period_s: 0.1, phase_s: 0.05, model: {model}}}
  - {{name: f, kind: test_faulty, period_s: 0.1, phase_s: 0.05, model: {model}, {fault}}}
fusion: {{kind: global_grid, rasterizer: {rasterizer}}}
run: {{duration_s: 2.0, seed: {seed}, latency_s: {latency}}}
"""
MODEL = "{kind: histogram, masses: [0.25, 0.5, 0.25]}"


@pytest.fixture(scope="module")
def fault_plugins() -> Any:
    return load_plugins(strict=True, extra=[("faults", FaultPlugin())])


def make_runner(
    plugins: Any, tmp_path: Path, fault: str, *, seed: int = 0, latency: float = 0.0,
    policy: FaultPolicy | None = None, recorder: Recorder | None = None,
    rasterizer: str = "center_point",
) -> Runner:  # fmt: skip
    path = tmp_path / "faults.yaml"
    text = PIPELINE.format(model=MODEL, fault=fault, seed=seed, latency=latency,
                           rasterizer=rasterizer)  # fmt: skip
    path.write_text(textwrap.dedent(text))
    asm = assemble(load_pipeline(path, plugins.registry), plugins.registry, path)
    fused: list[RangeObservation] = []
    integrate = asm.fusion.integrate

    def spy(obs: RangeObservation, pose: Pose2D) -> FusionStep:
        fused.append(obs)
        return integrate(obs, pose)

    asm.fusion.integrate = spy  # type: ignore[method-assign]
    runner = Runner(asm, recorder or Recorder("t", path=None), None, policy)
    runner.fused = fused  # type: ignore[attr-defined]
    return runner


def injected(runner: Runner) -> list[int]:
    return next(s for s in runner.asm.sensors if s.name == "f").injected  # type: ignore[attr-defined]


def fused_from(runner: Runner, name: str) -> list[int]:
    return [o.stamp_ns for o in runner.fused if o.source == name]  # type: ignore[attr-defined]


def assert_good_sensor_ran(runner: Runner) -> None:
    """The healthy sensor is fused at every one of its 20 polls, in stamp order."""
    stamps = fused_from(runner, "good")
    assert len(stamps) == 20
    all_stamps = [o.stamp_ns for o in runner.fused]  # type: ignore[attr-defined]
    assert all_stamps == sorted(all_stamps)


@pytest.mark.parametrize(
    "fault, reason",
    [
        ("backwards", "late"),
        ("duplicate", "duplicate"),
        ("future", "future_stamp"),
        ("zero", "zero_stamp"),
        ("wrong_type", "invalid_observation"),
        ("bad_shape", "invalid_observation"),
        ("wrong_source", "invalid_observation"),
        ("float_stamp", "invalid_value"),
        ("text_ranges", "invalid_observation"),
        ("raw_on_range", "invalid_observation"),
    ],
)
@pytest.mark.parametrize("seed", [0, 1])
def test_each_bad_observation_is_dropped_once_with_its_reason(
    fault_plugins, tmp_path, fault, reason, seed
):
    runner = make_runner(fault_plugins, tmp_path, f"fault: {fault}, p: 0.4, from_s: 0.3", seed=seed)
    s = runner.run()
    n = len(injected(runner))
    assert 0 < n < 17
    assert runner.asm.drops.by_source().get("f") == {reason: n}
    # the faulty view never reaches the grid (a duplicate's first copy does), in stamp order
    assert len(fused_from(runner, "f")) == (20 if fault == "duplicate" else 20 - n)
    assert_good_sensor_ran(runner)
    # each poll makes a raw reading and a view; a duplicate one more, a dict one item in all
    produced = 40 + {"duplicate": n, "wrong_type": -n}.get(fault, 0)
    assert s.accounting["observations"]["f"] == {
        "produced": produced, "delivered": produced - n, "dropped": n, "pending": 0,
    }  # fmt: skip
    assert s.accounting["balanced"]
    if reason.startswith("invalid") or reason.endswith("_stamp"):  # rejected at the boundary
        assert sum(1 for e in s.events if f"sensor 'f': {reason} rejected" in e) == 1
    if fault in ("backwards", "duplicate", "zero", "future"):
        key = {"backwards": "backwards", "duplicate": "repeated"}.get(fault, reason)
        expected = n
        if fault == "backwards":  # older than the newest stamp f posted before it
            newest, expected = 0, 0
            for t in range(50_000_000, 2_000_000_000, 100_000_000):
                stamp = t - 150_000_000 if t in injected(runner) else t
                expected += stamp < newest
                newest = max(newest, stamp)
        assert s.accounting["time_faults"]["f"][key] == expected


def test_a_raw_reading_of_text_is_dropped_and_the_view_beside_it_fused(fault_plugins, tmp_path):
    runner = make_runner(fault_plugins, tmp_path, "fault: text_raw, p: 0.4, from_s: 0.3")
    s = runner.run()
    n = len(injected(runner))
    assert 0 < n < 17
    assert runner.asm.drops.by_source().get("f") == {"invalid_observation": n}
    assert len(fused_from(runner, "f")) == 20
    assert s.accounting["observations"]["f"]["dropped"] == n
    # the printed summary names the sensor that dropped (it summed every source's reasons)
    assert f"\ndrops            f: invalid_observation {n}\n" in s.format()
    assert s.accounting["balanced"]
    assert sum(1 for e in s.events if "sensor 'f': invalid_observation rejected" in e) == 1


@pytest.mark.parametrize(
    "fault, reason",
    [("nan_angle", "invalid_geometry"), ("nan_origin", "invalid_geometry"),
     ("nan_range", "invalid_range")],
)  # fmt: skip
@pytest.mark.parametrize("rasterizer", ["center_point", "exhaustive"])
def test_a_beam_placed_nowhere_is_dropped_and_the_rest_of_its_view_fused_and_recorded(
    fault_plugins, tmp_path, fault, reason, rasterizer
):
    # a beam whose angle or origin is NaN used to stop the run in BeamBatch's check; the
    # recording drew the windows of every beam the sensor called valid, fused or not
    recorder = Recorder("t", path=tmp_path / "f.rrd")
    runner = make_runner(fault_plugins, tmp_path, f"fault: {fault}, p: 0.4, from_s: 0.3",
                         recorder=recorder, rasterizer=rasterizer)  # fmt: skip
    s = runner.run()
    recorder.close()
    assert recorder.write_error is None and (tmp_path / "f.rrd").stat().st_size > 0
    n = len(injected(runner))
    assert 0 < n < 17
    assert runner.asm.drops.by_source().get("f") == {reason: n}
    assert len(fused_from(runner, "f")) == 20  # every view, each without its bad beam
    # one beam a sound view, two (one bad) a faulty one
    assert s.accounting["rays"]["f"] == {"handed": 20 + n, "fused": 20, "dropped": n}
    assert s.accounting["balanced"]
    assert_good_sensor_ran(runner)


def test_a_sensor_whose_constructor_raises_is_named_in_the_assembly_error(fault_plugins, tmp_path):
    with pytest.raises(AssemblyError, match=(
        r"^sensors\.2 \('f', kind 'test_faulty'\): RuntimeError in its plugin: injected "
        "fault in the constructor$")):  # fmt: skip
        make_runner(fault_plugins, tmp_path, "fault: init_raise")


@pytest.mark.parametrize("fault", ["none", "close_raise"])
def test_a_fusion_that_fails_to_build_closes_the_sensors_first(fault_plugins, tmp_path, fault):
    CLOSED.clear()
    with pytest.raises(AssemblyError, match=r"occupied_max_range_m names \[.nope.\]") as err:
        make_runner(fault_plugins, tmp_path, f"fault: {fault}",
                    rasterizer="center_point, occupied_max_range_m: {nope: 1.0}")  # fmt: skip
    assert CLOSED == ["good", "f"]
    # a close that raises too is reported beside the failure, not instead of it
    failed_close = "(closing the sensors failed too: f: OSError: injected fault in close)"
    assert str(err.value).endswith(failed_close) == (fault == "close_raise")


def test_backwards_stamps_within_the_latency_window_are_reordered_not_dropped(
    fault_plugins, tmp_path
):
    fault = "fault: backwards, p: 0.4, from_s: 0.3"
    runner = make_runner(fault_plugins, tmp_path, fault, latency=0.25)
    s = runner.run()
    n = len(injected(runner))
    assert n > 0 and runner.asm.drops.by_source().get("f") is None
    assert runner.board.reordered == n and s.accounting["time_faults"]["f"]["backwards"] == n
    stamps = [o.stamp_ns for o in runner.fused]  # type: ignore[attr-defined]
    assert stamps == sorted(stamps) and len(fused_from(runner, "f")) == 20


@pytest.mark.parametrize("restore_after", [1, 2])
def test_a_silent_sensor_goes_stale_is_left_out_and_is_restored(
    fault_plugins, tmp_path, restore_after
):
    fault = f"fault: silent, from_s: 0.5, until_s: 1.0, health: {{restore_after: {restore_after}}}"
    runner = make_runner(fault_plugins, tmp_path, fault)
    s = runner.run()
    assert injected(runner) == [int(t * 1e9) for t in (0.55, 0.65, 0.75, 0.85, 0.95)]
    stale = [e for e in s.health["events"] if e["sensor"] == "f" and e["kind"] == "stale"]
    restored = [e for e in s.health["events"] if e["sensor"] == "f" and e["kind"] == "restored"]
    # last data at 0.45 s; 3 periods later (0.3 s) the tick at 0.8 s finds it 0.35 s old
    assert [e["stamp_ns"] for e in stale] == [800_000_000]
    assert "newest data 0.350 s old" in stale[0]["message"]
    back = 1_050_000_000 + (restore_after - 1) * 100_000_000
    assert [e["stamp_ns"] for e in restored] == [back]
    # the views before the restoring one are left out of the fusion, counted
    assert runner.asm.drops.by_source().get("f", {}) == (
        {} if restore_after == 1 else {"stale_sensor": 1}
    )
    assert len(fused_from(runner, "f")) == 20 - 5 - (restore_after - 1)
    assert s.health["sensors"]["f"]["stale"] is False and s.health["sensors"]["f"]["restored"] == 1
    assert_good_sensor_ran(runner)


def test_a_stuck_raw_channel_is_flagged_while_moving(fault_plugins, tmp_path):
    fault = "fault: stuck, p: 0.0, from_s: 0.5, health: {stuck_scans: 5}"
    s = make_runner(fault_plugins, tmp_path, fault).run()
    stuck = [e for e in s.health["events"] if e["kind"] == "stuck"]
    # raws at 0.55, 0.65, ... all 42: the fifth equal one is at 0.95 s
    assert [(e["sensor"], e["stamp_ns"]) for e in stuck] == [("f", 950_000_000)]
    assert "channel(s) [0]" in stuck[0]["message"]  # channel 1 never changed: not watched
    assert s.health["sensors"]["f"]["stuck"] == 1


def test_a_raising_sensor_is_reported_once_disabled_after_k_and_the_rest_runs(
    fault_plugins, tmp_path
):
    s = (runner := make_runner(fault_plugins, tmp_path, "fault: raise, from_s: 0.5")).run()
    errors = [e for e in s.health["events"] if e["kind"] == "error"]
    assert len(errors) == 1 and "sensor 'f' (kind test_faulty" in errors[0]["message"]
    assert (
        __name__ in errors[0]["message"] and "RuntimeError: injected fault" in errors[0]["detail"]
    )
    assert "Traceback" in errors[0]["detail"]
    assert injected(runner) == [550_000_000, 650_000_000, 750_000_000]  # then disabled
    assert s.health["sensors"]["f"]["errors"] == 3 and s.health["sensors"]["f"]["disabled"]
    assert len(fused_from(runner, "f")) == 5  # 0.05 .. 0.45 s
    assert_good_sensor_ran(runner)


@pytest.mark.parametrize("seed", [0, 3])
def test_intermittent_failures_are_counted_and_reset_by_a_success(fault_plugins, tmp_path, seed):
    runner = make_runner(fault_plugins, tmp_path, "fault: raise, p: 0.4", seed=seed)
    s = runner.run()
    stamps, got = injected(runner), s.health["sensors"]["f"]
    runs, run = [], 0  # the longest run of consecutive failed polls decides the disabling
    for t in range(50_000_000, 2_000_000_000, 100_000_000):
        run = run + 1 if t in stamps else 0
        runs.append(run)
        if run == 3:
            break
    assert got["errors"] == len(stamps) and bool(got["disabled"]) == (max(runs) >= 3)


def test_a_slow_sensor_is_counted_then_disabled_without_sleeping(fault_plugins, tmp_path):
    fault = "fault: slow, cost_ms: 250, from_s: 1.0"  # budget: its period, 100 ms
    s = (runner := make_runner(fault_plugins, tmp_path, fault)).run()
    assert s.health["sensors"]["f"]["over_budget"] == 3 and s.health["sensors"]["f"]["disabled"]
    assert injected(runner) == [1_050_000_000, 1_150_000_000, 1_250_000_000]
    assert len(fused_from(runner, "f")) == 13  # the slow polls' data is still good
    assert any("poll took 250.000 ms, budget 100.000 ms" in e for e in s.events)
    assert_good_sensor_ran(runner)


def test_a_hanging_poll_holds_the_others_up_by_its_budget_only(fault_plugins, tmp_path):
    """Host-timed budgets (as in a wall-clock run): the poll runs on the sensor's own thread
    and the loop waits for it at most its budget (100 ms); while it hangs the sensor is
    skipped, the healthy sensor is fused at every poll, and nothing of the hung poll reaches
    the grid."""
    RELEASE_HANG.clear()
    policy = FaultPolicy(wall_budget=True)
    runner = make_runner(fault_plugins, tmp_path, "fault: hang, from_s: 1.0, until_s: 1.1",
                         policy=policy)  # fmt: skip
    try:
        s = runner.run()
    finally:
        RELEASE_HANG.set()
    h = s.health["sensors"]["f"]
    assert injected(runner) == [1_050_000_000]
    assert h["over_budget"] == 1 and not h["disabled"]
    assert h.get("busy", 0) >= 1  # its later polls were skipped while the hung one ran
    assert 1_050_000_000 not in fused_from(runner, "f")
    assert fused_from(runner, "f")[:10] == [50_000_000 + k * 100_000_000 for k in range(10)]
    assert_good_sensor_ran(runner)
    assert s.accounting["balanced"]


def test_the_runner_times_polls_with_the_policy_timer(fault_plugins, tmp_path):
    ticks = iter(range(0, 10**12, 60_000_000))  # every timer read 60 ms after the last
    policy = FaultPolicy(timer=lambda: next(ticks), wall_budget=True)
    s = make_runner(fault_plugins, tmp_path, "fault: none", policy=policy).run()
    # 60 ms < the 100 ms budget of f and good; the pose sensor's budget is its 50 ms period
    assert s.health["sensors"]["pose"]["disabled"] and "f" not in str(
        [n for n, h in s.health["sensors"].items() if h.get("over_budget")]
    )


def test_a_host_clock_jump_is_counted_and_the_grid_order_kept(fault_plugins, tmp_path):
    runner = make_runner(fault_plugins, tmp_path, "fault: none")
    host, jumps = [0], [10_000_000_000, -10_000_000_000]  # +10 s at 0.5 s, -10 s at 11 s
    sleeps: list[float] = []

    def fake_time() -> int:
        host[0] += 1_000_000  # 1 ms of work per read
        if jumps and host[0] >= (500_000_000 if len(jumps) == 2 else 11_000_000_000):
            host[0] += jumps.pop(0)
        return host[0]

    def fake_sleep(s: float) -> None:
        sleeps.append(s)
        host[0] += int(s * 1e9)

    runner.clock = WallClock(time_ns=fake_time, sleep=fake_sleep)
    s = runner.run()
    assert runner.clock.jumps == 2 and s.health["clock_jumps"] == 2
    assert sum(1 for e in s.events if "host clock jumped" in e) == 2
    assert max(sleeps) <= 0.05  # no sleep longer than a tick after the jumps
    stamps = [o.stamp_ns for o in runner.fused]  # type: ignore[attr-defined]
    assert stamps == sorted(stamps) and len(stamps) == 40


class SpyRecorder(Recorder):
    def __init__(self) -> None:
        super().__init__("t", path=None)
        self.texts: list[tuple[str, str]] = []
        self.scalars: dict[str, float] = {}

    def log_text(self, level: str, text: str) -> None:
        self.texts.append((level, text))

    def log_scalars(self, values: dict[str, float]) -> None:
        self.scalars.update(values)


def test_the_recording_carries_the_counts_and_the_events(fault_plugins, tmp_path):
    rec = SpyRecorder()
    make_runner(fault_plugins, tmp_path, "fault: wrong_type, p: 0.5", recorder=rec).run()
    assert any(lvl == "WARN" and "invalid_observation rejected" in t for lvl, t in rec.texts)
    assert any("f: first drop for invalid_observation (observations)" in t for _, t in rec.texts)
    accounting = [t for _, t in rec.texts if t.startswith("accounting {")]
    assert len(accounting) == 1 and '"f": {"delivered"' in accounting[0]
    assert rec.scalars["accounting/observations/produced"] == (
        rec.scalars["accounting/observations/delivered"]
        + rec.scalars["accounting/observations/dropped"]
    )


def test_a_stage_that_drops_silently_fails_the_accounting(fault_plugins, tmp_path):
    runner = make_runner(fault_plugins, tmp_path, "fault: none")
    runner.asm.fusion.integrate = lambda obs, pose: FusionStep(0, 0)  # type: ignore[method-assign]
    with pytest.raises(AccountingError, match="rays handed to the fusion"):
        runner.run()
    # not strict: reported loudly (summary, ERROR event), the run completes
    runner = make_runner(
        fault_plugins, tmp_path, "fault: none", policy=FaultPolicy(strict_accounting=False)
    )
    runner.asm.fusion.integrate = lambda obs, pose: FusionStep(0, 0)  # type: ignore[method-assign]
    s = runner.run()
    assert not s.accounting["balanced"] and len(s.accounting["errors"]) == 2
    assert "ACCOUNTING FAILED: f: 20 rays handed" in s.format()


class RaisingHookPlugin:
    @hookimpl
    def gridfuse_register_sensors(self, registry: Any) -> None:
        registry.add(FaultySensor)
        raise ValueError("broken registration")


def test_a_hook_that_raises_is_reported_with_its_name_and_traceback_and_the_rest_loads():
    plugins = load_plugins(extra=[("broken", RaisingHookPlugin())])
    (failure,) = plugins.failures
    assert failure.name == "broken" and failure.error == "ValueError: broken registration"
    assert "Traceback" in failure.traceback and "gridfuse_register_sensors" in failure.traceback
    assert "test_faulty" not in plugins.registry.sensors  # all of its kinds, or none
    assert "ir_pentax" in plugins.registry.sensors and "true_pose" in plugins.registry.sensors


@pytest.mark.parametrize("fault", ["nan_range", "nan_origin", "nan_angle"])
def test_a_strategy_that_does_not_say_which_beams_it_fused_is_still_recorded(
    fault_plugins, tmp_path, fault
):
    # FusionStep.fused None (a strategy written before it): the recording falls back to the
    # beams usable_beams keeps, not the sensor's valid mask
    recorder = Recorder("t", path=tmp_path / "f.rrd")
    runner = make_runner(fault_plugins, tmp_path, f"fault: {fault}, p: 0.4, from_s: 0.3",
                         recorder=recorder, rasterizer="exhaustive")  # fmt: skip
    inner = runner.asm.fusion.integrate
    runner.asm.fusion.integrate = lambda o, p: dataclasses.replace(inner(o, p), fused=None)  # type: ignore[method-assign]
    s = runner.run()
    recorder.close()
    assert recorder.write_error is None and s.accounting["balanced"]
    assert len(fused_from(runner, "f")) == 20  # the spy is inside: every view reached it
