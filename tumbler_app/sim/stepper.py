"""Batched physics: N envs, one MjModel per env (domain randomisation), stepped in C by
mujoco.rollout on a persistent thread pool.  The whole physics state of all envs lives in one
(N, nstate) numpy array, so resets, pushes and reads are array writes, never Python loops."""
from __future__ import annotations

import copy

import mujoco
import numpy as np
from mujoco import rollout

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


class BatchedPhysics:
    def __init__(self, model: mujoco.MjModel, num_envs: int, substeps: int, threads: int):
        self.model = model
        self.num_envs, self.substeps, self.threads = num_envs, substeps, threads
        self.models = [copy.copy(model) for _ in range(num_envs)]
        self.datas = [mujoco.MjData(model) for _ in range(threads)]
        self.nstate = mujoco.mj_stateSize(model, STATE_SPEC)
        # FULLPHYSICS layout: time, qpos, qvel, act, ...
        self.qpos = slice(1, 1 + model.nq)
        self.qvel = slice(1 + model.nq, 1 + model.nq + model.nv)
        self.state = np.zeros((num_envs, self.nstate))
        self._state_out = np.zeros((num_envs, substeps, self.nstate))
        self._sensor_out = np.zeros((num_envs, substeps, model.nsensordata))
        self.sensordata = np.zeros((num_envs, model.nsensordata))
        self._pool = rollout.Rollout(nthread=threads) if threads > 1 else None
        d = mujoco.MjData(model)
        mujoco.mj_getState(model, d, self.state[0], STATE_SPEC)
        self.state[:] = self.state[0]

    def step(self, control: np.ndarray) -> None:
        """Advance every env by `substeps` physics steps; control (N, substeps, nu) targets."""
        kwargs = dict(nstep=self.substeps, skip_checks=True, state=self._state_out, sensordata=self._sensor_out)
        if self._pool is not None:
            self._pool.rollout(self.models, self.datas, self.state, control, **kwargs)
        else:
            rollout.rollout(self.models, self.datas[0], self.state, control, **kwargs)
        self.state[:] = self._state_out[:, -1]
        self.sensordata[:] = self._sensor_out[:, -1]

    def refresh_sensors(self, rows: np.ndarray) -> None:
        """Recompute sensordata for rows whose state was written directly (resets)."""
        d = self.datas[0]
        for i in rows:
            m = self.models[i]
            mujoco.mj_setState(m, d, self.state[i], STATE_SPEC)
            mujoco.mj_forward(m, d)
            self.sensordata[i] = d.sensordata

    def warnings(self) -> int:
        return int(sum(d.warning[w].number for d in self.datas for w in range(len(d.warning))))

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None
