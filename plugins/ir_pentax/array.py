"""``ir_pentax``: the thesis's array of eight Pentax IR rangefinders (3.4.3-3.4.5).

Backends, all posting the same observations:

- ``sim``: samples the simulated world directly (the emulator's sensing code, no line);
- ``emulator``: starts the controller emulator in-process on a pseudo-terminal and drives
  the real pyserial driver through it (the code path of the hardware);
- ``serial``: the real controller on ``serial.port`` (a device path or a pyserial URL).

Each scan posts the raw frame's records on ``raw`` (pulse widths in 500 ns counts, and the
status flags) and the readings on ``range``. A record that is not a reading (no echo,
too near, stalled, not sampled, out of the calibration table, NaN/inf/negative) never
reaches the fusion: it is counted in the run's drops under its reason.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from framework.observations import RangeObservation, RawReading
from framework.sensor_model_config import SensorModelConfig, build_sensor_model
from framework.sensor_models import RangeSensorModel
from framework.sensors import TOPIC_RANGE, TOPIC_RAW, LogicalSensor, Posting, SensorConfig
from plugins.ir_pentax.calibration import default_calibration, load_calibration
from plugins.ir_pentax.models import PentaxModelConfig, build_pentax_model
from plugins.ir_pentax.mounting import (
    BEAM_WIDTH_DEG,
    DEFAULT_MOUNTING,
    DIRECTIONS_DEG,
    direction_to_heading,
)
from plugins.ir_pentax.protocol import N_SENSORS, Mode, SensorStatus

STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)

STATUS_REASONS = (  # (flag, drop reason), first match wins
    (SensorStatus.STALLED, "stalled"),
    (SensorStatus.NOT_SAMPLED, "not_sampled"),
    (SensorStatus.SATURATED, "saturated"),
    (SensorStatus.TOO_NEAR, "too_near"),
    (SensorStatus.NO_ECHO, "no_echo"),
)


_STATUS_BITS = tuple((int(flag), why) for flag, why in STATUS_REASONS)


class MountConfig(BaseModel):
    model_config = STRICT
    position_m: tuple[float, float] = Field(description="x forward, y left on the vehicle, m.")
    direction_deg: float = Field(description="Direction, degrees; 90 = ahead (SCREEN.C).")


class SerialPortConfig(BaseModel):
    """The controller's line. ``port`` is a device path (``/dev/ttyUSB0``, ``COM3``); a pyserial
    URL (``socket://host:port``, ``rfc2217://...``, ``loop://``) would let a config reach the
    network, so it is refused unless ``allow_url`` says so (issue 8, config security)."""

    model_config = STRICT
    port: str = Field(description="Device path, e.g. /dev/ttyUSB0 (a URL needs allow_url).")
    allow_url: bool = Field(False, description="Accept a pyserial URL such as socket://h:p.")
    baud: int = Field(9600, gt=0, description="Line speed, baud.")
    timeout_s: float = Field(0.1, gt=0, description="Reply timeout per attempt, seconds.")
    retries: int = Field(2, ge=0, description="Extra attempts per scan.")

    @model_validator(mode="after")
    def _device_path(self) -> SerialPortConfig:
        if "://" in self.port and not self.allow_url:
            raise ValueError(
                f"port {self.port!r} is a URL, not a device path; set allow_url: true to "
                "use a pyserial URL (it may open a network connection)"
            )
        if not self.port.strip():
            raise ValueError("port is empty")
        return self


class FaultsConfig(BaseModel):
    model_config = STRICT
    garbage_p: float = Field(0.0, ge=0, le=1, description="P(garbage before a reply).")
    bit_flip_p: float = Field(0.0, ge=0, le=1, description="P(one bit flipped in a reply).")
    drop_byte_p: float = Field(0.0, ge=0, le=1, description="P(one byte lost from a reply).")
    stalled_sensor: int | None = Field(None, ge=0, lt=8, description="Sensor that never answers.")


class EmulatorConfig(BaseModel):
    model_config = STRICT
    baud: int = Field(9600, gt=0, description="Emulated line speed, baud.")
    timeout_s: float = Field(0.5, gt=0, description="Driver reply timeout, seconds.")
    faults: FaultsConfig = Field(default_factory=FaultsConfig, description="Injected faults.")


class PentaxArrayConfig(SensorConfig):
    kind: Literal["ir_pentax"] = Field(description="Eight Pentax IR rangefinders (3.4.3).")
    backend: Literal["sim", "emulator", "serial"] = Field(
        "sim", description="Where scans come from."
    )
    period_s: float = Field(0.3, gt=0, description="Scan period: a full scan takes <= 300 ms.")
    mounting: list[MountConfig] | None = Field(
        None, min_length=8, max_length=8, description="Eight mounts; null: Appendix B."
    )
    beam_width_deg: float = Field(BEAM_WIDTH_DEG, gt=0, le=45, description="Beam width, deg.")
    rays_per_beam: int = Field(5, ge=1, le=64, description="Rays cast across a beam (sim).")
    max_range_m: float = Field(4.9, gt=0, description="No echo beyond this range (sim), m.")
    fusion_rays_per_beam: int = Field(
        5,
        ge=1,
        le=64,
        description="Rays each reading is fused along, spread across the beam "
        "width (the obstacle lies somewhere on the beam's arc); 1: the boresight only.",
    )
    noise: bool = Field(True, description="Table 3.1 range noise in the sim and emulator.")
    calibration: str | None = Field(None, description="Table (YAML/CSV); null: fig. 3.21.")
    conversion: Literal["lookup_table", "interpolate"] = Field(
        "interpolate", description="Raw to range: the thesis's 32 us LUT or monotone cubic."
    )
    model: PentaxModelConfig | SensorModelConfig | None = Field(
        None, description="p(r|d); null: Table 3.1's four segments (3.4.5)."
    )
    serial: SerialPortConfig | None = Field(None, description="Port of the serial backend.")
    emulator: EmulatorConfig = Field(default_factory=EmulatorConfig, description="Emulator.")

    @model_validator(mode="after")
    def _serial_needs_a_port(self) -> PentaxArrayConfig:
        if self.backend == "serial" and self.serial is None:
            raise ValueError("backend 'serial' needs a 'serial' section with a port")
        return self


def mounting_from(cfg: PentaxArrayConfig) -> tuple[np.ndarray, np.ndarray]:
    if cfg.mounting is None:
        return DEFAULT_MOUNTING[0].copy(), DEFAULT_MOUNTING[1].copy()
    origins = np.array([m.position_m for m in cfg.mounting], dtype=np.float64)
    headings = np.array([direction_to_heading(m.direction_deg) for m in cfg.mounting])
    return origins, headings


class PentaxArraySensor(LogicalSensor):
    """The IR array as one logical sensor: a scan of eight beams every ``period_s``."""

    kind = "ir_pentax"
    Config = PentaxArrayConfig
    posts = (TOPIC_RAW, TOPIC_RANGE)
    raw_readings = slice(0, N_SENSORS)  # the eight pulse widths; then status, seq, stamp, mode

    def __init__(self, config: PentaxArrayConfig, context: Any) -> None:
        super().__init__(config, context)
        self.origins, self.headings = mounting_from(config)
        k, half = config.fusion_rays_per_beam, math.radians(config.beam_width_deg) / 2
        # the fusion rays' angles about each boresight, radians (-half beam .. +half beam)
        self._fusion_offsets = np.linspace(-half, half, k) if k > 1 else np.zeros(1)
        self.calibration = (
            default_calibration()
            if config.calibration is None
            else load_calibration(context.resolve_path(config.calibration, "calibration"))
        )
        if config.model is None:
            self._model: RangeSensorModel = build_pentax_model(
                PentaxModelConfig(kind="pentax_segments"), context.grid_resolution_m
            )
        elif isinstance(config.model, PentaxModelConfig):
            self._model = build_pentax_model(config.model, context.grid_resolution_m)
        else:
            self._model = build_sensor_model(config.model, context.grid_resolution_m)
        self._pose_now = context.true_pose(0) if context.world is not None else None
        self._emulator: Any = None
        self._driver: Any = None
        self._failed_scans = 0
        self._driver_counters: dict[str, int] = {}
        self._open_backend()

    # -- backends ---------------------------------------------------------------------------
    def _make_emulator(self, faults: Any = None) -> Any:
        from plugins.ir_pentax.emulator import PentaxEmulator, range_sigma_m

        cfg: PentaxArrayConfig = self.config
        if self.context.world is None:
            raise ValueError(f"backend {cfg.backend!r} needs a 'world' in the pipeline")
        return PentaxEmulator(
            self.context.world,
            lambda: self._pose_now,
            (self.origins, self.headings),
            self.calibration,
            beam_width_deg=cfg.beam_width_deg,
            rays_per_beam=cfg.rays_per_beam,
            max_range_m=cfg.max_range_m,
            range_sigma=range_sigma_m if cfg.noise else None,
            seed=self.context.seed,
            baud=cfg.emulator.baud,
            faults=faults,
        )

    def _open_backend(self) -> None:
        cfg: PentaxArrayConfig = self.config
        if cfg.backend == "sim":
            self._emulator = self._make_emulator()
            return
        from plugins.ir_pentax.driver import PentaxDriver

        if cfg.backend == "emulator":
            from plugins.ir_pentax.faults import FaultConfig

            f = cfg.emulator.faults
            faults = FaultConfig(
                garbage_p=f.garbage_p,
                bit_flip_p=f.bit_flip_p,
                drop_byte_p=f.drop_byte_p,
                stalled_sensor=f.stalled_sensor,
                seed=self.context.seed,
            )
            self._emulator = self._make_emulator(faults)
            url = self._emulator.start()
            # simulated line timing: the emulator answers at once, so no sampling time to wait
            self._driver = PentaxDriver(
                url, baud=cfg.emulator.baud, timeout_s=cfg.emulator.timeout_s, sensor_time_s=0.0
            )
        else:
            assert cfg.serial is not None
            s = cfg.serial
            self._driver = PentaxDriver(
                s.port, baud=s.baud, timeout_s=s.timeout_s, retries=s.retries
            )

    def _read_scan(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """One scan: values (u16), status flags (u8), and the frame's (seq, stamp_ms, mode)
        (-1 where there is no frame, in the sim backend); None if it failed."""
        if self._driver is None:
            values, status = self._emulator.measure(range(N_SENSORS))
            return values, status, np.array([-1, -1, int(Mode.RAW)])
        result = self._driver.scan()
        if result is None:
            return None
        frame = np.array([result.seq, result.stamp_ms, int(result.mode)])
        return result.values, result.status, frame

    # -- the logical sensor -----------------------------------------------------------------
    def sensor_model(self) -> RangeSensorModel:
        return self._model

    def mounting(self) -> tuple[np.ndarray, np.ndarray]:
        return self.origins, self.headings

    def poll(self, stamp_ns: int) -> list[Posting]:
        if self.context.world is not None:
            self._pose_now = self.context.true_pose(stamp_ns)
        scan = self._read_scan()
        if scan is None:
            self._failed_scans += 1
            self.context.drops.add(self.name, "scan_failed", N_SENSORS)
            return []
        raw, status, frame = scan
        ranges, valid = self._to_ranges(raw, status, Mode(int(frame[2])))
        rawobs = RawReading(
            stamp_ns,
            self.name,
            values=np.concatenate([raw, status, frame]).astype(np.float64),
            units="values x8 (500 ns counts, or mm in calibrated mode), status x8, seq, "
            "stamp_ms, mode",
        )
        out: list[Posting] = [(TOPIC_RAW, rawobs)]
        if valid.any():
            out.append((TOPIC_RANGE, self._view(stamp_ns, ranges, valid)))
        return out

    def _view(self, stamp_ns: int, ranges: np.ndarray, valid: np.ndarray) -> RangeObservation:
        """The sensor view: each valid reading along ``fusion_rays_per_beam`` rays."""
        k = self.config.fusion_rays_per_beam
        offsets = self._fusion_offsets
        n = int(valid.sum())
        return RangeObservation(
            stamp_ns,
            self.name,
            origins_m=np.repeat(self.origins[valid], k, axis=0),
            angles_rad=(self.headings[valid][:, None] + offsets[None, :]).ravel(),
            ranges_m=np.repeat(ranges[valid], k),
            valid=np.ones(n * k, dtype=bool),
        )

    def _to_ranges(
        self, raw: np.ndarray, status: np.ndarray, mode: Mode = Mode.RAW
    ) -> tuple[np.ndarray, np.ndarray]:
        """Ranges (m) and the mask of readings fit for fusion; counts the rest by reason.
        RAW frames go through the calibration table; CALIBRATED frames carry millimetres
        (the controller keeps its mode across reconnects, so both are handled)."""
        cfg: PentaxArrayConfig = self.config
        if mode == Mode.CALIBRATED:
            ranges = np.asarray(raw, dtype=np.float64) / 1000.0
            table_status = np.zeros(N_SENSORS, dtype=np.uint8)
        else:
            ranges, table_status = self.calibration.convert_each(raw, cfg.conversion)
        flags = np.asarray(status, dtype=np.int64).tolist()
        reasons: list[str | None] = [
            next((why for flag, why in _STATUS_BITS if f & flag), None)  # first match wins
            for f in flags
        ]
        range_list, table_list = ranges.tolist(), np.asarray(table_status).tolist()
        valid = np.zeros(N_SENSORS, dtype=bool)
        for i, reason in enumerate(reasons):
            if reason is None:
                reason = _range_reason(range_list[i], int(table_list[i]))
            else:
                ranges[i] = np.nan  # the device flagged it: not a reading
            if reason is None:
                valid[i] = True
            else:
                self.context.drops.add(self.name, reason)
        return ranges, valid

    def counters(self) -> dict[str, int]:
        out = {"failed_scans": self._failed_scans}
        if self._driver is not None:
            self._driver_counters = self._driver.counters()
        out.update({f"driver.{k}": v for k, v in self._driver_counters.items()})
        return out

    def close(self) -> None:
        if self._driver is not None:
            self._driver_counters = self._driver.counters()
            self._driver.close()
            self._driver = None
        if self._emulator is not None and self.config.backend == "emulator":
            self._emulator.stop()
        self._emulator = None


def _range_reason(r: float, status: int) -> str | None:
    """Why a calibrated reading can't be fused (None: it can)."""
    if status & 0b10:
        return "below_table"
    if status & 0b01:
        return "beyond_table"
    if not math.isfinite(r):
        return "non_finite"
    if r < 0:
        return "negative"
    return None


__all__ = ["PentaxArrayConfig", "PentaxArraySensor", "DIRECTIONS_DEG"]
