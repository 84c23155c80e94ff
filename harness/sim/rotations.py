"""Vectorised rotation helpers (numpy). Every function broadcasts over leading axes.

Conventions: quaternions are (w, x, y, z) as in MuJoCo; matrices act on column
vectors (v_world = R @ v_body); Euler angles are intrinsic "XYZ", R = Rx(a) Ry(b) Rz(c),
which is what three nested hinges on x, y, z produce.
"""

from __future__ import annotations

import numpy as np


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """(..., 4) wxyz -> (..., 3, 3). The quaternion need not be unit-norm."""
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    out = np.empty(q.shape[:-1] + (3, 3), dtype=q.dtype)
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - w * z)
    out[..., 0, 2] = 2 * (x * z + w * y)
    out[..., 1, 0] = 2 * (x * y + w * z)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - w * x)
    out[..., 2, 0] = 2 * (x * z - w * y)
    out[..., 2, 1] = 2 * (y * z + w * x)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def mat_to_quat(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 4) wxyz with w >= 0 (Shepperd's method, branch-free)."""
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # four candidate (unnormalised) quaternions; pick the best-conditioned per item
    cands = np.stack(
        [
            np.stack([1 + m00 + m11 + m22, m[..., 2, 1] - m[..., 1, 2],
                      m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1),
            np.stack([m[..., 2, 1] - m[..., 1, 2], 1 + m00 - m11 - m22,
                      m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1),
            np.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0],
                      1 - m00 + m11 - m22, m[..., 1, 2] + m[..., 2, 1]], -1),
            np.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0],
                      m[..., 1, 2] + m[..., 2, 1], 1 - m00 - m11 + m22], -1),
        ],
        axis=-2,
    )  # fmt: skip
    diag = np.stack([m00 + m11 + m22, m00, m11, m22], -1)
    best = np.argmax(diag, axis=-1)[..., None, None]
    q = np.take_along_axis(cands, np.broadcast_to(best, best.shape[:-1] + (4,)), -2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return q * np.where(q[..., :1] < 0, -1.0, 1.0)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of (..., 4) wxyz quaternions."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def heading_angle(q: np.ndarray) -> np.ndarray:
    """Yaw of the body's x axis projected on the floor, (..., 4) -> (...)."""
    w, x, y, z = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    # x axis of R(q) is column 0: (1-2(y^2+z^2), 2(xy+wz), 2(xz-wy))
    return np.arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))


def yaw_mat(yaw: np.ndarray) -> np.ndarray:
    """Rotation about world z by yaw, (...) -> (..., 3, 3)."""
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.zeros(np.shape(yaw) + (3, 3))
    out[..., 0, 0], out[..., 0, 1] = c, -s
    out[..., 1, 0], out[..., 1, 1] = s, c
    out[..., 2, 2] = 1.0
    return out


def mat_to_tan_norm(m: np.ndarray) -> np.ndarray:
    """6D rotation, (..., 3, 3) -> (..., 6): the rotated x axis then the rotated z axis.

    This is PHC/HumEnv's "tan-norm" encoding (tangent = R e_x, normal = R e_z).
    """
    return np.concatenate([m[..., :, 0], m[..., :, 2]], axis=-1)


def tan_norm_to_mat(v: np.ndarray) -> np.ndarray:
    """Inverse of mat_to_tan_norm by Gram-Schmidt; accepts non-orthonormal input."""
    x = v[..., 0:3]
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    z = v[..., 3:6]
    z = z - np.sum(z * x, axis=-1, keepdims=True) * x
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def euler_xyz_to_mat(e: np.ndarray) -> np.ndarray:
    """Intrinsic XYZ Euler angles (..., 3) -> R = Rx(a) Ry(b) Rz(c), (..., 3, 3)."""
    ca, cb, cc = np.cos(e[..., 0]), np.cos(e[..., 1]), np.cos(e[..., 2])
    sa, sb, sc = np.sin(e[..., 0]), np.sin(e[..., 1]), np.sin(e[..., 2])
    out = np.empty(e.shape[:-1] + (3, 3))
    out[..., 0, 0] = cb * cc
    out[..., 0, 1] = -cb * sc
    out[..., 0, 2] = sb
    out[..., 1, 0] = ca * sc + sa * sb * cc
    out[..., 1, 1] = ca * cc - sa * sb * sc
    out[..., 1, 2] = -sa * cb
    out[..., 2, 0] = sa * sc - ca * sb * cc
    out[..., 2, 1] = sa * cc + ca * sb * sc
    out[..., 2, 2] = ca * cb
    return out


def mat_to_euler_xyz(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> intrinsic XYZ angles (..., 3), middle angle in [-pi/2, pi/2]."""
    b = np.arcsin(np.clip(m[..., 0, 2], -1.0, 1.0))
    a = np.arctan2(-m[..., 1, 2], m[..., 2, 2])
    c = np.arctan2(-m[..., 0, 1], m[..., 0, 0])
    return np.stack([a, b, c], axis=-1)


def euler_xyz_continuous(e: np.ndarray) -> np.ndarray:
    """Make a (T, ..., 3) sequence of XYZ Euler angles continuous in time.

    Every rotation has two XYZ decompositions, (a, b, c) and (a + pi, pi - b, c + pi);
    ``mat_to_euler_xyz`` always returns the one with |b| <= pi/2, which flips when a
    joint bends past 90 degrees about its middle axis (a deep knee bend). Frame by
    frame this picks the decomposition closest to the previous frame (the first frame:
    the one with the smaller angles), then unwraps 2 pi jumps.
    """
    e = np.asarray(e, dtype=np.float64)
    alt = e + np.array([np.pi, 0.0, np.pi])
    alt[..., 1] = np.pi - e[..., 1]
    alt = (alt + np.pi) % (2 * np.pi) - np.pi
    out = np.empty_like(e)

    def wrapped_dist(x, y):
        d = (x - y + np.pi) % (2 * np.pi) - np.pi
        return np.abs(d).sum(-1)

    first_alt = np.abs(alt[0]).max(-1) < np.abs(e[0]).max(-1)
    out[0] = np.where(first_alt[..., None], alt[0], e[0])
    for t in range(1, len(e)):
        use_alt = wrapped_dist(alt[t], out[t - 1]) < wrapped_dist(e[t], out[t - 1])
        out[t] = np.where(use_alt[..., None], alt[t], e[t])
    return np.unwrap(out, axis=0)


def axis_angle_to_mat(aa: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) (axis * angle, radians) -> (..., 3, 3) by Rodrigues."""
    theta = np.linalg.norm(aa, axis=-1, keepdims=True)
    safe = np.where(theta > 1e-12, theta, 1.0)
    k = aa / safe
    kx, ky, kz = np.moveaxis(k, -1, 0)
    zero = np.zeros_like(kx)
    kmat = np.stack(
        [np.stack([zero, -kz, ky], -1), np.stack([kz, zero, -kx], -1),
         np.stack([-ky, kx, zero], -1)], axis=-2,
    )  # fmt: skip
    s = np.sin(theta)[..., None]
    c = np.cos(theta)[..., None]
    eye = np.broadcast_to(np.eye(3), kmat.shape)
    return eye + s * kmat + (1 - c) * (kmat @ kmat)


def mat_to_axis_angle(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> rotation vectors (..., 3), angle in [0, pi]."""
    q = mat_to_quat(m)
    v = q[..., 1:]
    sin_half = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2 * np.arctan2(sin_half, q[..., :1])
    return np.where(sin_half > 1e-12, v / np.where(sin_half > 1e-12, sin_half, 1.0) * angle, 2 * v)
