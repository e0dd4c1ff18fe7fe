"""The run's ledger: every observation produced is delivered or dropped with a reason (issue 8
item 1), per source, in two units that are checked, and a third that is reported.

- **observations**, at the blackboard boundary: every item a sensor's ``poll`` or ``consume``
  returns is *produced* under the sensor's name (malformed items too). It is *delivered*
  when it reaches its destination (a range view: ``fusion.integrate``; a pose: accepted by
  the pose track; any other topic: released by the blackboard to the recorder and its
  consumers), or *dropped* with an observation-unit reason (:data:`REASON_UNITS`: ``late``,
  ``duplicate``, ``overflow``, ``unknown_topic``, ``out_of_order``, ``invalid_observation``,
  ``invalid_value``, ``zero_stamp``, ``future_stamp``, ``stale_sensor``, ``no_pose``, ...), or
  still *pending* (blackboard or waiting for a pose; zero at the end of a run)::

      produced = delivered + dropped[observations] + pending           (per source)

- **rays**, at the fusion: every ray of every view handed to ``integrate`` is fused or
  dropped with a ray-unit reason (``no_return``, ``invalid_range``, ``invalid_geometry``,
  ``no_sensor_model``)::

      rays handed to the fusion = rays fused + dropped[rays]           (per source)

- **readings** are a sensor's own unit (an IR scan has 8, each fused along
  ``fusion_rays_per_beam`` rays); a sensor counts the readings it refuses (``no_echo``,
  ``scan_failed``, ...). They are reported per source and reason, but the framework cannot
  check them: it never sees the readings a sensor did not post.

:meth:`Ledger.imbalances` lists every source where an identity fails; the runner checks at
the end of each run and raises :class:`AccountingError` in strict mode (the tests).
"""

from __future__ import annotations

from typing import Any

from framework.blackboard import UNIT_OBSERVATIONS, UNIT_RAYS, DropCounter


class AccountingError(RuntimeError):
    """An accounting identity failed: something was produced and neither delivered nor
    dropped with a reason (a bug in the framework or in a stage that drops silently)."""


class Ledger:
    """Per-source counts of observations produced and delivered, and of rays handed to the
    fusion and fused; drops are read from the run's :class:`DropCounter`."""

    def __init__(self, drops: DropCounter) -> None:
        self.drops = drops
        self.produced: dict[str, int] = {}
        self.delivered: dict[str, int] = {}
        self.rays_in: dict[str, int] = {}
        self.rays_fused: dict[str, int] = {}

    def produce(self, source: str, n: int = 1) -> None:
        self.produced[source] = self.produced.get(source, 0) + n

    def deliver(self, source: str, n: int = 1) -> None:
        self.delivered[source] = self.delivered.get(source, 0) + n

    def rays(self, source: str, handed: int, fused: int) -> None:
        self.rays_in[source] = self.rays_in.get(source, 0) + handed
        self.rays_fused[source] = self.rays_fused.get(source, 0) + fused

    def table(self, pending: dict[str, int] | None = None) -> dict[str, Any]:
        """``{"observations": {source: {produced, delivered, dropped, pending}}, "rays":
        {source: {handed, fused, dropped}}, "readings": {source: dropped}}`` (JSON-ready)."""
        pending = pending or {}
        by_unit = self.drops.by_unit()
        obs_drops, ray_drops = by_unit.get(UNIT_OBSERVATIONS, {}), by_unit.get(UNIT_RAYS, {})
        sources = sorted(set(self.produced) | set(obs_drops) | set(pending))
        observations = {
            s: {
                "produced": self.produced.get(s, 0),
                "delivered": self.delivered.get(s, 0),
                "dropped": sum(obs_drops.get(s, {}).values()),
                "pending": pending.get(s, 0),
            }
            for s in sources
        }
        rays = {
            s: {
                "handed": self.rays_in.get(s, 0),
                "fused": self.rays_fused.get(s, 0),
                "dropped": sum(ray_drops.get(s, {}).values()),
            }
            for s in sorted(set(self.rays_in) | set(ray_drops))
        }
        readings = {
            s: sum(r.values())
            for u, per_source in by_unit.items()
            if u not in (UNIT_OBSERVATIONS, UNIT_RAYS)
            for s, r in per_source.items()
        }
        return {"observations": observations, "rays": rays, "readings_dropped": readings}

    def imbalances(self, pending: dict[str, int] | None = None) -> list[str]:
        """One line per source where an identity fails (empty: the books balance)."""
        t = self.table(pending)
        out = []
        for s, row in t["observations"].items():
            if row["produced"] != row["delivered"] + row["dropped"] + row["pending"]:
                out.append(
                    f"{s}: {row['produced']} observations produced != {row['delivered']} "
                    f"delivered + {row['dropped']} dropped + {row['pending']} pending"
                )
        for s, row in t["rays"].items():
            if row["handed"] != row["fused"] + row["dropped"]:
                out.append(
                    f"{s}: {row['handed']} rays handed to the fusion != {row['fused']} fused "
                    f"+ {row['dropped']} dropped"
                )
        return out
