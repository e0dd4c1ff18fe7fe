"""The run loop: sensors scheduled by their period on a clock, observations through the
blackboard in stamp order, registered by the pose at their own stamp, fused, decided and
recorded. See :func:`run_pipeline`."""

from __future__ import annotations

import heapq
import json
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import TextIO

import numpy as np

from framework.accounting import AccountingError, Ledger
from framework.assembly import Assembly
from framework.beam_update import warm_up
from framework.blackboard import Blackboard, DropCounter, DropReason
from framework.boundary import Boundary
from framework.clock import SimulatedClock, WallClock
from framework.fusion.global_grid import usable_beams, view_windows
from framework.geometry import Pose2D
from framework.grid import OccupancyGrid
from framework.health import MOVING_SPEED_M_S, FaultPolicy, HealthMonitor
from framework.metrics import RadialProfile, radial_profile
from framework.objects import find_objects
from framework.observations import (
    PoseObservation,
    RangeObservation,
    RawReading,
    seconds_to_ns,
)
from framework.pose_track import PoseTrack
from framework.recording import Recorder
from framework.recording_views import VehicleWindow, window_cells
from framework.sensors import TOPIC_POSE, TOPIC_RANGE, TOPIC_RAW, LogicalSensor
from framework.summary import RunSummary
from framework.vehicles import NavigationInputs


@dataclass
class _Counters:
    observations: dict[str, dict[str, int]] = field(default_factory=dict)
    beams: int = 0
    cell_updates: int = 0
    steps: int = 0
    recorded_steps: int = 0

    def seen(self, topic: str, source: str) -> None:
        by_topic = self.observations.setdefault(source, {})
        by_topic[topic] = by_topic.get(topic, 0) + 1


class Runner:
    """Runs an :class:`Assembly` once. Build it, call :meth:`run`, read the summary."""

    def __init__(
        self,
        asm: Assembly,
        recorder: Recorder,
        progress: TextIO | None = None,
        policy: FaultPolicy | None = None,
    ) -> None:
        self.asm = asm
        self.rec = recorder
        self.progress = progress
        self.stop = threading.Event()  # set (e.g. by a signal handler) to end the run early
        run = asm.config.run
        self.duration_ns = seconds_to_ns(run.duration_s)
        self.end_ns = self.duration_ns  # where the run ended (ns): earlier if stopped
        self.clock = SimulatedClock() if run.clock == "simulated" else WallClock()
        self.board = Blackboard(
            latency_ns=seconds_to_ns(run.latency_s), max_buffer=run.max_buffer, drops=asm.drops
        )
        for topic in self._topics():
            self.board.add_topic(topic)
        # pose rejections are counted by the runner, under the pose's own source
        self.poses = PoseTrack(max_extrapolation_ns=seconds_to_ns(run.pose_hold_s))
        self.counters = _Counters()
        self.events: list[str] = []
        self.policy = policy or FaultPolicy()
        if self.policy.wall_budget is None:
            self.policy.wall_budget = run.clock == "wall"
        self.ledger = Ledger(asm.drops)
        self.health = HealthMonitor(asm.sensors, self.policy)
        self.boundary = Boundary(
            self.ledger, asm.drops, self._boundary_event, self.policy.future_tolerance_ns
        )
        self.accounting_errors: list[str] = []
        self._last_fused_ns: int | None = None
        self.startup_s = 0.0
        self._parked: deque[RangeObservation] = deque()  # views waiting for their pose
        self._objects_logged = True  # the last maps recorded came with their objects
        self.profiles: dict[str, RadialProfile] = {}
        report = asm.config.report.radial_profile
        self._snapshots = sorted(
            ((seconds_to_ns(s.at_s), s.label) for s in (report.snapshots if report else [])),
        )
        self._consumers: dict[str, list[LogicalSensor]] = {}
        for s in asm.sensors:
            for topic in s.consumes:
                self._consumers.setdefault(topic, []).append(s)
        self._latest_ranges: dict[str, RangeObservation] = {}  # per source, for navigation
        asm.vehicle.bind_navigation(
            NavigationInputs(self._decided_map, self._latest_ranges.get, self._map_pose, recorder)
        )

    def _decided_map(self) -> tuple[OccupancyGrid, np.ndarray]:
        grid = self.asm.fusion.global_map
        return grid, self.asm.decision.decide(grid)

    def _map_pose(self) -> tuple[int, Pose2D] | None:
        last = self.poses.last_stamp
        return None if last is None else (last, self.asm.fusion.map_pose(self.poses.at(last)))

    def _topics(self) -> set[str]:
        topics = {TOPIC_RANGE, TOPIC_POSE, TOPIC_RAW}
        for s in self.asm.sensors:
            topics.update(s.posts, s.consumes)
        return topics

    # -- the loop ---------------------------------------------------------------------------
    def run(self) -> RunSummary:
        """Run from 0 to ``run.duration_s`` and return the summary."""
        t_start = time.perf_counter()
        fusion = self.asm.config.fusion
        # numba compile or cache load
        warm_up(fusion.rasterizer, fusion.rule, fusion.threads, fusion.two_core_merge)
        self.asm.fusion.warm_up()  # the strategy's own kernels (the opinion pool's blur)
        self.startup_s = time.perf_counter() - t_start
        t0 = time.perf_counter()
        self._log_static()
        schedule = self._initial_schedule()
        last_progress = t0
        while schedule and schedule[0][0] < self.duration_ns and not self.stop.is_set():
            stamp = schedule[0][0]
            self._take_snapshots_before(stamp)
            self.clock.advance_to(stamp)
            self.rec.set_step(self.counters.steps)
            self.asm.vehicle.advance_to(stamp)
            self._vehicle_events(stamp)
            while schedule and schedule[0][0] == stamp:
                _, order, sensor = heapq.heappop(schedule)
                if not self.health.enabled(sensor.name):
                    continue  # disabled: never polled again
                self._post_from(sensor.name, self.health.poll(sensor, stamp))
                heapq.heappush(schedule, (stamp + sensor.period_ns, order, sensor))  # type: ignore[operator]
            self.health.check(stamp)
            self._deliver(self.board.release(self._watermark(stamp)))
            self._log_events(stamp)
            self.counters.steps += 1
            if self.rec.enabled:
                self._record_step(stamp)
            if self.progress is not None and time.perf_counter() - last_progress > 0.5:
                last_progress = time.perf_counter()
                self._print_progress(stamp, last_progress - t0)
        return self._finish(t0)

    def _initial_schedule(self) -> list[tuple[int, int, LogicalSensor]]:
        sched = [
            (s.phase_ns, i, s) for i, s in enumerate(self.asm.sensors) if s.period_ns is not None
        ]
        heapq.heapify(sched)
        return sched

    def _watermark(self, now_ns: int) -> int:
        return now_ns - self.board.latency_ns

    def _post_from(self, sensor: str, result: object) -> None:
        """What ``sensor`` returned, through the boundary (framework/boundary.py)."""
        now = self.clock.now_ns
        postings = self.boundary.admit(sensor, result, now)
        for _, obs in postings:
            self.health.observed(sensor, obs.stamp_ns, now)
        self._post_all(postings)  # type: ignore[arg-type]

    def _post_all(self, postings: list[tuple[str, object]]) -> None:
        for topic, obs in postings:
            if topic == TOPIC_POSE and isinstance(obs, PoseObservation):
                self._accept_pose(obs)
            else:
                self.board.post(topic, obs)  # type: ignore[arg-type]

    def _accept_pose(self, obs: PoseObservation) -> None:
        """Poses go straight to the pose track, the pose topic's own time-ordered buffer
        (it refuses and counts duplicate and out-of-order poses), so that views waiting
        for a pose can be registered as soon as one arrives."""
        self.counters.seen(TOPIC_POSE, obs.source)
        last = self.poses.last_stamp
        if not self.poses.add(obs.stamp_ns, obs.pose, obs.covariance):
            reason = "duplicate" if obs.stamp_ns == last else "out_of_order"
            self.asm.drops.add(obs.source, reason)
            return
        self.ledger.deliver(obs.source)
        self.rec.set_time(obs.stamp_ns)
        if self.rec.enabled:
            self.rec.log_vehicle_pose(
                self.asm.fusion.map_pose(obs.pose),
                self.asm.vehicle.footprint_m,
                self.asm.vehicle.footprint_center_m,
            )
        self._hand_to_consumers(TOPIC_POSE, obs)
        self._fuse_parked()

    def _hand_to_consumers(self, topic: str, obs: object) -> None:
        for consumer in self._consumers.get(topic, []):
            if self.health.enabled(consumer.name):
                result = self.health.consume(consumer, topic, obs, self.clock.now_ns)
                self._post_from(consumer.name, result)

    def _deliver(self, released: list[tuple[str, object]]) -> None:
        while released:
            for topic, obs in released:
                self.counters.seen(topic, obs.source)  # type: ignore[attr-defined]
                self.rec.set_time(obs.stamp_ns)  # type: ignore[attr-defined]
                if topic == TOPIC_RANGE and isinstance(obs, RangeObservation):
                    if self.health.is_stale(obs.source):
                        self.asm.drops.add(obs.source, "stale_sensor")
                        continue  # left out of the fusion (and of its consumers)
                    self._parked.append(obs)
                    self._latest_ranges[obs.source] = obs
                    self._fuse_parked()
                else:
                    self.ledger.deliver(obs.source)  # type: ignore[attr-defined]
                    if topic == TOPIC_RAW and isinstance(obs, RawReading):
                        self._raw(obs)
                self._hand_to_consumers(topic, obs)
            # observations posted by consumers are released in the same step
            released = self.board.release(self._watermark(self.clock.now_ns))

    def _fuse_parked(self, final: bool = False) -> None:
        """Fuse, in stamp order, the waiting views the pose track now covers; drop those it
        can never cover (before its first pose, or, at the end of the run, after its last)."""
        parked = self._parked
        while parked:
            obs = parked[0]
            if self.poses.covers(obs.stamp_ns):
                self._fuse(parked.popleft())
            elif final or (
                self.poses.first_stamp is not None
                and obs.stamp_ns < self.poses.first_stamp - self.poses.max_extrapolation_ns
            ):
                parked.popleft()
                self.asm.drops.add(obs.source, DropReason.NO_POSE.value)
            else:
                break
        while len(parked) > self.board.max_buffer:
            obs = parked.popleft()
            self.asm.drops.add(obs.source, "no_pose_overflow")

    def _raw(self, obs: RawReading) -> None:
        if self.asm.config.recording.raw:
            self.rec.log_raw(obs.source, obs.values)
        moving = abs(self.asm.vehicle.state(obs.stamp_ns).speed_m_s) > MOVING_SPEED_M_S
        self.health.raw(obs.source, obs.values, moving, obs.stamp_ns)

    def _fuse(self, obs: RangeObservation) -> None:
        if self._last_fused_ns is not None and obs.stamp_ns < self._last_fused_ns:
            self.asm.drops.add(obs.source, "out_of_order")  # a guard: never seen so far
            return
        self._last_fused_ns = obs.stamp_ns
        pose = self.poses.at(obs.stamp_ns)
        self.asm.fusion.set_pose_covariance(self.poses.covariance_at(obs.stamp_ns))
        step = self.asm.fusion.integrate(obs, pose)
        self.ledger.deliver(obs.source)
        self.ledger.rays(obs.source, obs.n_beams, step.beams)
        self.counters.beams += step.beams
        self.counters.cell_updates += step.cell_updates
        if self.asm.config.recording.beams and self.rec.enabled and step.beams:
            self._record_view(obs, step.origins_world, step.angles_world, step.fused)

    def _record_view(
        self, obs: RangeObservation, origins: np.ndarray, angles: np.ndarray,
        fused: np.ndarray | None,
    ) -> None:  # fmt: skip
        """Beams, hits and the sensor-model window cells of one view, in bulk (no per-beam
        Python with ``center_point``): the windows of the beams the fusion used (``fused``,
        else those :func:`usable_beams` keeps), so a beam it dropped is drawn dim and gets
        none."""
        if fused is None:  # a strategy that does not say: the beams usable_beams keeps
            fused, _ = usable_beams(obs, DropCounter())  # counted by the strategy, not here
        valid = np.asarray(fused, dtype=bool)
        self.rec.log_sensor_view(obs.source, origins, angles, obs.ranges_m, valid)
        model = self.asm.models.get(obs.source)
        if model is None or not valid.any():
            return
        geo = self.asm.geometry
        # the windows the fusion used (the surface windows too, with inverse_model: surface)
        win = view_windows(
            model, np.asarray(obs.ranges_m)[valid], self.asm.config.fusion, obs.source
        )
        cells, masses = window_cells(
            geo, origins[valid], angles[valid], win.window_start_m, win.masses, win.n_bins,
            win.bin_width_m, self.asm.config.fusion.rasterizer,
        )  # fmt: skip
        if len(cells):
            self.rec.log_beam_windows(
                obs.source, geo.cell_to_world(cells), masses, geo.resolution_m
            )

    # -- snapshots, recording, end of run -----------------------------------------------------
    def _take_snapshots_before(self, stamp_ns: int) -> None:
        while self._snapshots and self._snapshots[0][0] <= stamp_ns:
            _, label = self._snapshots.pop(0)
            self._profile(label)

    def _profile(self, label: str) -> None:
        cfg = self.asm.config.report.radial_profile
        if cfg is not None:
            self.profiles[label] = radial_profile(
                self.asm.fusion.global_map, cfg.center_m, cfg.ring_width_m, cfg.max_radius_m
            )

    def _record_step(self, stamp_ns: int) -> None:
        """After each step: the vehicle's state, the local map and the maps, each at its
        configured rate (``recording``: ``*_every_n_steps``)."""
        cfg, step = self.asm.config.recording, self.counters.steps
        self.rec.set_time(stamp_ns)
        if cfg.vehicle_state:
            state = self.asm.vehicle.state(stamp_ns)
            self.rec.log_vehicle_state(state.speed_m_s, state.steering_rad)
        every_local, last = cfg.local_map_every_n_steps, self.poses.last_stamp
        if every_local is not None and step % every_local == 0 and last is not None:
            res = self.asm.geometry.resolution_m
            window = VehicleWindow(cfg.depth_of_view_m, cfg.local_map_half_width_m, res)
            pose = self.asm.fusion.map_pose(self.poses.at(last))
            self.rec.log_local_map(self.asm.fusion.global_map, pose, window)
        if step % cfg.maps_every_n_steps == 0:
            self._record_maps(stamp_ns)

    def _record_maps(self, stamp_ns: int, final: bool = False) -> None:
        """Every map, the global decision, counts, and (``objects_every_n_maps``) the objects
        of the decision; ``final``: the last logging of the run (objects always)."""
        if not self.rec.enabled:
            return
        self.rec.set_time(stamp_ns)
        for name, grid in self.asm.fusion.maps().items():
            self.rec.log_map(name, grid)
        global_map = self.asm.fusion.global_map
        labels = self.asm.decision.decide(global_map)
        self.rec.log_decision("global", labels, self.asm.geometry)
        cfg = self.asm.config.recording
        every = cfg.objects_every_n_maps
        self._objects_logged = every is None or final or self.counters.recorded_steps % every == 0
        if every is not None and self._objects_logged:
            objects = find_objects(labels, self.asm.geometry)
            self.rec.log_map_objects("global", objects, cfg.object_height_m)
        self.rec.flush()
        counts = np.bincount(labels.ravel(), minlength=3)
        self.rec.log_scalars(
            {
                "observed_cells": float(global_map.observed.sum()),
                "cells/empty": float(counts[0]),
                "cells/occupied": float(counts[1]),
                "cells/unknown": float(counts[2]),
                "beams": float(self.counters.beams),
                "cell_updates": float(self.counters.cell_updates),
                "drops": float(self.asm.drops.total),
            }
        )
        self.counters.recorded_steps += 1

    def _boundary_event(self, level: str, sensor: str, message: str) -> None:
        self.health.emit(self.clock.now_ns, level, "rejected", sensor, message)

    def _log_events(self, stamp_ns: int) -> None:
        """Health, fault and clock events since the last call: summary and event log."""
        jumps = getattr(self.clock, "events", None)
        while jumps:
            self.health.emit(stamp_ns, "WARN", "clock_jump", "clock", jumps.pop(0))
        for source, reason in self.asm.drops.take_new_keys():  # the recording only
            self.rec.set_time(stamp_ns)
            self.rec.log_text(
                "INFO",
                f"{source}: first drop for {reason} ({self.asm.drops.unit_of(reason)}); "
                "counted from here on",
            )
        for ev in self.health.take_new():
            self.events.append(ev.message)
            self.rec.set_time(ev.stamp_ns)
            self.rec.log_text(ev.level, ev.message + ("\n" + ev.detail if ev.detail else ""))

    def pending_by_source(self) -> dict[str, int]:
        """Observations not yet delivered nor dropped: on the blackboard, or waiting for a pose."""
        out: dict[str, int] = {}
        for entry in self.board._heap:  # read-only walk of the pending entries
            out[entry[5].source] = out.get(entry[5].source, 0) + 1
        for obs in self._parked:
            out[obs.source] = out.get(obs.source, 0) + 1
        return out

    def _check_accounting(self, stamp_ns: int) -> None:
        """produced = delivered + dropped + pending for every source, and the ray identity
        (framework/accounting.py); an imbalance is an ERROR event, and raises when strict."""
        self.accounting_errors = self.ledger.imbalances(self.pending_by_source())
        for line in self.accounting_errors:
            self.health.emit(stamp_ns, "ERROR", "accounting", "runner", f"accounting: {line}")
        table = self.ledger.table(self.pending_by_source())
        self.rec.set_time(stamp_ns)
        self.rec.log_text("INFO", "accounting " + json.dumps(table, sort_keys=True))
        self.rec.log_scalars(
            {
                f"accounting/{unit}/{k}": float(sum(row[k] for row in table[unit].values()))
                for unit, keys in (
                    ("observations", ("produced", "delivered", "dropped")),
                    ("rays", ("handed", "fused", "dropped")),
                )
                for k in keys
            }
        )
        self._log_events(stamp_ns)
        if self.accounting_errors and self.policy.strict_accounting:
            raise AccountingError("; ".join(self.accounting_errors))

    def _vehicle_events(self, stamp_ns: int) -> None:
        for event in self.asm.vehicle.events():
            self.events.append(event)
            self.rec.set_time(stamp_ns)
            self.rec.log_text("WARN", event)

    def _log_static(self) -> None:
        if not self.rec.enabled:
            return
        world = self.asm.world
        if world is not None:
            from framework.sim.ground_truth import ground_truth_raster

            self.rec.log_world(
                world.outlines(), ground_truth_raster(world, self.asm.geometry), self.asm.geometry
            )
        self.rec.map_pose = self.asm.fusion.map_pose
        for s in self.asm.sensors:
            mount = s.mounting()
            if mount is not None:
                self.rec.log_sensor_mounting(s.name, *mount)
            bind = getattr(s, "bind_recorder", None)  # sensors that log their own data (vision)
            if bind is not None:
                bind(self.rec)
        self.rec.send_blueprint(map_names=tuple(self.asm.fusion.maps()))
        cfg = self.asm.config
        self.rec.log_text(
            "INFO",
            f"pipeline {cfg.name}: fusion {cfg.fusion.kind} ({cfg.fusion.rasterizer}, "
            f"{cfg.fusion.rule}), decision {cfg.decision.kind}, seed {cfg.run.seed}",
        )

    def _finish(self, t0: float) -> RunSummary:
        # stopped early: everything up to the last tick run is fused and counted as run
        end = (
            min(self.duration_ns, self.clock.now_ns + 1) if self.stop.is_set() else self.duration_ns
        )
        self.end_ns = end
        self.clock.now_ns = max(self.clock.now_ns, end - 1)
        fused = self.counters.beams
        self._deliver(self.board.flush())
        self._fuse_parked(final=True)
        changed = self.asm.fusion.finish() or self.counters.beams != fused
        self._take_snapshots_before(end)
        self._profile("end")
        every = self.asm.config.recording.maps_every_n_steps
        stale = self.counters.steps % every != 0 or not self._objects_logged
        if changed or stale or self.counters.recorded_steps == 0:
            self._record_maps(self.clock.now_ns, final=True)
        self.health.shutdown()
        for s in self.asm.sensors:
            self.health.call_quietly(s, "close", s.close, end)
        self._check_accounting(end)
        wall_s = time.perf_counter() - t0
        if self.progress is not None and wall_s > 2.0:
            self.progress.write("\n")
        return RunSummary.build(self, wall_s)

    def _print_progress(self, stamp_ns: int, elapsed_s: float) -> None:
        if elapsed_s < 2.0:
            return
        frac = min(1.0, stamp_ns / max(self.duration_ns, 1))
        bar = "#" * int(30 * frac)
        assert self.progress is not None
        self.progress.write(
            f"\r[{bar:<30}] {100 * frac:5.1f}%  sim {stamp_ns * 1e-9:8.2f} s  "
            f"wall {elapsed_s:6.1f} s"
        )
        self.progress.flush()


def run_pipeline(
    asm: Assembly, recorder: Recorder, progress: TextIO | None = sys.stderr
) -> RunSummary:
    """Run an assembled pipeline to its end; the recorder is left open for the caller."""
    return Runner(asm, recorder, progress).run()
