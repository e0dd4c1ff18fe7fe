"""Rendered images -> detected stripes -> triangulated ranges, against the ray-cast truth
(issue 6: at least 95 % of detected points within the model's sigma); spurious blobs."""

from __future__ import annotations

import numpy as np
import pytest

from framework.geometry import Pose2D
from plugins.vision.detector import StripeDetector
from plugins.vision.render import StructuredLightRenderer, add_blobs
from plugins.vision.rig import RigConfig
from plugins.vision.sensor_model import triangulation_model
from plugins.vision.triangulation import PointStatus, Triangulator

POSES = [Pose2D(12.5, 10.0, th) for th in np.linspace(0.0, 2 * np.pi, 6, endpoint=False)]
POSES += [Pose2D(11.0, 9.0, 2.4), Pose2D(14.0, 11.2, -0.6)]


def _errors(world, rig, images, poses):
    cam, proj = rig
    tri = Triangulator(cam, proj, max_range_m=5.0)
    model = triangulation_model(cam, proj, 0.1)
    det = StripeDetector()
    err, rng_true, sig = [], [], []
    for img, pose in zip(images, poses, strict=True):
        pts = tri.triangulate(det.detect(img).pixels)
        ok = pts.status == PointStatus.OK
        c = pose.transform_points(np.array([cam.mount.position_m[:2]]))[0]
        truth = world.raycast(c, pts.bearing_rad[ok] + pose.theta, 30.0)
        err.append(pts.range_m[ok] - truth)
        rng_true.append(truth)
        sig.append(np.array([model.sigma_at(r) for r in pts.range_m[ok]]))
    return np.concatenate(err), np.concatenate(rng_true), np.concatenate(sig)


@pytest.fixture(scope="module")
def frames(room_world, rig):
    ren = StructuredLightRenderer(room_world, *rig)
    rng = np.random.default_rng(6)
    return [ren.render(p, rng) for p in POSES]


def test_ranges_within_the_model_sigma_of_the_truth(room_world, rig, frames) -> None:
    err, truth, sig = _errors(room_world, rig, frames, POSES)
    within = np.abs(err) <= sig
    core = np.abs(err) < 0.3
    print(
        f"\n{len(err)} points, ranges {truth.min():.2f}-{truth.max():.2f} m: "
        f"{100 * within.mean():.2f} % within sigma, {100 * (np.abs(err) <= sig / 2).mean():.2f} "
        f"% within sigma/2; median |error| {1000 * np.median(np.abs(err)):.1f} mm, rms "
        f"(|e| < 0.3 m) {1000 * np.sqrt(np.mean(err[core] ** 2)):.1f} mm, gross "
        f"{(~core).sum()}"
    )
    assert len(err) > 3000  # many bearings per frame
    assert within.mean() >= 0.95


def test_spurious_blobs_are_rejected(room_world, rig, frames) -> None:
    rng = np.random.default_rng(60)
    det = StripeDetector()
    cam, proj = rig
    tri = Triangulator(cam, proj, max_range_m=5.0)
    dirty, kept_near, rejected = [], 0, {"short_segment": 0, "thick": 0, "local_bump": 0}
    for img in frames:
        bad, centres = add_blobs(img, rng, 40)
        dirty.append(bad)
        d = det.detect(bad)
        for k in rejected:
            rejected[k] += d.rejected[k]
        clean = {tuple(p) for p in np.round(det.detect(img).pixels, 1)}
        pts = tri.triangulate(d.pixels)
        extra = np.array([tuple(p) not in clean for p in np.round(d.pixels, 1)])
        near = np.min(np.hypot(*(d.pixels[:, None, :] - centres[None]).transpose(2, 0, 1)), axis=1)
        kept_near += int((extra & pts.ok & (near < 4.0)).sum())
    err, _, sig = _errors(room_world, rig, dirty, POSES)
    print(f"\nblobs: rejected {rejected}, kept near a blob centre {kept_near}; "
          f"{100 * (np.abs(err) <= sig).mean():.2f} % within sigma")  # fmt: skip
    assert all(n > 0 for n in rejected.values())  # every test rejects some, counted
    assert kept_near <= 0.02 * 40 * len(frames)  # at most 2 % of the blobs leak a point
    assert (np.abs(err) <= sig).mean() >= 0.95


def _stripe_image(slope_px_per_col: float = 0.0, cols: slice = slice(None)) -> np.ndarray:
    """A 120 x 200 top-hat-like frame: one Gaussian stripe (sigma 1.3 px, 40 grey levels)
    along row 60 + slope * column over ``cols``, seeded noise of 2 grey levels."""
    v = np.arange(120.0)[:, None]
    centre = 60.0 + slope_px_per_col * np.arange(200.0)[None, :]
    img = 40.0 * np.exp(-((v - centre) ** 2) / (2 * 1.3**2))
    mask = np.zeros(200, bool)
    mask[cols] = True
    img[:, ~mask] = 0.0
    return img + 2.0 * np.random.default_rng(3).standard_normal(img.shape)


def _blob(img: np.ndarray, u: float, v: float, sigma: float, peak: float = 200.0) -> np.ndarray:
    yy, xx = np.mgrid[0 : img.shape[0], 0 : img.shape[1]]
    return img + peak * np.exp(-((xx - u) ** 2 + (yy - v) ** 2) / (2 * sigma**2))


@pytest.mark.parametrize("slope", [0.0, 0.2, -0.2])
def test_a_stripe_is_carried_to_its_ends_and_a_blob_on_it_is_a_local_bump(slope) -> None:
    det = StripeDetector()
    clean = det.detect(_stripe_image(slope, slice(40, 160)))
    assert clean.rejected["local_bump"] == 0
    assert set(clean.pixels[:, 0].astype(int)) == set(range(40, 160))  # ends included
    dirty = det.detect(_blob(_stripe_image(slope, slice(40, 160)), 100.0, 60 + slope * 100, 1.8))
    assert dirty.rejected["local_bump"] > 0
    u = dirty.pixels[:, 0]
    assert not np.any(np.abs(u - 100.0) < 3.5)  # the blob's columns are dropped, not shifted
    assert np.sum((u >= 40) & (u < 160)) >= 120 - 12  # the rest of the stripe is kept


def test_a_blob_away_from_any_stripe_is_not_carried() -> None:
    img = _blob(_stripe_image(0.0, slice(0, 0)), 100.0, 30.0, 1.5)  # noise and one blob
    det = StripeDetector(min_segment_px=1)  # let it through the length test
    d = det.detect(img)
    assert len(d.pixels) == 0 or np.all(np.hypot(d.pixels[:, 0] - 100, d.pixels[:, 1] - 30) > 6)
    assert d.rejected["local_bump"] > 0


def test_numba_shading_equals_the_numpy_reference(room_world, rig) -> None:
    ren = StructuredLightRenderer(room_world, *rig)
    for pose in POSES[:3]:
        ref = ren.radiance_reference(pose)
        fast = ren.radiance(pose)
        np.testing.assert_allclose(fast, ref, rtol=1e-4, atol=1e-3)


def test_overlapping_plane_bands_are_refused() -> None:
    cfg = RigConfig(projector={"elevations_deg": [0.0, 5.0]})
    cam, proj = cfg.build()
    with pytest.raises(ValueError, match=r"light planes \[0, 1\] can both light"):
        Triangulator(cam, proj, min_range_m=cfg.min_range_m).check_bands()


def test_floor_points_are_dropped_as_floor(room_world) -> None:
    cam, proj = RigConfig(projector={"elevations_deg": [-12.0]}).build()
    tri = Triangulator(cam, proj)
    img = StructuredLightRenderer(room_world, cam, proj).render(
        Pose2D(12.5, 10.0, 0.0), np.random.default_rng(1)
    )
    pts = tri.triangulate(StripeDetector().detect(img).pixels)
    floor = int((pts.status == PointStatus.FLOOR).sum())
    assert floor > 300  # the stripe falls on the floor 1.65 m ahead
    assert pts.ok.sum() <= 0.02 * floor
