"""The camera model's projection against OpenCV's own (``cv2.projectPoints``)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from plugins.vision.camera import CameraModel, CameraMount, Intrinsics

DISTORTIONS = [(0.0, 0.0, 0.0, 0.0, 0.0), (-0.28, 0.09, 0.0012, -0.0008, -0.012)]


@pytest.mark.parametrize("distortion", DISTORTIONS)
def test_project_gives_opencvs_pixels(distortion) -> None:
    k = Intrinsics(640, 480, 525.0, 521.0, 319.2, 241.7, distortion)
    cam = CameraModel(k, CameraMount((0.2, -0.05, 0.45), yaw_rad=0.3, pitch_rad=0.1))
    rng = np.random.default_rng(5)
    pts = np.column_stack(
        [rng.uniform(0.3, 6.0, 5000), rng.uniform(-4.0, 4.0, 5000), rng.uniform(-0.5, 1.5, 5000)]
    )
    px, front = cam.project(pts)
    local = (pts - np.asarray(cam.mount.position_m)) @ cam.mount.rotation
    ref, _ = cv2.projectPoints(local, np.zeros(3), np.zeros(3), k.matrix, k.dist_coeffs)
    np.testing.assert_array_equal(front, local[:, 2] > 1e-6)
    assert front.sum() > 1000
    # far off the axis the pixels run to 1e10: there the agreement is relative
    np.testing.assert_allclose(px[front], ref.reshape(-1, 2)[front], rtol=1e-12, atol=1e-9)


def test_a_point_in_the_camera_plane_projects_as_opencv_does() -> None:
    # camera z == 0 (behind the front mask): finite pixels, no warning (warnings are errors)
    k = Intrinsics(640, 480, 525.0, 521.0, 319.2, 241.7, DISTORTIONS[1])
    cam = CameraModel(k, CameraMount((0.0, 0.0, 0.0)))
    pts = np.array([[0.0, 1.0, 0.2], [1.0, 0.2, 0.1], [-1.0, 0.5, 0.0]])
    px, front = cam.project(pts)
    local = pts @ cam.mount.rotation
    ref, _ = cv2.projectPoints(local, np.zeros(3), np.zeros(3), k.matrix, k.dist_coeffs)
    assert front.tolist() == [False, True, False]
    np.testing.assert_allclose(px, ref.reshape(-1, 2), rtol=1e-12, atol=1e-9)
