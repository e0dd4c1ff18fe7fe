"""The structured-light range sensor model p(r|d), from the triangulation geometry
(thesis 3.3.2, Appendix A: a Gaussian surface pdf in bins of the grid step).

A stripe at depth Z on a plane lit from a projector ``b`` metres below the camera (the
vertical baseline) appears at image row ``v = c_y + f_y (b / Z - tan(alpha))``, so a row
error ``dv`` gives a depth error ``dZ = Z^2 dv / (f_y b)``: the error grows with the square
of the range. Off the optical axis the horizontal range is ``r = Z / cos(beta)`` and its
error ``r^2 cos(beta) dv / (f_y b)``, so the on-axis figure bounds it. The model is a
:class:`GaussianRangeModel` with ``sigma(r) = sigma0_m + r^2 * dv / (f_y * b)``; ``dv`` is
the detector's subpixel error (``subpixel_sigma_px``, a figure measured on rendered images:
see the README) and ``sigma0_m`` covers what does not scale with range (pose, mounting).
"""

from __future__ import annotations

from framework.sensor_models import GaussianRangeModel
from plugins.vision.camera import CameraModel
from plugins.vision.projector import LightPlaneProjector


def vertical_baseline_m(camera: CameraModel, projector: LightPlaneProjector) -> float:
    """The baseline's component along the camera's image-y axis (down), metres: the part
    that moves a stripe along the image columns with depth."""
    down = camera.mount.rotation[:, 1]
    return abs(float(projector.baseline_m(camera.mount) @ down))


def sigma_per_m2(camera: CameraModel, projector: LightPlaneProjector, subpixel_px: float) -> float:
    """``dv / (f_y b)``: the range sigma's growth per square metre of range (1/m)."""
    b = vertical_baseline_m(camera, projector)
    if b <= 1e-6:
        raise ValueError("the projector has no vertical baseline to the camera: no depth")
    return subpixel_px / (camera.intrinsics.fy_px * b)


def triangulation_model(
    camera: CameraModel,
    projector: LightPlaneProjector,
    bin_width_m: float,
    subpixel_px: float = 0.25,
    sigma0_m: float = 0.01,
    half_width_sigmas: float = 3.0,
) -> GaussianRangeModel:
    """The declared model of the structured-light range sensor (module doc); its window
    spans ``half_width_sigmas`` either side of the reading (at least one bin)."""
    return GaussianRangeModel(
        sigma0_m,
        bin_width_m,
        sigma_per_m2=sigma_per_m2(camera, projector, subpixel_px),
        half_width_sigmas=half_width_sigmas,
    )
