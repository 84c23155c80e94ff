"""The learned tracker's input: the current simulator state and the next reference frames,
all in the current root's heading frame, vectorised over frames.

For one control step k (the expert's step k tracks reference frame k) the input is

=========================  =========  ====================================================
part                       dims       meaning
=========================  =========  ====================================================
state                      358        ``harness.sim.state`` of the current frame (heading frame)
joint angles               69         the current hinge angles (qpos[7:]): the PD targets'
                                      own coordinates, which the state holds only as 6D
                                      body orientations
per reference frame j      154 each   for the frames k, k+1, ..., k+future-1 (clipped at the
                                      clip's end):
  body positions           72         the 24 reference body origins minus the current root,
                                      in the current heading frame
  root orientation         6          the reference root's 6D tan-norm in that frame
  joint angles             69         the reference hinge angles
  root velocity            6          the reference root's linear and angular velocity in
                                      that frame
  airborne                 1          1 where the reference's geometry is all above the floor
                                      (``Reference.lowest > AIRBORNE_M``): a flight
=========================  =========  ====================================================

Everything is relative to the current root's position and heading, so a yaw rotation and a
horizontal translation of the body and its reference together leave the features unchanged
(tested).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.expert.reference import AIRBORNE_M, Reference
from harness.sim import rotations as rot
from harness.sim.pose import NQ, NV
from harness.sim.state import ACTION_DIM, STATE_DIM

NUM_BODIES = 24
FRAME_DIM = 3 * NUM_BODIES + 6 + ACTION_DIM + 6 + 1  # 154


def feature_dim(future: int) -> int:
    """Width of the input with ``future`` reference frames: 358 + 69 + 154 future."""
    return STATE_DIM + ACTION_DIM + FRAME_DIM * future


@dataclass
class RefFrames:
    """Reference frames gathered for N steps, K frames each (k, k+1, ..., k+K-1).

    qpos (N, K, 76), qvel (N, K, 75), body_pos (N, K, 24, 3) global, airborne (N, K) bool.
    """

    qpos: np.ndarray
    qvel: np.ndarray
    body_pos: np.ndarray
    airborne: np.ndarray


class RefTable:
    """The reference arrays of many clips concatenated, for gathering any (clip, step) at once.

    qpos (F, 76), qvel (F, 75), body_pos (F, 24, 3), airborne (F,) over all F frames of the
    clips in order; ``offsets`` (C,) and ``lengths`` (C,) per clip; ``index`` clip id -> row.
    float32 to hold a whole library (about 600k frames) in memory.
    """

    def __init__(self, ids: list[str], refs: list[Reference]):
        self.ids = list(ids)
        self.index = {c: i for i, c in enumerate(self.ids)}
        self.lengths = np.array([r.num_frames for r in refs], np.int64)
        self.offsets = np.concatenate([[0], np.cumsum(self.lengths)[:-1]]).astype(np.int64)

        def cat(get, dtype=np.float32):
            return np.concatenate([np.asarray(get(r), dtype) for r in refs]) if refs else np.zeros((0,))

        self.qpos = cat(lambda r: r.qpos)
        self.qvel = cat(lambda r: r.qvel)
        self.body_pos = cat(lambda r: r.body_pos)
        self.airborne = cat(airborne_of, bool)

    def gather(self, clip: np.ndarray, k: np.ndarray, future: int) -> RefFrames:
        """Frames k..k+future-1 of clip rows ``clip`` (N,) at steps ``k`` (N,), each clipped
        to its clip's last frame."""
        clip, k = np.asarray(clip, np.int64), np.asarray(k, np.int64)
        j = np.minimum(k[:, None] + np.arange(future)[None], self.lengths[clip][:, None] - 1)
        rows = self.offsets[clip][:, None] + j
        return RefFrames(self.qpos[rows], self.qvel[rows], self.body_pos[rows], self.airborne[rows])


def airborne_of(ref: Reference) -> np.ndarray:
    """(T,) bool: the reference's flight frames (all its geometry above ``AIRBORNE_M``)."""
    if ref.lowest is None:
        return np.zeros(ref.num_frames, bool)
    return np.asarray(ref.lowest) > AIRBORNE_M


def frames_of(ref: Reference, k: int, future: int, airborne: np.ndarray | None = None) -> RefFrames:
    """Frames k..k+future-1 of one reference (clipped to its last frame), as a batch of one."""
    j = np.minimum(k + np.arange(future), ref.num_frames - 1)
    air = airborne_of(ref) if airborne is None else airborne
    return RefFrames(ref.qpos[j][None], ref.qvel[j][None], ref.body_pos[j][None], air[j][None])


def heading_of(qpos: np.ndarray) -> np.ndarray:
    """(N, 76) -> (N, 3, 3): rotation from the world to the root's heading frame (its yaw
    only), as ``harness.sim.state.heading_inverse`` takes it from the pelvis orientation."""
    return rot.yaw_mat(-rot.heading_angle(np.asarray(qpos, np.float64)[:, 3:7]))


def tracking_features(state: np.ndarray, qpos: np.ndarray, ref: RefFrames) -> np.ndarray:
    """(N, 358) states, (N, 76) simulator qpos of the same frames and their reference frames
    (N, K, ...) -> (N, feature_dim(K)) float32 features (module docstring)."""
    state = np.asarray(state, np.float64)
    qpos = np.asarray(qpos, np.float64)
    n, k = ref.airborne.shape
    if state.shape != (n, STATE_DIM) or qpos.shape != (n, NQ) or ref.qvel.shape[-1] != NV:
        raise ValueError(
            f"features: state {state.shape}, qpos {qpos.shape}, reference {ref.qpos.shape}: "
            f"expected ({n}, {STATE_DIM}), ({n}, {NQ}) and ({n}, K, {NQ})"
        )
    inv = heading_of(qpos)  # (N, 3, 3)
    root = qpos[:, None, None, :3]
    pos = np.einsum("nij,nkbj->nkbi", inv, np.asarray(ref.body_pos, np.float64) - root)
    ref_rot = rot.quat_to_mat(np.asarray(ref.qpos[..., 3:7], np.float64))  # (N, K, 3, 3) world
    orient = rot.mat_to_tan_norm(np.einsum("nij,nkjl->nkil", inv, ref_rot))
    qvel = np.asarray(ref.qvel, np.float64)
    lin = np.einsum("nij,nkj->nki", inv, qvel[..., 0:3])  # the free joint's linear velocity: world
    # its angular velocity is in the root's own frame: to the world, then to the heading frame
    ang = np.einsum("nij,nkjl,nkl->nki", inv, ref_rot, qvel[..., 3:6])
    per_frame = np.concatenate(
        [pos.reshape(n, k, -1), orient, np.asarray(ref.qpos[..., 7:], np.float64), lin, ang,
         np.asarray(ref.airborne, np.float64)[..., None]],
        axis=-1,
    )  # fmt: skip
    return np.concatenate([state, qpos[:, 7:], per_frame.reshape(n, -1)], axis=1).astype(np.float32)
