"""Camera calibration on synthetic chessboards (issue 6: focal length within 0.5 %), and
the ``gridfuse calibrate-camera`` command."""

from __future__ import annotations

import numpy as np

from framework.cli import main
from plugins.vision.calibration import calibrate, render_chessboard, synthetic_views
from plugins.vision.rig import RigConfig, load_rig

PATTERN, SQUARE_M = (9, 6), 0.025


def test_calibration_recovers_the_focal_length() -> None:
    cam, _ = RigConfig(camera={"fx_px": 520.0, "fy_px": 515.0}).build()
    truth = cam.intrinsics
    rng = np.random.default_rng(3)
    views = synthetic_views(10, PATTERN, SQUARE_M, rng)
    images = {
        f"view{i}": render_chessboard(truth, r, t, PATTERN, SQUARE_M, rng)
        for i, (r, t) in enumerate(views)
    }
    res = calibrate(images, PATTERN, SQUARE_M)
    ex = res.intrinsics.fx_px / truth.fx_px - 1
    ey = res.intrinsics.fy_px / truth.fy_px - 1
    print(f"\nfx {res.intrinsics.fx_px:.3f} (true {truth.fx_px}), fy {res.intrinsics.fy_px:.3f} "
          f"(true {truth.fy_px}): errors {100 * ex:+.3f} %, {100 * ey:+.3f} %; reprojection "
          f"rms {res.rms_px:.3f} px, {len(res.used)} boards")  # fmt: skip
    assert len(res.used) == 10
    assert abs(ex) < 0.005 and abs(ey) < 0.005


def test_calibrate_camera_command_writes_a_rig(tmp_path, capsys) -> None:
    out = tmp_path / "rig.yaml"
    code = main(["calibrate-camera", "--synthesize", str(tmp_path / "boards"), "--views", "6",
                 "--out", str(out)])  # fmt: skip
    text = capsys.readouterr().out
    assert code == 0, text
    assert "reprojection rms" in text
    rig = load_rig(out)
    assert abs(rig.camera.fx_px / 500.0 - 1) < 0.005


def test_calibrate_camera_names_unreadable_images(tmp_path, capsys) -> None:
    bad = tmp_path / "not_an_image.png"
    bad.write_text("hello")
    assert main(["calibrate-camera", str(bad)]) == 2
    assert str(bad) in capsys.readouterr().err
