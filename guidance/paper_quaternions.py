"""Quaternion helpers of the paper's problem (``guidance.paper``), vectorised over a leading axis.

Scalar-first quaternions; G = (East, South, Down) is the paper's attitude reference frame.
"""

from __future__ import annotations

import math

import numpy as np


def dcm_GB(q: np.ndarray) -> np.ndarray:
    """C_GB (N, 3, 3) from scalar-first q (N, 4) (not renormalised): v_G = C_GB v_B."""
    q0, q1, q2, q3 = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack(
        [
            np.stack([q0**2 + q1**2 - q2**2 - q3**2, 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2)], -1),
            np.stack([2 * (q1 * q2 + q0 * q3), q0**2 - q1**2 + q2**2 - q3**2, 2 * (q2 * q3 - q0 * q1)], -1),
            np.stack([2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), q0**2 - q1**2 - q2**2 + q3**2], -1),
        ],
        axis=1,
    )


def omega_matrix(w: np.ndarray) -> np.ndarray:
    """Omega(omega_B) (N, 4, 4) of eq. 6: q_dot = 0.5 Omega q."""
    wx, wy, wz = w[:, 0], w[:, 1], w[:, 2]
    z = np.zeros_like(wx)
    return np.stack(
        [
            np.stack([z, -wx, -wy, -wz], -1),
            np.stack([wx, z, wz, -wy], -1),
            np.stack([wy, -wz, z, wx], -1),
            np.stack([wz, wy, -wx, z], -1),
        ],
        axis=1,
    )


def xi_matrix(q: np.ndarray) -> np.ndarray:
    """Xi(q) (N, 4, 3) with Omega(w) q = Xi(q) w."""
    q0, q1, q2, q3 = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack(
        [
            np.stack([-q1, -q2, -q3], -1),
            np.stack([q0, -q3, q2], -1),
            np.stack([q3, q0, -q1], -1),
            np.stack([-q2, q1, q0], -1),
        ],
        axis=1,
    )


def q_G_to_NED(q_GB: np.ndarray) -> np.ndarray:
    """q_{B|G} (N, 4) -> q_{B|NED} (N, 4): q_NB = q_NG (x) q_GB, G = East-South-Down."""
    # C_NG maps (E, S, D) components to (N, E, D): +90 deg about Down (heading East).
    a = np.array([1.0, 0.0, 0.0, 1.0]) / math.sqrt(2.0)
    p0, pv = a[0], a[1:]
    r0, rv = q_GB[:, :1], q_GB[:, 1:]
    return np.hstack([p0 * r0 - rv @ pv[:, None], p0 * rv + r0 * pv + np.cross(pv, rv)])


def skew(v: np.ndarray) -> np.ndarray:
    z = np.zeros(v.shape[0])
    return np.stack(
        [
            np.stack([z, -v[:, 2], v[:, 1]], -1),
            np.stack([v[:, 2], z, -v[:, 0]], -1),
            np.stack([-v[:, 1], v[:, 0], z], -1),
        ],
        axis=1,
    )
