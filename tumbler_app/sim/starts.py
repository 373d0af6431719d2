"""Where episodes start: the quadruped stance (the authors' reset), a bipedal stance (full, or
tilted part of the way up for the quad policy to practise coming down), and fallen poses on a
side or the back.  Each returns physics states (k, nstate) for rows of the batched env; all draw
from the env's own random stream, in the env's order, so a seed gives the same starts."""
from __future__ import annotations

import numpy as np

from .modes import MODES
from .spawn import lift_over_bumps, place_on_ground, quat_yaw_pitch_roll


class StartStates:
    def __init__(self, env):
        # the env's arrays and settings, shared (not copied): resets write straight into them
        self.physics, self.rng, self.config = env.physics, env.rng, env.config
        self.ground, self.terrain, self.curriculum, self.layout = env.ground, env.terrain, env.curriculum, env.layout
        self.qadr, self.base_qpos, self.base_qvel = env.qadr, env.base_qpos, env.base_qvel
        self.jnt_range, self.q_default = env.jnt_range, env.q_default

    def spawn_xy_yaw(self, rows: np.ndarray):
        k = len(rows)
        if self.curriculum is not None:
            xy = self.curriculum.start_xy(rows)
        else:
            spread = 2.0 if self.terrain.kind in ("uneven", "rough", "hills") else 0.0
            xy = self.rng.uniform(-spread, spread, (k, 2))
        yaw = self.rng.uniform(-np.pi, np.pi, k)
        return xy, yaw

    def stance(self, rows: np.ndarray, mode_name: str | None) -> np.ndarray:
        """States in a stance, joints = the stance pose x U(0.9, 1.1): quadruped (the authors' reset,
        base 0.34 m, base velocities within their U(-0.5, 0.5), joints narrower than their
        U(0.5, 1.5)), or a bipedal stance (mode_name hind/front; for quad envs a random one of the
        two, so the quad policy learns to come down)."""
        k = len(rows)
        st = np.tile(self.physics.state[0] * 0.0, (k, 1))
        if k == 0:
            return st
        xy, yaw = self.spawn_xy_yaw(rows)
        if mode_name is None:
            pick = self.rng.integers(0, 2, k)
        else:
            pick = np.zeros(k, int)
        base_mode = [MODES[mode_name]] * 2 if mode_name else [MODES["hind"], MODES["front"]]
        pitch = np.array([base_mode[p].stance_pitch for p in pick])
        pose = np.array([base_mode[p].stance_pose for p in pick])
        height = np.array([base_mode[p].target_height + 0.03 if mode_name != "quad" else 0.34 for p in pick])
        pose = pose * self.rng.uniform(0.9, 1.1, (k, 12))
        st[:, self.qadr] = np.clip(pose, self.jnt_range[:, 0], self.jnt_range[:, 1])
        position, quat = place_on_ground(self.ground, xy[:, 0], xy[:, 1], np.broadcast_to(height, k),
                                         quat_yaw_pitch_roll(yaw, pitch, np.zeros(k)))
        st[:, self.base_qpos[0:3]] = position
        st[:, self.base_qpos[3:7]] = quat
        st[:, self.base_qvel] = self.rng.uniform(-0.5, 0.5, (k, 6)) * np.array([1, 1, 0.2, 0.5, 0.5, 0.5])
        return st

    def tilted_biped(self, rows: np.ndarray) -> np.ndarray:
        """Quad envs' bipedal starts part of the way up: a fraction f ~ U(biped_tilt) of the hind
        or front stance's pitch, with the joints blended from the quadruped pose to the stance
        pose by the same fraction (that keeps the stance legs roughly vertical in the world), so
        coming down is practised from every tilt: from the full stance alone the quad policy did not
        learn it (docs/decisions.md, "Tilted bipedal starts").  The base height is set afterwards by
        lower_onto_feet."""
        k = len(rows)
        st = np.tile(self.physics.state[0] * 0.0, (k, 1))
        if k == 0:
            return st
        xy, yaw = self.spawn_xy_yaw(rows)
        biped = [MODES["hind"], MODES["front"]]
        pick = self.rng.integers(0, 2, k)
        f = self.rng.uniform(*self.config.biped_tilt, k)
        pitch = f * np.array([biped[p].stance_pitch for p in pick])
        stance = np.array([biped[p].stance_pose for p in pick])
        pose = (1 - f[:, None]) * self.q_default + f[:, None] * stance
        pose = pose * self.rng.uniform(0.9, 1.1, (k, 12))
        st[:, self.qadr] = np.clip(pose, self.jnt_range[:, 0], self.jnt_range[:, 1])
        # a provisional height; lower_onto_feet sets the real one once the feet are known
        position, quat = place_on_ground(self.ground, xy[:, 0], xy[:, 1], np.full(k, 0.6),
                                         quat_yaw_pitch_roll(yaw, pitch, np.zeros(k)))
        st[:, self.base_qpos[0:3]] = position
        st[:, self.base_qpos[3:7]] = quat
        st[:, self.base_qvel] = self.rng.uniform(-0.5, 0.5, (k, 6)) * np.array([1, 1, 0.2, 0.5, 0.5, 0.5])
        return st

    def lift_over_bumps(self, rows: np.ndarray) -> None:
        """Set the stance starts of `rows` on the bumps under their feet (spawn.py); a no-op on
        planes and slopes."""
        lift = lift_over_bumps(self.ground, self.physics.state[rows][:, self.base_qpos[0:2]], self._feet(rows))
        moved = np.abs(lift) > 1e-9
        if moved.any():
            self._raise(rows[moved], lift[moved])

    def lower_onto_feet(self, rows: np.ndarray, clearance: float = 0.02) -> None:
        """Move the bases of `rows` down (or up) until their lowest foot is `clearance` above the
        ground."""
        feet = self._feet(rows)
        lowest = (feet[:, :, 2] - self.ground(feet[:, :, 0], feet[:, :, 1])).min(axis=1)
        self._raise(rows, clearance - lowest)

    def _feet(self, rows: np.ndarray) -> np.ndarray:
        return self.physics.sensordata[rows][:, self.layout["feet_pos"]].reshape(-1, 4, 3)

    def _raise(self, rows: np.ndarray, dz: np.ndarray) -> None:
        """Move the bases of `rows` up by dz, then recompute their sensors (the feet moved)."""
        self.physics.state[rows, self.base_qpos[2]] += dz
        self.physics.refresh_sensors(rows)

    def fallen(self, rows: np.ndarray) -> np.ndarray:
        """Lying on a side (roll +-90 deg) or on the back (roll 180 deg), random yaw and joints; with
        fallen_tilt below 1, rolled only a fraction U(lo, hi) of the way there, so that getting up
        can be learned from small rolls first (as coming down was: see tilted_biped)."""
        k = len(rows)
        st = np.tile(self.physics.state[0] * 0.0, (k, 1))
        if k == 0:
            return st
        xy, yaw = self.spawn_xy_yaw(rows)
        # drawn only when asked for, so the default starts keep their random stream
        fraction = self.rng.uniform(*self.config.fallen_tilt, k) if self.config.fallen_tilt != (1.0, 1.0) else 1.0
        roll = fraction * self.rng.choice([np.pi / 2, -np.pi / 2, np.pi], k) + self.rng.uniform(-0.3, 0.3, k)
        pitch = self.rng.uniform(-0.3, 0.3, k)
        pose = self.q_default + self.rng.uniform(-0.5, 0.5, (k, 12))
        st[:, self.qadr] = np.clip(pose, self.jnt_range[:, 0], self.jnt_range[:, 1])
        st[:, self.base_qpos[0]] = xy[:, 0]
        st[:, self.base_qpos[1]] = xy[:, 1]
        # dropped from 0.5 m: legs in a random pose reach ~0.45 m from the base and must not
        # start inside the ground (that launches the robot)
        st[:, self.base_qpos[2]] = self.ground(xy[:, 0], xy[:, 1]) + 0.5
        st[:, self.base_qpos[3:7]] = quat_yaw_pitch_roll(yaw, pitch, roll)
        return st

