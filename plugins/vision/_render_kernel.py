"""The simulated camera's per-pixel shading as one numba pass (private).

Equal to :meth:`StructuredLightRenderer.surface` followed by
:meth:`LightPlaneProjector.irradiance` and the albedo (the numpy reference; a test compares
them), in one loop without temporaries, evaluating the planes' Gaussians only within 7 sigma
(about 60 -> 8 ms per 640 x 480 frame). It lives
in the plugin, not ``framework/kernels``, because it belongs to the vision plugin only.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def shade(
    t_side: np.ndarray,  # (n_bearings,) horizontal distance to an obstacle side, inf: none
    index: np.ndarray,  # (rows, cols) bearing index of each pixel
    slope: np.ndarray,  # (rows, cols) dz per metre of horizontal distance
    cos_sin: np.ndarray,  # (rows, cols, 2) horizontal unit direction, vehicle frame
    camera: np.ndarray,  # (3,) camera centre, vehicle frame
    proj_pos: np.ndarray,  # (3,) projector centre, vehicle frame
    proj_rot: np.ndarray,  # (3, 3) vehicle-from-projector rotation
    elevations: np.ndarray,  # (k,) radians
    params: np.ndarray,  # obstacle height, max range, wall, floor albedo, ambient, power,
    # falloff, 1 / (2 thickness^2), half fan (radians)
) -> np.ndarray:
    h_obst, max_r, a_wall, a_floor, ambient, power, falloff, inv2s2, half_fan = params
    rows, cols = index.shape
    tan_fan = math.tan(half_fan)
    sigma7 = 7.0 / math.sqrt(2.0 * inv2s2)
    tan_lo = np.tan(np.maximum(elevations - sigma7, -1.5))
    tan_hi = np.tan(np.minimum(elevations + sigma7, 1.5))
    out = np.zeros((rows, cols), np.float32)
    for i in range(rows):
        for j in range(cols):
            s = slope[i, j]
            ts = t_side[index[i, j]]
            zs = camera[2] + s * ts
            tf = camera[2] / -s if s < 0 else np.inf
            if math.isfinite(ts) and zs >= 0.0 and zs <= h_obst and ts <= tf:
                t, z, albedo = ts, zs, a_wall
            elif math.isfinite(tf) and tf <= max_r:
                t, z, albedo = tf, 0.0, a_floor
            else:
                continue
            dx = camera[0] + t * cos_sin[i, j, 0] - proj_pos[0]
            dy = camera[1] + t * cos_sin[i, j, 1] - proj_pos[1]
            dz = z - proj_pos[2]
            qx = dx * proj_rot[0, 0] + dy * proj_rot[1, 0] + dz * proj_rot[2, 0]
            qy = dx * proj_rot[0, 1] + dy * proj_rot[1, 1] + dz * proj_rot[2, 1]
            qz = dx * proj_rot[0, 2] + dy * proj_rot[1, 2] + dz * proj_rot[2, 2]
            irr = 0.0
            if qx > 0 and abs(qy) <= qx * tan_fan:
                ratio = qz / qx
                acc = 0.0
                for k in range(len(elevations)):
                    # only near a plane is the Gaussian worth evaluating (beyond 7 sigma it
                    # is below 3e-11 of the peak)
                    if tan_lo[k] <= ratio <= tan_hi[k]:
                        d = math.atan(ratio) - elevations[k]
                        acc += math.exp(-d * d * inv2s2)
                if acc > 0.0:
                    dist = max(math.sqrt(qx * qx + qy * qy + qz * qz), 0.05)
                    irr = power * acc * dist ** (-falloff)
            out[i, j] = albedo * (ambient + irr)
    return out
