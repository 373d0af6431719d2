"""Build the Go1 MjModel: the hand-written MJCF plus a ground and the sensors the project reads.

Everything the simulation, the controller and the app read comes from `sensordata`, so one batched
array per step carries the whole robot state out of MuJoCo (no per-contact Python loops)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from . import names
from .terrain import TerrainSpec, add_ground, parse_terrain

GO1_XML = Path(__file__).with_name("go1.xml")


def _add_sensors(spec: mujoco.MjSpec) -> None:
    S = mujoco.mjtSensor
    O = mujoco.mjtObj
    add = spec.add_sensor
    add(name="gyro", type=S.mjSENS_GYRO, objtype=O.mjOBJ_SITE, objname="imu")
    add(name="base_quat", type=S.mjSENS_FRAMEQUAT, objtype=O.mjOBJ_BODY, objname=names.TRUNK)
    add(name="base_pos", type=S.mjSENS_FRAMEPOS, objtype=O.mjOBJ_BODY, objname=names.TRUNK)
    add(name="base_linvel_local", type=S.mjSENS_VELOCIMETER, objtype=O.mjOBJ_SITE, objname="imu")
    add(name="com", type=S.mjSENS_SUBTREECOM, objtype=O.mjOBJ_BODY, objname=names.TRUNK)
    for foot in names.FEET:
        add(name=f"{foot}_pos", type=S.mjSENS_FRAMEPOS, objtype=O.mjOBJ_SITE, objname=foot)
    for foot in names.FEET:
        add(name=f"{foot}_force", type=S.mjSENS_TOUCH, objtype=O.mjOBJ_SITE, objname=foot)
    # Ground contact per body ("found" = number of contacts): trunk and hips terminate an
    # episode, thighs and calves are collisions (and failures in the paper's protocol).
    # Geoms, not bodies: a calf body also holds its foot, whose contacts are wanted.
    for body, geom in zip(names.CONTACT_BODIES,
                          ("trunk_box", *names.HIPS, *names.THIGHS, *names.CALVES)):
        s = add(name=f"{body}_ground", type=S.mjSENS_CONTACT, objtype=O.mjOBJ_GEOM, objname=geom,
                reftype=O.mjOBJ_UNKNOWN)
        s.intprm[0] = 1   # data = found
        s.intprm[1] = 0   # reduce = none
        s.intprm[2] = 1   # num = 1 slot
    # Each foot's strongest contact force in its contact frame (normal, two tangents): how much of
    # the friction cone a step uses.
    for foot in names.FEET:
        s = add(name=f"{foot}_cone", type=S.mjSENS_CONTACT, objtype=O.mjOBJ_GEOM, objname=foot,
                reftype=O.mjOBJ_UNKNOWN)
        s.intprm[0] = 2   # data = force
        s.intprm[1] = 2   # reduce = maxforce
        s.intprm[2] = 1   # num = 1 slot
    # Knee positions (calf body origins): with the feet they place each shin over the ground.
    for calf in names.CALVES:
        add(name=f"{calf}_knee", type=S.mjSENS_FRAMEPOS, objtype=O.mjOBJ_XBODY, objname=calf)


@dataclass(frozen=True)
class SensorLayout:
    """Slices into sensordata, by name."""
    slices: dict

    def __getitem__(self, key: str) -> slice:
        return self.slices[key]

    @classmethod
    def of(cls, model: mujoco.MjModel) -> "SensorLayout":
        out = {}
        for i in range(model.nsensor):
            n = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SENSOR, i)
            a, d = int(model.sensor_adr[i]), int(model.sensor_dim[i])
            out[n] = slice(a, a + d)
        feet = [out[f"{f}_pos"] for f in names.FEET]
        out["feet_pos"] = slice(feet[0].start, feet[-1].stop)
        forces = [out[f"{f}_force"] for f in names.FEET]
        out["feet_force"] = slice(forces[0].start, forces[-1].stop)
        bodies = [out[f"{b}_ground"] for b in names.CONTACT_BODIES]
        out["ground_contacts"] = slice(bodies[0].start, bodies[-1].stop)
        cones = [out[f"{f}_cone"] for f in names.FEET]
        out["feet_cone"] = slice(cones[0].start, cones[-1].stop)
        knees = [out[f"{c}_knee"] for c in names.CALVES]
        out["knees_pos"] = slice(knees[0].start, knees[-1].stop)
        return cls(out)


def build_spec(terrain: TerrainSpec | str = "plane") -> mujoco.MjSpec:
    if isinstance(terrain, str):
        terrain = parse_terrain(terrain)
    spec = mujoco.MjSpec.from_file(str(GO1_XML))
    add_ground(spec, terrain)
    _add_sensors(spec)
    spec.worldbody.add_light(pos=[0, 0, 4], dir=[0, 0, -1])
    return spec


def build_model(terrain: TerrainSpec | str = "plane") -> mujoco.MjModel:
    return build_spec(terrain).compile()


@dataclass(frozen=True)
class RobotIndex:
    """Addresses of the Go1's joints, actuators and bodies in one compiled model."""
    qpos_adr: np.ndarray     # (12,) joint angles in qpos
    qvel_adr: np.ndarray     # (12,) joint velocities in qvel
    actuator_ids: np.ndarray  # (12,) position servos, joint order
    body_ids: dict

    @classmethod
    def of(cls, model: mujoco.MjModel) -> "RobotIndex":
        jid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in names.JOINTS]
        missing = [j for j, i in zip(names.JOINTS, jid) if i < 0]
        if missing:
            raise ValueError(f"model lacks Unitree-named joints: {', '.join(missing)}")
        act = []
        for j in jid:
            ids = [a for a in range(model.nu) if model.actuator_trnid[a, 0] == j]
            if not ids:
                raise ValueError(f"joint {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)} has no actuator")
            act.append(ids[0])
        bodies = {b: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b)
                  for b in (names.TRUNK, *names.HIPS, *names.THIGHS, *names.CALVES)}
        return cls(np.array([model.jnt_qposadr[j] for j in jid]), np.array([model.jnt_dofadr[j] for j in jid]),
                   np.array(act), bodies)
