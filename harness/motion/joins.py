"""Two library clips joined into one reference: the first clip, a short transition, and a
clip of another family re-anchored where the first ended.

Why: a model that must follow a caption that changes mid-episode needs training windows in
which the caption has just changed. The library's three compositions (walk_then_wave,
turn_then_walk, squat_then_jump) give three such changes; a joined clip gives one between any
two families. ``harness collect --joins K`` has the expert track K joined clips per train clip
(episodes ``<clip>_j<k>``), so every kept join is one continuous physical rollout through the
change, and each episode carries where its second part starts and that part's captions
(``Episode.extra["join"]``), which MIND's ``switch_captions`` reads like a composition's
later segment (``harness.motion.segments``). The library itself, its clips and its data hash
stay as they are.

Choices (``join_clips``; ours, not from a paper): the second clip is turned about the vertical
so that its first heading is the first clip's last, and moved so that its first pelvis xy is
the first clip's last (its height kept: the library's clips start and end standing); between
them ``blend`` frames interpolate the pose (root orientation and every joint rotation by
slerp, pelvis height linearly) from the first clip's last frame to the moved second clip's
first, the pelvis xy held. The second part (its segment) starts at the transition: the caption
changes where the first behaviour has ended. The partner of ``<clip>_j<k>`` is drawn from
(seed, clip id, k): a family other than the clip's, uniformly, then one of its clips.
"""

from __future__ import annotations

import hashlib

import numpy as np

from harness.motion.clip import MotionClip
from harness.sim import rotations as rot

#: frames of the pose transition between the two clips (0.5 s at 30 fps)
JOIN_BLEND = 15


def _slerp(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions from q0 to q1 at weights w (n,): (n, ..., 4)."""
    q1 = np.where((np.sum(q0 * q1, axis=-1, keepdims=True) < 0), -q1, q1)
    dot = np.clip(np.sum(q0 * q1, axis=-1), -1.0, 1.0)
    theta = np.arccos(dot)[None]  # (1, ...)
    w = w.reshape((-1,) + (1,) * q0[..., 0].ndim)
    small = theta < 1e-6
    s = np.where(small, 1.0, np.sin(theta))
    a = np.where(small, 1.0 - w, np.sin((1.0 - w) * theta) / s)
    b = np.where(small, w, np.sin(w * theta) / s)
    out = a[..., None] * q0[None] + b[..., None] * q1[None]
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def join_clips(first: MotionClip, then: MotionClip, blend: int = JOIN_BLEND) -> MotionClip:
    """``first``, ``blend`` transition frames, then ``then`` re-anchored at ``first``'s end.

    The joined clip's id is ``<first>_then_<then>``, its family and split ``first``'s, its
    captions "<first's>, and then <then's>" (each of ``first``'s captions with one of
    ``then``'s in turn); ``params["join"]`` says where ``then``'s part starts (``start``, in
    frames), its family and its own captions."""
    if blend < 0:
        raise ValueError(f"join_clips: blend {blend} must be >= 0")
    if abs(first.fps - then.fps) > 1e-9:
        raise ValueError(f"join_clips: {first.clip_id} at {first.fps} fps, {then.clip_id} at {then.fps}")
    dyaw = float(rot.heading_angle(first.root_quat[-1]) - rot.heading_angle(then.root_quat[0]))
    turn = rot.yaw_mat(np.array(dyaw))
    pos = (then.root_pos - then.root_pos[0]) @ turn.T
    pos[:, :2] += first.root_pos[-1, :2]
    pos[:, 2] += then.root_pos[0, 2]
    quat = rot.quat_mul(np.broadcast_to(_yaw_quat(dyaw), then.root_quat.shape), then.root_quat)
    w = np.arange(1, blend + 1) / (blend + 1)
    mid_pos = np.repeat(first.root_pos[-1:], blend, axis=0)
    mid_pos[:, 2] = (1 - w) * first.root_pos[-1, 2] + w * pos[0, 2]
    mid_quat = _slerp(first.root_quat[-1], quat[0], w)
    mid_joints = _slerp(first.joint_quat[-1], then.joint_quat[0], w)
    start = first.num_frames
    caps = [f"{a.rstrip('. ')}, and then {then.captions[i % len(then.captions)].rstrip('. ')}"
            for i, a in enumerate(first.captions)]  # fmt: skip
    return MotionClip(
        clip_id=f"{first.clip_id}_then_{then.clip_id}",
        root_pos=np.concatenate([first.root_pos, mid_pos, pos]),
        root_quat=np.concatenate([first.root_quat, mid_quat, quat]),
        joint_quat=np.concatenate([first.joint_quat, mid_joints, then.joint_quat]),
        captions=caps, source=first.source, family=first.family, split=first.split, fps=first.fps,
        params={"join": {"first": first.clip_id, "then": then.clip_id, "start": int(start),
                         "family": then.family, "captions": list(then.captions), "blend": int(blend)}},
    )  # fmt: skip


class Partners:
    """The clips a joined episode may take its second clip from, grouped once by split and
    family (a collection asks for one partner per joined episode)."""

    def __init__(self, clips: list[MotionClip]):
        self.groups: dict[str, dict[str, list[MotionClip]]] = {}
        for c in sorted(clips, key=lambda c: c.clip_id):
            self.groups.setdefault(c.split, {}).setdefault(c.family, []).append(c)

    def of(self, clip: MotionClip, k: int, seed: int) -> MotionClip | None:
        """The clip ``<clip>_j<k>`` joins: drawn from (seed, clip id, k), a family other than
        ``clip``'s uniformly among those of ``clip``'s split, then one of its clips; None when
        no other family has a clip there."""
        fams = sorted(f for f in self.groups.get(clip.split, {}) if f != clip.family)
        if not fams:
            return None
        h = hashlib.sha256(f"{seed}|{clip.clip_id}|join|{k}".encode()).digest()
        rng = np.random.default_rng(int.from_bytes(h[:8], "little"))
        group = self.groups[clip.split][fams[int(rng.integers(len(fams)))]]
        return group[int(rng.integers(len(group)))]
