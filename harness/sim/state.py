"""The paper's 358-d humanoid state, defined once.

s = (h, p, r, v, w), all in the *heading frame*: the frame at the root that shares
the root's yaw (heading of the pelvis x axis on the floor) but has no pitch or roll.

=========  =====  ==========================================================
slice      dims   meaning
=========  =====  ==========================================================
h          1      root (pelvis) height above the floor, metres
p          69     the 23 non-root body origins minus the root position
r          144    the 24 body orientations as 6D "tan-norm" (R e_x, R e_z)
v          72     the 24 body-origin linear velocities, m/s
w          72     the 24 body angular velocities, rad/s
=========  =====  ==========================================================

Bodies are in skeleton.BODY_NAMES order. The layout is HumEnv's self-observation
(and PHC's max-coordinate observation without its root-height-free variant). The
state is invariant to yaw rotations and horizontal translations of the whole body.
"""

from __future__ import annotations

import numpy as np

from harness.sim import rotations as rot
from harness.sim import skeleton as sk

STATE_DIM = 1 + 3 * sk.NUM_JOINTS + 6 * sk.NUM_BODIES + 3 * sk.NUM_BODIES * 2  # 358
ACTION_DIM = sk.NUM_ACTUATORS  # 69

_n, _j = sk.NUM_BODIES, sk.NUM_JOINTS
#: Named slices into the state vector.
LAYOUT: dict[str, slice] = {
    "root_height": slice(0, 1),
    "body_pos": slice(1, 1 + 3 * _j),
    "body_rot6d": slice(1 + 3 * _j, 1 + 3 * _j + 6 * _n),
    "body_linvel": slice(1 + 3 * _j + 6 * _n, 1 + 3 * _j + 9 * _n),
    "body_angvel": slice(1 + 3 * _j + 9 * _n, STATE_DIM),
}
assert STATE_DIM == 358 and LAYOUT["body_angvel"].stop == STATE_DIM


def heading_inverse(root_mat: np.ndarray) -> np.ndarray:
    """(..., 3, 3) root orientation -> (..., 3, 3) rotation from world to heading frame."""
    yaw = np.arctan2(root_mat[..., 1, 0], root_mat[..., 0, 0])
    return rot.yaw_mat(-yaw)


def compute_state(
    body_pos: np.ndarray,
    body_mat: np.ndarray,
    body_linvel: np.ndarray,
    body_angvel: np.ndarray,
) -> np.ndarray:
    """World-frame body quantities -> (..., 358) states (float64).

    Args:
        body_pos: (..., 24, 3) body origins in the world.
        body_mat: (..., 24, 3, 3) body orientations (world from body).
        body_linvel: (..., 24, 3) linear velocities of the body origins, world frame.
        body_angvel: (..., 24, 3) angular velocities, world frame.
    Any leading axes (environments, time) are kept.
    """
    inv = heading_inverse(body_mat[..., 0, :, :])  # (..., 3, 3)
    root = body_pos[..., 0:1, :]
    rel = np.einsum("...ij,...bj->...bi", inv, body_pos[..., 1:, :] - root)
    local_mat = np.einsum("...ij,...bjk->...bik", inv, body_mat)
    linvel = np.einsum("...ij,...bj->...bi", inv, body_linvel)
    angvel = np.einsum("...ij,...bj->...bi", inv, body_angvel)
    lead = body_pos.shape[:-2]
    return np.concatenate(
        [
            body_pos[..., 0, 2:3],
            rel.reshape(lead + (-1,)),
            rot.mat_to_tan_norm(local_mat).reshape(lead + (-1,)),
            linvel.reshape(lead + (-1,)),
            angvel.reshape(lead + (-1,)),
        ],
        axis=-1,
    )


def split_state(state: np.ndarray) -> dict[str, np.ndarray]:
    """(..., 358) -> named parts with per-body shapes, e.g. body_pos (..., 23, 3)."""
    lead = state.shape[:-1]
    return {
        "root_height": state[..., LAYOUT["root_height"]][..., 0],
        "body_pos": state[..., LAYOUT["body_pos"]].reshape(lead + (_j, 3)),
        "body_rot6d": state[..., LAYOUT["body_rot6d"]].reshape(lead + (_n, 6)),
        "body_linvel": state[..., LAYOUT["body_linvel"]].reshape(lead + (_n, 3)),
        "body_angvel": state[..., LAYOUT["body_angvel"]].reshape(lead + (_n, 3)),
    }


def body_velocities(
    body_pos: np.ndarray, cvel: np.ndarray, subtree_com_root: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo cvel -> world-frame (linear velocity at body origin, angular velocity).

    cvel (..., 24, 6) is [angular, linear] at the centre of mass of the kinematic
    tree (subtree_com of the root, (..., 3)), in world orientation; moving the
    reference point to the body origin adds w x (x_body - x_com).
    """
    ang = cvel[..., :3]
    lin = cvel[..., 3:] + np.cross(ang, body_pos - subtree_com_root[..., None, :])
    return lin, ang


def joint_angles(state: np.ndarray, prior_mean: np.ndarray, prior_std: np.ndarray) -> np.ndarray:
    """(..., 358) states -> (..., 69) hinge angles (actuator order), float64.

    Each body's rotation relative to its parent is read from the 6D orientations and split
    into its intrinsic XYZ angles. Every rotation has two such decompositions, (a, b, c) and
    (a + pi, pi - b, c + pi); the knees bend past 90 degrees about their middle axis and the
    shoulders reach past 90 degrees about the outer ones, so neither "middle angle in
    [-pi/2, pi/2]" nor "smallest angles" is right for every joint. The decomposition kept is
    the one nearer (in prior_std units) to ``prior_mean``: (69,) typical angles, e.g. the
    dataset's action mean and std. On the default Phys-GT this recovers qpos to 3e-5 rad on
    every one of 800k frames checked.
    """
    r = rot.tan_norm_to_mat(split_state(np.asarray(state, dtype=np.float64))["body_rot6d"])
    rel = np.einsum("...bji,...bjk->...bik", r[..., sk.PARENT_INDEX[1:], :, :], r[..., 1:, :, :])
    e = rot.mat_to_euler_xyz(rel)  # (..., 23, 3)
    alt = e + np.array([np.pi, 0.0, np.pi])
    alt[..., 1] = np.pi - e[..., 1]
    alt = (alt + np.pi) % (2 * np.pi) - np.pi
    mean = np.asarray(prior_mean, dtype=np.float64).reshape(_j, 3)
    std = np.maximum(np.asarray(prior_std, dtype=np.float64).reshape(_j, 3), 1e-2)

    def dist(x):
        return ((((x - mean + np.pi) % (2 * np.pi) - np.pi) / std) ** 2).sum(-1)

    out = np.where((dist(alt) < dist(e))[..., None], alt, e)
    return out.reshape(out.shape[:-2] + (ACTION_DIM,))
