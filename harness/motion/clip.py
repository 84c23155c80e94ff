"""The one motion-clip type: a text-annotated kinematic motion at 30 fps.

A clip holds the root trajectory, the 23 local joint rotations (relative to the parent
body, in skeleton.BODY_NAMES order without the root) and its captions, plus where it
came from. Conversions to and from simulator qpos / qvel and from SMPL axis-angle
poses live here, and nowhere else.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from harness.sim import rotations as rot
from harness.sim import skeleton as sk
from harness.sim.pose import NQ, local_rotations_to_qpos, qpos_to_local_rotations, qvel_from_qpos

FPS = 30.0

#: SMPL canonical frame (y up, person facing +z, left = +x) -> simulator body frame
#: (z up, facing +x, left = +y): columns are the images of SMPL x, y, z.
SMPL_TO_SIM = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])

_MIRROR = np.diag([1.0, -1.0, 1.0])  # reflection of the sagittal plane (y -> -y)


@dataclass
class MotionClip:
    """A motion with captions.

    Arrays (T frames at ``fps``):
        root_pos: (T, 3) pelvis position, world frame, metres, z up.
        root_quat: (T, 4) pelvis orientation, wxyz, world from body.
        joint_quat: (T, 23, 4) local rotations of bodies 1..23 relative to their parent.
    Metadata:
        clip_id: unique id ("M" prefix = mirrored, as HumanML3D).
        captions: one or more captions (HumanML3D style).
        source: "procedural" | "humanml3d" | ...
        family: behaviour family (procedural) or "" when unknown.
        params: generator parameters / provenance (JSON-serialisable).
        split: "train" | "val" | "test" | "" (unassigned).
    """

    clip_id: str
    root_pos: np.ndarray
    root_quat: np.ndarray
    joint_quat: np.ndarray
    captions: list[str]
    source: str = "procedural"
    family: str = ""
    params: dict = field(default_factory=dict)
    split: str = ""
    fps: float = FPS

    def __post_init__(self):
        self.root_pos = np.asarray(self.root_pos, dtype=np.float64)
        self.root_quat = np.asarray(self.root_quat, dtype=np.float64)
        self.joint_quat = np.asarray(self.joint_quat, dtype=np.float64)
        t = self.root_pos.shape[0]
        where = f"clip {self.clip_id!r}"
        if self.root_pos.shape != (t, 3):
            raise ValueError(f"{where}: root_pos must be (T, 3), got {self.root_pos.shape}")
        if self.root_quat.shape != (t, 4):
            raise ValueError(f"{where}: root_quat must be ({t}, 4), got {self.root_quat.shape}")
        if self.joint_quat.shape != (t, sk.NUM_JOINTS, 4):
            raise ValueError(f"{where}: joint_quat must be ({t}, 23, 4), got {self.joint_quat.shape}")
        if t < 2:
            raise ValueError(f"{where}: needs at least 2 frames, got {t}")
        for name in ("root_pos", "root_quat", "joint_quat"):
            if not np.isfinite(getattr(self, name)).all():
                raise ValueError(f"{where}: {name} contains NaN or inf")
        if not self.captions or not all(isinstance(c, str) and c.strip() for c in self.captions):
            raise ValueError(f"{where}: needs at least one non-empty caption")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"{where}: fps must be > 0, got {self.fps}")

    # ----------------------------------------------------------------- basics
    @property
    def num_frames(self) -> int:
        return self.root_pos.shape[0]

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.num_frames - 1) / self.fps

    def local_rotations(self) -> np.ndarray:
        """(T, 24, 3, 3): root world rotation then the 23 local joint rotations."""
        return np.concatenate(
            [rot.quat_to_mat(self.root_quat)[:, None], rot.quat_to_mat(self.joint_quat)], axis=1
        )

    # ------------------------------------------------------- simulator state
    def to_qpos(self) -> np.ndarray:
        """(T, 76) simulator generalized positions.

        Hinge angles are the intrinsic XYZ Euler angles of each local rotation, made
        continuous in time (``rotations.euler_xyz_continuous``: the decomposition
        closest to the previous frame, then unwrapped), so that a knee bending past
        90 degrees or a rotation crossing +-pi does not jump.
        """
        qpos = local_rotations_to_qpos(self.root_pos, self.local_rotations())
        angles = qpos[:, 7:].reshape(-1, sk.NUM_JOINTS, 3)
        qpos[:, 7:] = rot.euler_xyz_continuous(angles).reshape(-1, sk.NUM_DOFS)
        # keep quaternion sign continuous (q and -q are the same rotation)
        quat = qpos[:, 3:7]
        flips = np.cumprod(np.where(np.sum(quat[1:] * quat[:-1], axis=-1) < 0, -1.0, 1.0))
        quat[1:] *= flips[:, None]
        return qpos

    def to_qvel(self, model: mujoco.MjModel) -> np.ndarray:
        """(T, 75) generalized velocities by ``mj_differentiatePos`` between frames.

        Frame t gets the central difference of frames t-1 and t+1 (one-sided at the ends).
        """
        return qvel_from_qpos(model, self.to_qpos(), self.fps)

    @classmethod
    def from_qpos(cls, clip_id: str, qpos: np.ndarray, captions: list[str], **meta) -> MotionClip:
        """Build a clip from (T, 76) simulator positions."""
        qpos = np.asarray(qpos, dtype=np.float64)
        if qpos.ndim != 2 or qpos.shape[1] != NQ:
            raise ValueError(f"qpos must be (T, {NQ}), got {qpos.shape}")
        root_pos, local = qpos_to_local_rotations(qpos)
        return cls(
            clip_id=clip_id,
            root_pos=root_pos,
            root_quat=rot.mat_to_quat(local[:, 0]),
            joint_quat=rot.mat_to_quat(local[:, 1:]),
            captions=list(captions),
            **meta,
        )

    # ------------------------------------------------------------------ SMPL
    @classmethod
    def from_smpl(
        cls,
        clip_id: str,
        poses: np.ndarray,
        trans: np.ndarray,
        captions: list[str],
        pelvis_offset: np.ndarray | None = None,
        **meta,
    ) -> MotionClip:
        """Build a clip from SMPL parameters in a z-up world (AMASS convention).

        Args:
            poses: (T, 72) or (T, 24, 3) axis-angle, SMPL joint order; poses[:, 0] is
                the global root orientation, mapping the SMPL canonical (y-up) body
                frame into the z-up world.
            trans: (T, 3) SMPL translation (world).
            pelvis_offset: (3,) the rest-pose pelvis joint J_0 in SMPL coordinates.
                SMPL rotates the body about that joint, so the pelvis is at
                trans + pelvis_offset whatever the root orientation (smplx ``lbs``;
                PHC adds it to ``trans`` unrotated too). Default: zero.
        The simulator's body frames are the SMPL ones re-expressed z-up / x-forward
        (``SMPL_TO_SIM``): local rotations are conjugated, R_sim = C R_smpl C^T, and
        the root becomes R_world_smpl C^T.
        """
        poses = np.asarray(poses, dtype=np.float64)
        if poses.ndim == 2:
            if poses.shape[1] != 72:
                raise ValueError(f"poses must be (T, 72) or (T, 24, 3), got {poses.shape}")
            poses = poses.reshape(-1, 24, 3)
        if poses.shape[1:] != (24, 3):
            raise ValueError(f"poses must be (T, 72) or (T, 24, 3), got {poses.shape}")
        trans = np.asarray(trans, dtype=np.float64)
        if trans.shape != (poses.shape[0], 3):
            raise ValueError(f"trans must be ({poses.shape[0]}, 3), got {trans.shape}")
        mats_smpl = rot.axis_angle_to_mat(poses)  # (T, 24, 3, 3), SMPL order
        mats = mats_smpl[:, sk.SMPL_TO_MUJOCO]  # MuJoCo body order
        c = SMPL_TO_SIM
        root_world = mats[:, 0]
        offset = np.zeros(3) if pelvis_offset is None else np.asarray(pelvis_offset, dtype=np.float64)
        root_pos = trans + offset  # J_0 + trans: the root rotation pivots about J_0
        root = root_world @ c.T
        local = c @ mats[:, 1:] @ c.T
        return cls(
            clip_id=clip_id,
            root_pos=root_pos,
            root_quat=rot.mat_to_quat(root),
            joint_quat=rot.mat_to_quat(local),
            captions=list(captions),
            **meta,
        )

    def to_smpl(self) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of from_smpl with a zero pelvis offset: ((T, 24, 3) SMPL-order axis-angle, (T, 3))."""
        c = SMPL_TO_SIM
        local = self.local_rotations()
        mats = np.empty_like(local)
        mats[:, 0] = local[:, 0] @ c
        mats[:, 1:] = c.T @ local[:, 1:] @ c
        smpl = mats[:, sk.MUJOCO_TO_SMPL]
        return rot.mat_to_axis_angle(smpl), self.root_pos.copy()

    # ------------------------------------------------------------ mirroring
    def mirrored(self, captions: list[str] | None = None) -> MotionClip:
        """Left/right mirror across the sagittal plane of the world (y -> -y).

        Rotations are reflected (M R M) and left/right bodies swapped; captions get
        their side words swapped (see ``harness.motion.captions.mirror_caption``)
        unless given.
        """
        from harness.motion.captions import mirror_caption

        local = self.local_rotations()
        mirrored = _MIRROR @ local @ _MIRROR
        # body i takes the (reflected) rotation of its mirror body
        mirrored = mirrored[:, sk.MIRROR_INDEX]
        root_pos = self.root_pos * np.array([1.0, -1.0, 1.0])
        params = dict(self.params, mirrored=not self.params.get("mirrored", False))
        return replace(
            self,
            clip_id=_mirror_id(self.clip_id),
            root_pos=root_pos,
            root_quat=rot.mat_to_quat(mirrored[:, 0]),
            joint_quat=rot.mat_to_quat(mirrored[:, 1:]),
            captions=captions if captions is not None else [mirror_caption(c) for c in self.captions],
            params=params,
        )

    # -------------------------------------------------------------- storage
    def meta(self) -> dict:
        """JSON-serialisable metadata (everything but the arrays)."""
        return {
            "clip_id": self.clip_id, "captions": list(self.captions), "source": self.source,
            "family": self.family, "params": self.params, "split": self.split,
            "fps": self.fps, "num_frames": self.num_frames,
        }  # fmt: skip

    def arrays(self) -> dict[str, np.ndarray]:
        return {"root_pos": self.root_pos, "root_quat": self.root_quat, "joint_quat": self.joint_quat}

    @classmethod
    def from_arrays(cls, meta: dict, arrays: dict[str, np.ndarray]) -> MotionClip:
        kwargs = {k: meta[k] for k in ("clip_id", "captions", "source", "family", "params", "split", "fps")}
        return cls(**kwargs, **{k: np.asarray(arrays[k], dtype=np.float64) for k in cls._ARRAYS})

    _ARRAYS = ("root_pos", "root_quat", "joint_quat")

    def __repr__(self) -> str:
        return (
            f"MotionClip({self.clip_id!r}, {self.num_frames} frames @ {self.fps:g} fps, "
            f"family={self.family!r}, captions={self.captions[:1]!r}...)"
        )


def _mirror_id(clip_id: str) -> str:
    return clip_id[1:] if clip_id.startswith("M") else "M" + clip_id
