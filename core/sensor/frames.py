"""Reference frames and rotations shared by every push-broom model (one place for them).

Orbital frame R_o (the paper's Section IV-B-5)
    From the ECEF position ``p`` and the **Earth-fixed** velocity ``v`` of the projection centre:
    ``z_o = p / |p|`` (radial, Earth centre -> satellite), ``y_o = (p x v) / |p x v|``
    (= ``z_o x x_o``, left of the track), ``x_o = y_o x z_o`` (in the (p, v) plane, towards the
    motion). ``R_o`` has the rows ``x_o, y_o, z_o`` (ECEF components): it maps ECEF vectors to
    orbital-frame components, ``d_orb = R_o @ d_ecef``. Using the Earth-fixed velocity is what an
    EGSM recovered from RPCs does (orbit polynomial in ECEF and its derivative), and it makes
    ``x_o`` follow the ground track (an implicitly yaw-steered platform).

Rotation order
    ``rotation_matrix(roll, pitch, yaw) = Rx(roll) @ Ry(pitch) @ Rz(yaw)`` with the active
    right-hand rotations ``Rx(a) = [[1,0,0],[0,c,-s],[0,s,c]]``, ``Ry(a) = [[c,0,s],[0,1,0],
    [-s,0,c]]``, ``Rz(a) = [[c,-s,0],[s,c,0],[0,0,1]]``. It maps orbital-frame components to
    sensor components. The viewing direction (sensor ``-z``) in the orbital frame is, with yaw 0,
    ``(sin(pitch) cos(roll), -sin(roll), -cos(pitch) cos(roll))``: **positive pitch looks forward**
    (along the motion), **positive roll looks to the right of the track** (towards ``-y_o``).
    A small roll ``d`` moves the image by ``+f d`` pixels in sample, a small pitch ``d`` by about
    ``-f d`` along the scan-plane normal (i.e. in line).
"""

from __future__ import annotations

import numpy as np


def rotation_matrix(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """``Rx(roll) @ Ry(pitch) @ Rz(yaw)`` for arrays of angles (rad); shape ``(n, 3, 3)``."""
    r, p, y = (np.atleast_1d(np.asarray(a, dtype=float)).ravel() for a in (roll, pitch, yaw))
    r, p, y = np.broadcast_arrays(r, p, y)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    m = np.empty((r.size, 3, 3))
    # Rx @ Ry
    # Rx = [[1,0,0],[0,cr,-sr],[0,sr,cr]], Ry = [[cp,0,sp],[0,1,0],[-sp,0,cp]]
    # Rx@Ry = [[cp,0,sp],[sr*sp,cr,-sr*cp],[-cr*sp,sr,cr*cp]]
    # (Rx@Ry)@Rz, Rz = [[cy,-sy,0],[sy,cy,0],[0,0,1]]
    m[:, 0, 0] = cp * cy
    m[:, 0, 1] = -cp * sy
    m[:, 0, 2] = sp
    m[:, 1, 0] = sr * sp * cy + cr * sy
    m[:, 1, 1] = -sr * sp * sy + cr * cy
    m[:, 1, 2] = -sr * cp
    m[:, 2, 0] = -cr * sp * cy + sr * sy
    m[:, 2, 1] = cr * sp * sy + sr * cy
    m[:, 2, 2] = cr * cp
    return m


def angles_from_matrix(m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`rotation_matrix` (|pitch| < 90 deg): (roll, pitch, yaw) radians."""
    m = np.asarray(m, float).reshape(-1, 3, 3)
    pitch = np.arcsin(np.clip(m[:, 0, 2], -1.0, 1.0))
    roll = np.arctan2(-m[:, 1, 2], m[:, 2, 2])
    yaw = np.arctan2(-m[:, 0, 1], m[:, 0, 0])
    return roll, pitch, yaw


def orbital_frame(position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """``R_o`` (n, 3, 3), rows x_o, y_o, z_o in ECEF (maps ECEF -> orbital), from (n, 3) p, v."""
    p = np.asarray(position, float).reshape(-1, 3)
    v = np.asarray(velocity, float).reshape(-1, 3)
    z = p / np.linalg.norm(p, axis=1, keepdims=True)
    y = np.cross(p, v)
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=1)
