"""Builds the MuJoCo humanoid (MJCF text) from the skeleton table.

The model is generated, never hand-edited: ``humanoid_xml(SimConfig())`` is the one
source of the simulated body. ``harness sim xml`` prints it for inspection.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from harness.sim import skeleton as sk


@dataclass(frozen=True)
class SimConfig:
    """Physics settings shared by every method, the expert and the metrics.

    The defaults are the MuJoCo ports of PHC (SMPLSim, HumEnv): 450 Hz physics,
    15 substeps per control step (30 Hz control), implicitfast integration.
    """

    physics_hz: int = 450
    substeps: int = 15
    integrator: str = "implicitfast"
    armature: float = 0.02
    friction: float = 1.0
    effort_limit: float = sk.EFFORT_LIMIT
    #: PD targets are clipped to +-ctrl_limit rad (the hinge range, as PHC's +-180 deg).
    ctrl_limit: float = math.pi

    @property
    def control_hz(self) -> float:
        return self.physics_hz / self.substeps

    @property
    def timestep(self) -> float:
        return 1.0 / self.physics_hz

    def to_dict(self) -> dict:
        return asdict(self)


def _fmt(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in np.atleast_1d(v))


def _geom_xml(body: sk.Body) -> str:
    kind = body.geom[0]
    if kind == "capsule":
        _, radius, fromto = body.geom
        shape = f'type="capsule" size="{_fmt(radius)}" fromto="{_fmt(fromto)}"'
    elif kind == "box":
        _, half, centre = body.geom
        shape = f'type="box" size="{_fmt(half)}" pos="{_fmt(centre)}"'
    else:  # pragma: no cover - the table is fixed
        raise ValueError(f"skeleton body {body.name}: unknown geom kind {kind!r}")
    return f'<geom name="{body.name}" {shape} density="{body.density:.6g}"/>'


def humanoid_xml(cfg: SimConfig = SimConfig()) -> str:
    """MJCF text of the 24-body, 69-actuator humanoid on a floor."""
    children: dict[str | None, list[sk.Body]] = {}
    for b in sk.BODIES:
        children.setdefault(b.parent, []).append(b)

    def emit(body: sk.Body, depth: int) -> list[str]:
        pad = "  " * depth
        lines = [f'{pad}<body name="{body.name}" pos="{_fmt(body.offset)}">']
        if body.parent is None:
            lines.append(f'{pad}  <freejoint name="{body.name}"/>')
        else:
            for ax, axis in zip("xyz", ("1 0 0", "0 1 0", "0 0 1"), strict=True):
                lines.append(f'{pad}  <joint name="{body.name}_{ax}" axis="{axis}"/>')
        lines.append(f"{pad}  {_geom_xml(body)}")
        for child in children.get(body.name, []):
            lines.extend(emit(child, depth + 1))
        lines.append(f"{pad}</body>")
        return lines

    (root,) = children[None]
    bodies = "\n".join(emit(root, 2))
    actuators = "\n".join(
        f'    <position name="{j}" joint="{j}" kp="{kp:.6g}" kv="{kd:.6g}"/>'
        for j, kp, kd in zip(sk.JOINT_NAMES, sk.KP, sk.KD, strict=True)
    )
    excludes = "\n".join(f'    <exclude body1="{a}" body2="{b}"/>' for a, b in sk.CONTACT_EXCLUDES)
    lim = cfg.ctrl_limit
    return f"""<mujoco model="smpl_humanoid">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{cfg.timestep:.10g}" integrator="{cfg.integrator}"/>
  <default>
    <joint type="hinge" armature="{cfg.armature:.6g}" range="{-math.pi:.7f} {math.pi:.7f}"/>
    <geom condim="3" friction="{cfg.friction:.6g} 0.005 0.0001" rgba="0.8 0.6 0.4 1"/>
    <position ctrlrange="{-lim:.7f} {lim:.7f}" forcerange="{-cfg.effort_limit:.6g} {cfg.effort_limit:.6g}"/>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" rgba="0.5 0.5 0.5 1"/>
{bodies}
  </worldbody>
  <actuator>
{actuators}
  </actuator>
  <contact>
{excludes}
  </contact>
</mujoco>
"""


def build_model(cfg: SimConfig = SimConfig()) -> mujoco.MjModel:
    """Compile the humanoid; checks the invariants every other module relies on."""
    model = mujoco.MjModel.from_xml_string(humanoid_xml(cfg))
    body_names = tuple(model.body(i).name for i in range(1, model.nbody))
    if body_names != sk.BODY_NAMES:
        raise RuntimeError(f"body order {body_names} differs from skeleton.BODY_NAMES")
    if model.nu != sk.NUM_ACTUATORS or model.nv != 6 + sk.NUM_DOFS:
        raise RuntimeError(f"unexpected model size nu={model.nu} nv={model.nv}")
    return model


def total_mass(model: mujoco.MjModel) -> float:
    return float(model.body_mass[1:].sum())
