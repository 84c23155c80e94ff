"""Centre-of-mass planning from a zero-moment-point reference (cart-table model).

Kajita et al. (2003) model the body as a cart of height z on a table: the ZMP is
p = x - z / (g + z'') x''. Instead of preview control we solve for the whole clip at
once (the clip is known in advance): least squares over the CoM trajectory x(t) of

    sum_k w_k |p_k(x) - p_ref_k|^2  +  lambda sum_k |x'''_k|^2

with the start at rest at ``x0`` and the end at rest, and x'' = 0 in flight frames
(ballistic, no support). Solved on a 4x finer time grid than the clip for accuracy.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

G = 9.81


def _interp(values: np.ndarray, n_fine: int) -> np.ndarray:
    t_coarse = np.linspace(0.0, 1.0, len(values))
    t_fine = np.linspace(0.0, 1.0, n_fine)
    if values.ndim == 1:
        return np.interp(t_fine, t_coarse, values)
    return np.stack([np.interp(t_fine, t_coarse, values[:, i]) for i in range(values.shape[1])], -1)


def plan_com_xy(
    zmp_ref: np.ndarray,
    com_z: np.ndarray,
    flight: np.ndarray,
    x0: np.ndarray,
    fps: float,
    weight: np.ndarray | None = None,
    jerk_weight: float = 1e-6,
    upsample: int = 4,
) -> np.ndarray:
    """CoM xy trajectory (T, 2) whose cart-table ZMP follows ``zmp_ref`` (T, 2).

    Args:
        com_z: (T,) CoM height (m); its second derivative enters the model.
        flight: (T,) bool, no contact: the CoM moves ballistically (x'' = 0).
        x0: (2,) CoM position at rest at the first frame.
        weight: (T,) per-frame weight of the ZMP term (default 1).
    """
    t = len(zmp_ref)
    n = (t - 1) * upsample + 1
    h = 1.0 / (fps * upsample)
    p = _interp(np.asarray(zmp_ref, dtype=np.float64), n)
    z = _interp(np.asarray(com_z, dtype=np.float64), n)
    fl = _interp(np.asarray(flight, dtype=np.float64), n) > 0.5
    w = _interp(np.ones(t) if weight is None else np.asarray(weight, dtype=np.float64), n)
    zdd = np.zeros(n)
    zdd[1:-1] = (z[2:] - 2 * z[1:-1] + z[:-2]) / h**2
    denom = G + zdd
    fl |= denom < 0.5  # numerically no support: treat as flight
    c = np.where(fl, 0.0, z / np.where(fl, 1.0, denom))

    k = np.arange(1, n - 1)
    m = len(k)
    fk = fl[k]
    # interior rows: cart-table ZMP (stance) or x'' = 0 with a large weight (flight)
    a = c[k] / h**2
    s_fl = 1e3 / h**2
    left = np.where(fk, s_fl, -w[k] * a)
    mid = np.where(fk, -2 * s_fl, w[k] * (1 + 2 * a))
    dyn_rows = np.repeat(np.arange(m), 3)
    dyn_cols = np.stack([k - 1, k, k + 1], -1).reshape(-1)
    dyn_vals = np.stack([left, mid, left], -1).reshape(-1)
    # jerk regularisation rows
    lam = np.sqrt(jerk_weight) / h**3
    j = np.arange(1, n - 2)
    reg_rows = m + np.repeat(np.arange(len(j)), 4)
    reg_cols = np.stack([j - 1, j, j + 1, j + 2], -1).reshape(-1)
    reg_vals = np.tile([-lam, 3 * lam, -3 * lam, lam], len(j))
    # boundary rows: at rest at x0 at the start (x_0 = x_1 = x0), at rest at the end
    big = 1e4
    r0 = m + len(j)
    bc_rows = np.array([r0, r0 + 1, r0 + 2, r0 + 2])
    bc_cols = np.array([0, 1, n - 1, n - 2])
    bc_vals = np.array([big, big, big, -big])
    n_rows = r0 + 3
    a_mat = sp.csr_matrix(
        (
            np.r_[dyn_vals, reg_vals, bc_vals],
            (np.r_[dyn_rows, reg_rows, bc_rows], np.r_[dyn_cols, reg_cols, bc_cols]),
        ),
        shape=(n_rows, n),
    )
    ata = (a_mat.T @ a_mat).tocsc()
    out = np.empty((n, 2))
    for axis in range(2):
        b = np.zeros(n_rows)
        b[:m] = np.where(fk, 0.0, w[k] * p[k, axis])
        b[r0] = b[r0 + 1] = big * x0[axis]
        out[:, axis] = spsolve(ata, a_mat.T @ b)
    return out[::upsample]


def multibody_zmp(model, qpos: np.ndarray, fps: float, data=None) -> tuple[np.ndarray, np.ndarray]:
    """The true ZMP of a motion: (T, 2) floor point where the contact wrench that the
    whole multibody motion needs (``mj_inverse`` on the unactuated root) has no
    horizontal moment, and (T,) the vertical contact force it needs (N).

    Unlike the cart-table ZMP this includes the angular momentum of swinging limbs.
    """
    import mujoco

    from harness.sim.pose import qvel_from_qpos
    from harness.sim.rotations import quat_to_mat

    data = data or mujoco.MjData(model)
    qvel = qvel_from_qpos(model, qpos, fps)
    qacc = np.gradient(qvel, 1.0 / fps, axis=0)
    root_wrench = np.zeros((len(qpos), 6))
    for t in range(len(qpos)):
        data.qpos[:], data.qvel[:], data.qacc[:] = qpos[t], qvel[t], qacc[t]
        mujoco.mj_inverse(model, data)
        root_wrench[t] = data.qfrc_inverse[:6]
    force = root_wrench[:, :3]
    torque = np.einsum("tij,tj->ti", quat_to_mat(qpos[:, 3:7]), root_wrench[:, 3:])  # free joint: body frame
    root = qpos[:, :3]
    fz = force[:, 2]
    safe = np.where(fz > 1e-6, fz, 1.0)
    zmp = np.stack(
        [
            root[:, 0] - (torque[:, 1] + root[:, 2] * force[:, 0]) / safe,
            root[:, 1] - (root[:, 2] * force[:, 1] - torque[:, 0]) / safe,
        ],
        -1,
    )
    zmp[fz <= 1e-6] = root[fz <= 1e-6, :2]
    return zmp, fz
