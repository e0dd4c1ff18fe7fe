"""``gridfuse calibrate-camera IMAGES... --pattern 9x6 --square-m 0.025 --out RIG.yaml``.

Finds the chessboard in each image, calibrates the camera (OpenCV), prints the intrinsics,
the reprojection error and the images where the board was not found, and writes a rig
file (:class:`plugins.vision.rig.RigConfig`) with the fitted camera; the mounting and the
projector are copied from ``--rig`` (default: the default rig). ``--synthesize DIR``
first writes synthetic chessboard images of the default camera there (a demonstration).
The plugin registers it as :data:`COMMAND` (hook ``gridfuse_register_commands``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np
import yaml

from framework.config.errors import ConfigError
from framework.registry import Command
from plugins.vision.calibration import calibrate, render_chessboard, synthetic_views
from plugins.vision.rig import load_rig

HELP = "calibrate the vision camera from chessboard images (intrinsics + distortion)"


def _pattern(text: str) -> tuple[int, int]:
    try:
        cols, rows = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"pattern {text!r}: expected COLSxROWS, e.g. 9x6"
        ) from None
    if cols < 2 or rows < 2:
        raise argparse.ArgumentTypeError(f"pattern {text!r}: need at least 2x2 inner corners")
    return cols, rows


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("images", nargs="*", help="chessboard images (any format OpenCV reads)")
    parser.add_argument("--pattern", type=_pattern, default=(9, 6), help="inner corners, 9x6")
    parser.add_argument("--square-m", type=float, default=0.025, help="square side, metres")
    parser.add_argument("--rig", help="rig YAML to take the mounting and projector from")
    parser.add_argument("--out", help="rig YAML to write with the fitted camera")
    parser.add_argument("--synthesize", metavar="DIR", help="first write synthetic boards here")
    parser.add_argument("--views", type=int, default=12, help="synthetic views (--synthesize)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the synthetic views")


def synthesize(directory: Path, n_views: int, pattern: tuple[int, int], square_m: float,
               seed: int) -> list[Path]:  # fmt: skip
    """Write ``n_views`` synthetic chessboard PNGs of the default camera; their paths."""
    cam, _ = load_rig(None).build()
    rng = np.random.default_rng(seed)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, (rvec, tvec) in enumerate(synthetic_views(n_views, pattern, square_m, rng)):
        img = render_chessboard(cam.intrinsics, rvec, tvec, pattern, square_m, rng)
        p = directory / f"board_{i:02d}.png"
        cv2.imwrite(str(p), img)
        paths.append(p)
    return paths


def run(args: argparse.Namespace) -> int:
    paths = [Path(p) for p in args.images]
    if args.synthesize:
        paths += synthesize(Path(args.synthesize), args.views, args.pattern, args.square_m,
                            args.seed)  # fmt: skip
    images = {}
    for p in paths:
        img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        if img is None:
            print(f"gridfuse calibrate-camera: {p}: cannot read the image", file=sys.stderr)
            return 2
        images[str(p)] = img
    try:
        base = load_rig(args.rig)
        result = calibrate(images, args.pattern, args.square_m)
    except (ConfigError, ValueError, OSError) as exc:
        print(f"gridfuse calibrate-camera: {exc}", file=sys.stderr)
        return 2
    k = result.intrinsics
    print(f"images used      {len(result.used)} of {len(images)}")
    for name in result.rejected:
        print(f"board not found  {name}")
    print(f"fx, fy (px)      {k.fx_px:.3f}, {k.fy_px:.3f}")
    print(f"cx, cy (px)      {k.cx_px:.3f}, {k.cy_px:.3f}")
    print("distortion       " + ", ".join(f"{d:.5f}" for d in k.distortion))
    print(f"reprojection rms {result.rms_px:.4f} px")
    if args.out:
        cam = base.camera.model_copy(
            update={
                "width_px": k.width_px, "height_px": k.height_px, "fx_px": k.fx_px,
                "fy_px": k.fy_px, "cx_px": k.cx_px, "cy_px": k.cy_px,
                "distortion": k.distortion,
            }
        )  # fmt: skip
        rig = base.model_copy(update={"camera": cam})
        Path(args.out).write_text(yaml.safe_dump(rig.model_dump(mode="json"), sort_keys=False))
        print(f"rig written      {args.out}")
    return 0


COMMAND = Command(name="calibrate-camera", help=HELP, configure=configure, run=run)
