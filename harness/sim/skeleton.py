"""The SMPL-like humanoid, as one table: bodies, geoms, masses, PD gains, name orders.

Everything that needs a body name, a joint index, a PD gain or the SMPL joint order
imports it from here. The numbers are the mean-shape (betas = 0) SMPL skeleton used
by PHC / SMPLSim / ProtoMotions (docs/humanoid.md): z-up, metres,
offsets from the parent body, capsules given by their segment end points in the
body frame, boxes by centre and half-extents.

Order conventions
-----------------
* ``BODY_NAMES`` is MuJoCo's depth-first order. It is the order of every per-body
  array in the project (state features, global positions, rerun logging).
* ``SMPL_BODY_NAMES`` is SMPL's own joint order, used by SMPL / AMASS poses.
  ``SMPL_TO_MUJOCO[i]`` is the SMPL index of MuJoCo body ``i``;
  ``MUJOCO_TO_SMPL[j]`` is the MuJoCo index of SMPL joint ``j``.
* Each non-root body has three hinges on its local x, y, z axes, in that order;
  the three angles are the intrinsic "XYZ" Euler angles of the body's rotation
  relative to its parent. ``JOINT_NAMES`` / actuator order is body order x, y, z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Body:
    """One row of the skeleton table.

    geom: ``("capsule", radius, (x0, y0, z0, x1, y1, z1))`` (segment end points) or
          ``("box", (hx, hy, hz), (cx, cy, cz))`` (half-extents, centre).
    kp, kd: PD gains of the body's three hinges (N*m/rad, N*m*s/rad); 0 for the root.
    """

    name: str
    parent: str | None
    offset: tuple[float, float, float]
    geom: tuple
    density: float
    kp: float
    kd: float


# Densities: SMPLSim scales the hip/torso/spine/chest capsules to 2040.8 kg/m^3 and
# the knees to 1234.6 kg/m^3 (muscle mass the capsule volume does not capture).
_D_TRUNK = 2040.816327
_D_KNEE = 1234.567901
_D = 1000.0

# fmt: off
SMPL_BODIES: tuple[Body, ...] = (
    Body("Pelvis", None, (0.0, 0.0, 0.0),
         ("box", (0.083, 0.1069, 0.0722), (-0.0055, 0.0, -0.0121)), _D, 0.0, 0.0),
    Body("L_Hip", "Pelvis", (-0.0068, 0.0695, -0.0914),
         ("capsule", 0.0615, (-0.0009, 0.0069, -0.0750, -0.0036, 0.0274, -0.3002)), _D_TRUNK, 800.0, 80.0),
    Body("L_Knee", "L_Hip", (-0.0045, 0.0343, -0.3752),
         ("capsule", 0.0541, (-0.0087, -0.0027, -0.0796, -0.0350, -0.0109, -0.3184)), _D_KNEE, 800.0, 80.0),
    Body("L_Ankle", "L_Knee", (-0.0437, -0.0136, -0.3980),
         ("box", (0.085, 0.0483, 0.0464), (0.0242, 0.0233, -0.0239)), _D, 800.0, 80.0),
    Body("L_Toe", "L_Ankle", (0.1193, 0.0264, -0.0558),
         ("box", (0.0496, 0.0478, 0.020), (0.0248, -0.0030, 0.0055)), _D, 500.0, 50.0),
    Body("R_Hip", "Pelvis", (-0.0043, -0.0677, -0.0905),
         ("capsule", 0.0606, (-0.0018, -0.0077, -0.0765, -0.0071, -0.0306, -0.3061)), _D_TRUNK, 800.0, 80.0),
    Body("R_Knee", "R_Hip", (-0.0089, -0.0383, -0.3826),
         ("capsule", 0.0541, (-0.0085, 0.0032, -0.0797, -0.0338, 0.0126, -0.3187)), _D_KNEE, 800.0, 80.0),
    Body("R_Ankle", "R_Knee", (-0.0423, 0.0158, -0.3984),
         ("box", (0.0865, 0.0483, 0.0478), (0.0256, -0.0212, -0.0174)), _D, 800.0, 80.0),
    Body("R_Toe", "R_Ankle", (0.1233, -0.0254, -0.0481),
         ("box", (0.0493, 0.0479, 0.0216), (0.0227, 0.0042, 0.0045)), _D, 500.0, 50.0),
    Body("Torso", "Pelvis", (-0.0267, -0.0025, 0.1090),
         ("capsule", 0.0769, (0.0005, 0.0025, 0.0608, 0.0006, 0.0030, 0.0743)), _D_TRUNK, 1000.0, 100.0),
    Body("Spine", "Torso", (0.0011, 0.0055, 0.1352),
         ("capsule", 0.0755, (0.0114, 0.0007, 0.0238, 0.0140, 0.0008, 0.0291)), _D_TRUNK, 1000.0, 100.0),
    Body("Chest", "Spine", (0.0254, 0.0015, 0.0529),
         ("capsule", 0.1002, (-0.0173, -0.0009, 0.0682, -0.0212, -0.0010, 0.0833)), _D_TRUNK, 1000.0, 100.0),
    Body("Neck", "Chest", (-0.0429, -0.0028, 0.2139),
         ("capsule", 0.0436, (0.0103, 0.0010, 0.0130, 0.0411, 0.0041, 0.0520)), _D, 500.0, 50.0),
    Body("Head", "Neck", (0.0513, 0.0052, 0.0650),
         ("box", (0.076, 0.0606, 0.1154), (-0.0116, -0.0042, 0.0876)), _D, 500.0, 50.0),
    Body("L_Thorax", "Chest", (-0.0341, 0.0788, 0.1217),
         ("capsule", 0.0521, (-0.0018, 0.0182, 0.0061, -0.0071, 0.0728, 0.0244)), _D, 500.0, 50.0),
    Body("L_Shoulder", "L_Thorax", (-0.0089, 0.0910, 0.0305),
         ("capsule", 0.0517, (-0.0055, 0.0519, -0.0026, -0.0220, 0.2077, -0.0102)), _D, 500.0, 50.0),
    Body("L_Elbow", "L_Shoulder", (-0.0275, 0.2596, -0.0128),
         ("capsule", 0.0405, (-0.0002, 0.0498, 0.0018, -0.0009, 0.1994, 0.0072)), _D, 500.0, 50.0),
    Body("L_Wrist", "L_Elbow", (-0.0012, 0.2492, 0.0090),
         ("capsule", 0.0318, (-0.0030, 0.0168, -0.0016, -0.0120, 0.0672, -0.0065)), _D, 300.0, 30.0),
    Body("L_Hand", "L_Wrist", (-0.0149, 0.0840, -0.0082),
         ("box", (0.0538, 0.0585, 0.0158), (-0.0058, 0.0493, 0.0010)), _D, 300.0, 30.0),
    Body("R_Thorax", "Chest", (-0.0386, -0.0818, 0.1188),
         ("capsule", 0.0511, (-0.0018, -0.0192, 0.0065, -0.0073, -0.0768, 0.0260)), _D, 500.0, 50.0),
    Body("R_Shoulder", "R_Thorax", (-0.0091, -0.0960, 0.0326),
         ("capsule", 0.0531, (-0.0043, -0.0507, -0.0027, -0.0171, -0.2030, -0.0107)), _D, 500.0, 50.0),
    Body("R_Elbow", "R_Shoulder", (-0.0214, -0.2537, -0.0133),
         ("capsule", 0.0408, (-0.0011, -0.0511, 0.0016, -0.0044, -0.2042, 0.0062)), _D, 500.0, 50.0),
    Body("R_Wrist", "R_Elbow", (-0.0056, -0.2553, 0.0078),
         ("capsule", 0.0326, (-0.0021, -0.0169, -0.0012, -0.0083, -0.0677, -0.0049)), _D, 300.0, 30.0),
    Body("R_Hand", "R_Wrist", (-0.0103, -0.0846, -0.0061),
         ("box", (0.0546, 0.0569, 0.0164), (-0.0079, -0.0462, -0.0009)), _D, 300.0, 30.0),
)
# fmt: on


def _floats(v) -> tuple:
    return tuple(float(x) for x in np.asarray(v, dtype=np.float64).reshape(-1))


def _reflect(v) -> tuple:
    """Reflection y -> -y of a sequence of 3-vectors (flattened)."""
    return _floats(np.asarray(v, dtype=np.float64).reshape(-1, 3) * np.array([1.0, -1.0, 1.0]))


def _midline(v) -> tuple:
    """The same vectors moved onto the sagittal plane (y = 0)."""
    return _floats(np.asarray(v, dtype=np.float64).reshape(-1, 3) * np.array([1.0, 0.0, 1.0]))


def symmetrised(bodies: tuple[Body, ...]) -> tuple[Body, ...]:
    """The table made exactly left/right symmetric about the sagittal plane (y = 0).

    The betas = 0 SMPL skeleton is slightly asymmetric (legs differ by ~6 mm in length,
    the feet's boxes by 1-5 mm). The motion library doubles itself by mirroring clips
    (``MotionClip.mirrored`` reflects joint rotations), which is only exact on a
    symmetric body: on the raw table a mirrored clip puts a sole a few mm into or above
    the floor, and the tracking expert lost 20-50 points of success on mirrored
    locomotion clips against their sources. So every left body and the reflection of
    its right twin are averaged (offsets, geoms, density; gains are already equal), the
    right side is set to the reflection of that average, and midline bodies get y = 0.
    """
    by_name = {b.name: b for b in bodies}
    out = []
    for b in bodies:
        kind, size, centre = b.geom
        offset, density = b.offset, b.density
        if b.name[:2] in ("L_", "R_"):
            left, right = by_name["L_" + b.name[2:]], by_name["R_" + b.name[2:]]
            size = (np.asarray(left.geom[1]) + np.asarray(right.geom[1])) / 2  # radius or half-extents
            size = float(size) if kind == "capsule" else _floats(size)
            offset = (np.asarray(left.offset) + np.asarray(_reflect(right.offset))) / 2
            centre = (np.asarray(left.geom[2]) + np.asarray(_reflect(right.geom[2]))) / 2
            side = _reflect if b.name.startswith("R_") else _floats
            offset, centre = side(offset), side(centre)
            density = (left.density + right.density) / 2
        else:
            offset, centre = _midline(offset), _midline(centre)
        out.append(Body(b.name, b.parent, offset, (kind, size, centre), density, b.kp, b.kd))
    return tuple(out)


#: The humanoid actually simulated: the SMPL table, symmetrised (see ``symmetrised``).
BODIES: tuple[Body, ...] = symmetrised(SMPL_BODIES)

BODY_NAMES: tuple[str, ...] = tuple(b.name for b in BODIES)
NUM_BODIES = len(BODIES)  # 24
NUM_JOINTS = NUM_BODIES - 1  # 23 non-root bodies, 3 hinges each
NUM_DOFS = 3 * NUM_JOINTS  # 69 actuated hinges
NUM_ACTUATORS = NUM_DOFS
BODY_INDEX: dict[str, int] = {n: i for i, n in enumerate(BODY_NAMES)}
PARENT_INDEX: np.ndarray = np.array(
    [-1 if b.parent is None else BODY_INDEX[b.parent] for b in BODIES], dtype=np.int64
)
JOINT_NAMES: tuple[str, ...] = tuple(f"{b.name}_{ax}" for b in BODIES[1:] for ax in "xyz")

#: Effort limit of every hinge actuator (N*m), as PHC / ProtoMotions.
EFFORT_LIMIT = 500.0
#: PD gains per actuator, in JOINT_NAMES order.
KP: np.ndarray = np.repeat([b.kp for b in BODIES[1:]], 3)
KD: np.ndarray = np.repeat([b.kd for b in BODIES[1:]], 3)

#: Body pairs whose contacts are excluded (MuJoCo already skips parent-child pairs).
CONTACT_EXCLUDES: tuple[tuple[str, str], ...] = (
    ("Torso", "Chest"),
    ("Head", "Chest"),
    ("R_Knee", "R_Toe"),
    ("R_Knee", "L_Ankle"),
    ("R_Knee", "L_Toe"),
    ("L_Knee", "L_Toe"),
    ("L_Knee", "R_Ankle"),
    ("L_Knee", "R_Toe"),
    ("L_Shoulder", "Chest"),
    ("R_Shoulder", "Chest"),
)

SMPL_BODY_NAMES: tuple[str, ...] = (
    "Pelvis", "L_Hip", "R_Hip", "Torso", "L_Knee", "R_Knee", "Spine", "L_Ankle",
    "R_Ankle", "Chest", "L_Toe", "R_Toe", "Neck", "L_Thorax", "R_Thorax", "Head",
    "L_Shoulder", "R_Shoulder", "L_Elbow", "R_Elbow", "L_Wrist", "R_Wrist",
    "L_Hand", "R_Hand",
)  # fmt: skip
#: SMPL joint index of each MuJoCo body.
SMPL_TO_MUJOCO: np.ndarray = np.array([SMPL_BODY_NAMES.index(n) for n in BODY_NAMES])
#: MuJoCo body index of each SMPL joint.
MUJOCO_TO_SMPL: np.ndarray = np.array([BODY_INDEX[n] for n in SMPL_BODY_NAMES])


def _mirror_name(name: str) -> str:
    if name.startswith("L_"):
        return "R_" + name[2:]
    if name.startswith("R_"):
        return "L_" + name[2:]
    return name


#: Index of each body's left/right counterpart (itself for midline bodies).
MIRROR_INDEX: np.ndarray = np.array([BODY_INDEX[_mirror_name(n)] for n in BODY_NAMES])

FOOT_BODIES: tuple[str, ...] = ("L_Ankle", "L_Toe", "R_Ankle", "R_Toe")
