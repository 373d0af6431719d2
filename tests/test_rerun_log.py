"""The Rerun recording read back from disk: estimate and truth series for every quantity exist,
are finite and are aligned on the `step` and `sim_time` timelines; events and a blueprint too."""
import socket
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import rerun.chunk as rrc

from conftest import free_port, hold_pose_policy
from tumbler_app.app.rerun_log import BATCH_STEPS, RerunLogger
from tumbler_app.app.simulation import LiveSimulation

STEPS = 3 * BATCH_STEPS + 7          # not a whole number of batches: close() must flush the rest
PAIRED = [f"/velocity/{a}" for a in "xyz"] + [f"/com_cop/{a}" for a in "xyz"] + ["/theta", "/handle"]
TRUNK_POSES = []          # (step, position, quaternion wxyz) of the simulation, as the recording saw it


def read_columns(path):
    """entity path -> {column: list}, over the non-static chunks: the component columns, `step`,
    and `sim_time` in seconds."""
    out: dict = {}
    for chunk in rrc.RrdReader(path).stream().to_chunks():
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        columns = out.setdefault(chunk.entity_path, {})
        for name in batch.schema.names:
            column = batch.column(name)
            if name == "sim_time":
                values = [ns / 1e9 for ns in column.cast(pa.int64()).to_pylist()]
            elif name == "step" or ":" in name:
                values = column.to_pylist()
            else:
                continue    # log_time, row ids
            columns.setdefault(name, []).extend(values)
    return out


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("rerun") / "serve.rrd"
    sim = LiveSimulation({"hind": hold_pose_policy, "quad": hold_pose_policy}, "hind", "plane")
    logger = RerunLogger("file", path)
    logger.log_model(sim.model, sim.ground)
    trunk = sim.trunk_id
    for i in range(STEPS):
        if i == 5:
            sim.push([1.0, 0.0], 1.0)
        if i == 12:
            sim.set_mode("quad")
        pose = sim.data.xpos[trunk].copy(), sim.data.xquat[trunk].copy()
        report = sim.step([0.5, 0.0, 0.0])
        TRUNK_POSES.append((report.step, *pose))
        logger.log_step(report)
    logger.close()
    return path


def test_estimate_and_truth_series_exist_and_are_finite(recording):
    columns = read_columns(recording)
    for quantity in PAIRED:
        entity = columns[quantity]
        values = np.array(entity["Scalars:scalars"])          # (steps, 2): estimate, truth
        assert values.shape == (STEPS, 2), quantity
        assert np.isfinite(values).all(), quantity
        assert entity["step"] == list(range(1, STEPS + 1))
        np.testing.assert_allclose(entity["sim_time"], 0.02 * np.arange(1, STEPS + 1), atol=1e-6)


def test_commands_actions_and_joints_are_logged_per_step(recording):
    columns = read_columns(recording)
    commands = np.array(columns["/command"]["Scalars:scalars"])
    assert commands.shape == (STEPS, 3) and np.allclose(commands, [0.5, 0.0, 0.0])
    for entity in ("/action", "/joint_pos"):
        values = np.array(columns[entity]["Scalars:scalars"])
        assert values.shape == (STEPS, 12) and np.isfinite(values).all()


def test_pushes_and_mode_switches_are_events(recording):
    texts = [t[0] for t in read_columns(recording)["/events"]["TextLog:text"]]
    assert any(t.startswith("[push]") for t in texts)
    assert any(t.startswith("[mode]") and "quad" in t for t in texts)


def test_the_recording_carries_a_blueprint(recording):
    assert rrc.RrdReader(recording).blueprints()


def test_off_logs_nothing(tmp_path):
    logger = RerunLogger("off", tmp_path / "never.rrd")
    assert not logger.enabled
    logger.close()
    assert not (tmp_path / "never.rrd").exists()


def listening_addresses(port: int) -> set:
    """Local IPv4 addresses with a LISTEN socket on `port`, from /proc/net/tcp (Linux)."""
    found = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        address, hex_port = local.split(":")
        if state == "0A" and int(hex_port, 16) == port:
            found.add(socket.inet_ntoa(bytes.fromhex(address)[::-1]))
    return found


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc/net/tcp")
def test_serve_streams_on_localhost_only(tmp_path):
    port = free_port()
    logger = RerunLogger("serve", tmp_path / "live.rrd", grpc_port=port)
    try:
        assert logger.viewer_url == f"rerun+http://127.0.0.1:{port}/proxy"
        assert listening_addresses(port) == {"127.0.0.1"}
    finally:
        logger.close()
    assert (tmp_path / "live.rrd").is_file()


def test_recording_stops_at_its_size_cap(tmp_path):
    """A tiny cap: logging stops once the file passes it, says so in the recording, and the
    simulation keeps stepping (log_step after the cap is a no-op)."""
    path = tmp_path / "capped.rrd"
    sim = LiveSimulation({"hind": hold_pose_policy}, "hind", "plane")
    logger = RerunLogger("file", path, max_mb=0.001)      # 1 kB: passed within the first check
    for _ in range(5 * BATCH_STEPS):
        logger.log_step(sim.step([0.0, 0.0, 0.0]))
    assert logger.capped and not logger.enabled
    size = path.stat().st_size
    logger.log_step(sim.step([0.0, 0.0, 0.0]))
    logger.close()
    assert path.stat().st_size == size
    texts = [t for t in read_columns(path)["/events"]["TextLog:text"]]
    assert any("cap" in str(t) for t in texts)
    with pytest.raises(ValueError, match="cap must be positive"):
        RerunLogger("file", tmp_path / "bad.rrd", max_mb=0)


def test_every_body_has_a_pose_at_every_step_and_the_trunk_is_the_simulations(recording):
    from tumbler_app.robot import build_model
    model = build_model("plane")
    columns = read_columns(recording)
    import mujoco
    for b in range(1, model.nbody):
        entity = columns[f"/world/robot/{mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)}"]
        assert entity["step"] == list(range(1, STEPS + 1)), b
        assert len(entity["Transform3D:translation"]) == STEPS
    trunk = columns["/world/robot/trunk"]
    for k, (step, position, quat) in enumerate(TRUNK_POSES):
        assert trunk["step"][k] == step
        np.testing.assert_allclose(trunk["Transform3D:translation"][k][0], position, atol=1e-6)
        x, y, z, w = trunk["Transform3D:quaternion"][k][0]
        np.testing.assert_allclose(np.array([w, x, y, z]) * np.sign(w * quat[0] or 1), quat, atol=1e-6)


def test_the_robot_geoms_and_the_ground_are_in_the_recording_once(recording):
    static = {c.entity_path for c in rrc.RrdReader(recording).stream().to_chunks() if c.is_static}
    assert "/world/terrain" in static and "/world/robot/trunk/trunk_box" in static
    columns = read_columns(recording)
    forces = np.array(columns["/world/contact_forces"]["Arrows3D:vectors"][-1])   # 4 feet, the last step
    assert forces.shape == (4, 3) and forces[:, 2].sum() * 200 > 50             # ~ the robot's weight
    assert len(columns["/world/pushes"]["Arrows3D:vectors"]) == 1                # the one push


def test_the_recording_grows_slowly(tmp_path):
    """Bytes per simulated second with everything on (scalars, 3D poses, balance, contacts)."""
    path = tmp_path / "size.rrd"
    sim = LiveSimulation({"hind": hold_pose_policy}, "hind", "plane")
    logger = RerunLogger("file", path)
    logger.log_model(sim.model, sim.ground)
    logger.sync()
    static = path.stat().st_size
    steps = 10 * BATCH_STEPS
    for _ in range(steps):
        logger.log_step(sim.step([0.3, 0.0, 0.0]))
    logger.close()
    rate = (path.stat().st_size - static) / (steps * 0.02)
    assert rate < 110e3, f"{rate / 1e3:.0f} KB/s"


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) / 1024 for line in f if line.startswith("VmRSS"))


def test_logging_for_minutes_does_not_grow_the_process(tmp_path):
    """Two minutes of simulated steps into a file: the process keeps its size (rerun's file
    footer index, kept in memory until the end, used to grow it by megabytes a minute)."""
    sim = LiveSimulation({"hind": hold_pose_policy, "quad": hold_pose_policy}, "hind", "plane")
    logger = RerunLogger("file", tmp_path / "long.rrd")
    logger.log_model(sim.model, sim.ground)
    try:
        for i in range(7500):
            logger.log_step(sim.step([0.3, 0.0, 0.0]))
            if i % 45 == 44:
                logger.flush()                 # as the app does, once every 0.9 s
            if i == 1499:
                before = _rss_mb()             # after the allocator and rerun have warmed up
        after = _rss_mb()                      # before close: a footer index is freed only there
    finally:
        logger.close()
    assert after - before < 3.0, f"RSS grew {after - before:.1f} MB over 6000 logged steps"
