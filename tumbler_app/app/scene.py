"""The 3D scene in the browser: the ground, the robot's bodies posed from MjData, the balance
markers (CoM, CoP, CoM-CoP arrow; truth in blue, estimate in orange) and a camera that follows.

Everything is added to `server.scene`, so every open tab sees the same robot.  The camera
"follows" by moving the world instead of the cameras: all nodes hang under one /world frame that
is shifted so the robot stays at the origin.  Each tab keeps the orbit and zoom its user chose;
only panning is undone (the view stays on the robot), which also cancels viser's own W/A/S/D/Q/E
camera moves, so those keys can drive the robot."""
from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np
import viser

from .geometry import geom_rgba, heightfield_mesh, robot_meshes

TRUTH_RGB = (30, 120, 255)
ESTIMATE_RGB = (255, 140, 0)
VELOCITY_ARROW_SECONDS = 0.5     # a velocity arrow is the distance travelled in half a second
PUSH_RGB = (220, 30, 30)
TWIN_TINT = (200, 60, 200)       # the compare robot's bodies are mixed half and half with this
FOOT_FORCE_RGB = (40, 170, 60)
SUPPORT_RGB = (230, 190, 20)
FOOT_FORCE_M_PER_N = 0.004       # a contact-force arrow is 4 mm per newton (a quarter of the weight: ~0.13 m)
LOADED_N = 1.0                   # a foot carrying more than this is in the support polygon
PUSH_ARROW_S = 1.5               # a click push's arrow stays this long (wall clock)
PUSH_ARROW_M_PER_MPS = 0.2       # its length per m/s of push, ending at the point pushed
FOCUS = np.array([0.0, 0.0, 0.3])            # where every camera looks: the (shifted) robot
CAMERA_OFFSET = np.array([0.9, -1.3, 0.45])   # initial view: from the front right, a little above
# side by side: the camera follows the two robots' midpoint, from in front and a little to the
# compare robot's side, so the pair shows left of centre, clear of the control panel
SIDE_BY_SIDE_CAMERA_OFFSET = np.array([2.2, -0.9, 0.8])
PAN_TOLERANCE_M = 0.01
# A new tab reports its default camera before it applies the initial view; recentring on those
# first reports would put the default view back, so each tab gets this long to settle.
CAMERA_SETTLE_S = 1.5


@dataclass
class BalanceMarkers:
    """World-frame quantities drawn over the robot.  The CoP exists only while a foot carries
    load; estimates are NaN for a policy without an estimator."""
    has_cop: bool
    com: np.ndarray
    cop: np.ndarray
    com_cop_true: np.ndarray
    com_cop_estimate: np.ndarray
    velocity_true: np.ndarray
    velocity_estimate: np.ndarray
    feet_pos: np.ndarray | None = None      # (4, 3) world, where each foot's ground force acts
    feet_force: np.ndarray | None = None    # (4,) ground normal force per foot (N)


def convex_hull_2d(points: np.ndarray) -> np.ndarray:
    """Indices of the convex hull of (N, 2) points, counter-clockwise (Andrew's monotone chain);
    one or two indices for one point or a segment."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    order = sorted(range(len(pts)), key=lambda i: (pts[i, 0], pts[i, 1]))
    if len(order) <= 2:
        return np.array(order, dtype=int)

    def cross(o, a, b):
        return (pts[a, 0] - pts[o, 0]) * (pts[b, 1] - pts[o, 1]) - (pts[a, 1] - pts[o, 1]) * (pts[b, 0] - pts[o, 0])

    def chain(indices):
        out = []
        for i in indices:
            while len(out) >= 2 and cross(out[-2], out[-1], i) <= 1e-12:
                out.pop()
            out.append(i)
        return out

    lower, upper = chain(order), chain(order[::-1])
    hull = lower[:-1] + upper[:-1]
    return np.array(hull if hull else order[:1], dtype=int)


def _finite(*arrays: np.ndarray) -> bool:
    return all(np.all(np.isfinite(a)) for a in arrays)


class RobotScene:
    """Owns the scene nodes for one MjModel; `rebuild` swaps them when the terrain changes.
    `twin` adds a second robot (the compare robot) with its own nodes under the same world."""

    def __init__(self, server: viser.ViserServer, model: mujoco.MjModel, see_through: bool = True,
                 _twin_of: "RobotScene | None" = None, _prefix: str = "", _tint=None):
        self.server = server
        self._prefix, self._tint = _prefix, _tint
        self.show_velocity = True
        self.show_foot_forces = False
        self.show_support = False
        self.show_cop = True
        self.follow = True
        self._see_through = see_through
        self._groups: list = []
        self._body_frames: dict[int, viser.FrameHandle] = {}
        self._meshes: list = []
        self._push_until = 0.0
        if _twin_of is not None:            # the world, ground and camera are the first robot's
            self._world = _twin_of._world
            self.rebuild(model)
            return
        server.scene.set_up_direction("+z")
        server.initial_camera.look_at = FOCUS
        server.initial_camera.position = FOCUS + CAMERA_OFFSET
        self._world = server.scene.add_frame("/world", show_axes=False)
        server.on_client_connect(self._watch_camera)
        self.rebuild(model)

    def twin(self, model: mujoco.MjModel, tint=TWIN_TINT) -> "RobotScene":
        """Nodes for a second robot, its bodies tinted, under this scene's world."""
        return RobotScene(self.server, model, self._see_through, _twin_of=self, _prefix="compare_", _tint=tint)

    async def _watch_camera(self, client: viser.ClientHandle) -> None:
        settled_at = time.monotonic() + CAMERA_SETTLE_S

        async def recentre(camera: viser.CameraHandle) -> None:
            # Runs on viser's event loop for each camera report of this tab: translate the camera
            # (and its look-at point) back so it looks at the robot again; orbit and zoom stay.
            if self.follow and time.monotonic() > settled_at:
                drift = camera.look_at - FOCUS
                if np.linalg.norm(drift) > PAN_TOLERANCE_M:
                    camera.position = camera.position - drift
        client.camera.on_update(recentre)

    # --- building -------------------------------------------------------------------------
    def rebuild(self, model: mujoco.MjModel) -> None:
        # removing a group removes everything under it
        for group in self._groups:
            group.remove()
        groups = ("robot", "markers") if self._prefix else ("ground", "robot", "markers")
        self._groups = [self.server.scene.add_frame(f"/world/{self._prefix}{g}", show_axes=False) for g in groups]
        self._body_frames, self._meshes = {}, []
        if not self._prefix:
            self._add_ground(model)
        self._add_robot(model)
        self._add_markers()

    def remove(self) -> None:
        """Take this robot's nodes (and, for the first robot, the ground) out of the scene."""
        for group in self._groups:
            group.remove()
        self._groups, self._body_frames, self._meshes = [], {}, []

    def _add_ground(self, model: mujoco.MjModel) -> None:
        scene = self.server.scene
        for g in range(model.ngeom):
            if model.geom_bodyid[g] != 0:
                continue
            rgb = tuple(int(c * 255) for c in geom_rgba(model, g)[:3])
            pos, wxyz = model.geom_pos[g], model.geom_quat[g]
            kind = model.geom_type[g]
            if kind == mujoco.mjtGeom.mjGEOM_PLANE:
                # a soft ground is told apart by its sandy tint (its contact solref is softer)
                if model.geom_solref[g, 0] > 0.03:
                    rgb = (196, 170, 120)
                scene.add_grid(
                    f"/world/ground/plane{g}", width=60.0, height=60.0, plane_color=rgb, plane_opacity=1.0,
                    cell_color=(120, 130, 120), section_color=(80, 90, 80), cell_size=0.5, section_size=2.0,
                    wxyz=wxyz, position=pos + np.array([0.0, 0.0, -0.001]), shadow_opacity=0.3)
            elif kind == mujoco.mjtGeom.mjGEOM_HFIELD:
                vertices, faces = heightfield_mesh(model, int(model.geom_dataid[g]))
                shaded = tuple(int(c * 0.7) for c in rgb)   # flat-shaded facets read too pale otherwise
                scene.add_mesh_simple(
                    f"/world/ground/hfield{g}", vertices, faces, color=shaded, flat_shading=True,
                    wxyz=wxyz, position=pos, receive_shadow=True, cast_shadow=False)

    def _add_robot(self, model: mujoco.MjModel) -> None:
        scene = self.server.scene
        for body in range(1, model.nbody):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body) or f"body{body}"
            frame = scene.add_frame(f"/world/{self._prefix}robot/{name}", show_axes=False)
            self._body_frames[body] = frame
        for mesh in robot_meshes(model):
            parent = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, mesh.body_id) or f"body{mesh.body_id}"
            rgb = mesh.rgb if self._tint is None else tuple(int((a + b) / 2) for a, b in zip(mesh.rgb, self._tint))
            handle = scene.add_mesh_simple(
                f"/world/{self._prefix}robot/{parent}/{mesh.name}", mesh.vertices, mesh.faces, color=rgb,
                opacity=self._opacity(mesh.opacity), position=mesh.pos, wxyz=mesh.wxyz)
            self._meshes.append((handle, mesh.opacity))

    def _add_markers(self) -> None:
        scene, root = self.server.scene, f"/world/{self._prefix}markers"
        self._com = scene.add_icosphere(f"{root}/com_true", radius=0.025, color=TRUTH_RGB)
        self._com_estimate = scene.add_icosphere(f"{root}/com_estimate", radius=0.018, color=ESTIMATE_RGB)
        self._cop = scene.add_cylinder(f"{root}/cop_true", radius=0.03, height=0.006, color=TRUTH_RGB)
        zero = np.zeros((2, 2, 3), dtype=np.float32)
        self._com_cop_arrows = scene.add_arrows(
            f"{root}/com_cop", zero, np.array([TRUTH_RGB, ESTIMATE_RGB]),
            shaft_radius=0.007, head_radius=0.018, head_length=0.04)
        self._velocity_arrows = scene.add_arrows(
            f"{root}/velocity", zero, np.array([TRUTH_RGB, ESTIMATE_RGB]),
            shaft_radius=0.004, head_radius=0.012, head_length=0.03)
        self._push_arrow = scene.add_arrows(
            f"{root}/push", np.zeros((1, 2, 3), dtype=np.float32), np.array([PUSH_RGB]),
            shaft_radius=0.01, head_radius=0.025, head_length=0.05, visible=False)
        self._push_until = 0.0
        self._foot_arrows = scene.add_arrows(
            f"{root}/foot_forces", np.zeros((1, 2, 3), dtype=np.float32), np.array([FOOT_FORCE_RGB]),
            shaft_radius=0.006, head_radius=0.016, head_length=0.03, visible=False)
        self._support = scene.add_line_segments(
            f"{root}/support_polygon", np.zeros((1, 2, 3), dtype=np.float32), SUPPORT_RGB,
            thickness=0.008, visible=False)

    def _opacity(self, base: float) -> float | None:
        # See-through bodies keep the CoM marker inside the trunk visible.
        value = base * (0.55 if self._see_through else 1.0)
        return None if value >= 1.0 else value

    def set_see_through(self, on: bool) -> None:
        self._see_through = on
        for handle, base in self._meshes:
            handle.opacity = self._opacity(base)

    @property
    def world_shift(self) -> np.ndarray:
        """Where the drawn world sits relative to the simulation's: viser = simulation + shift."""
        return np.asarray(self._world.position, dtype=float).copy()

    def to_simulation(self, viser_point) -> np.ndarray:
        """A point in viser's world coordinates (e.g. a click ray's origin) in simulation coordinates."""
        return np.asarray(viser_point, dtype=float).reshape(3) - self.world_shift

    def show_push(self, point: np.ndarray, kick: np.ndarray) -> None:
        """An arrow ending at the pushed point (simulation coordinates) along the kick (m/s, world)."""
        point = np.asarray(point, dtype=float).reshape(3)
        length = PUSH_ARROW_M_PER_MPS * max(float(np.linalg.norm(kick)), 0.5)
        direction = np.asarray(kick, dtype=float).reshape(-1)
        direction = np.array([*direction[:2], 0.0]) / max(float(np.linalg.norm(direction[:2])), 1e-9)
        self._push_arrow.points = np.array([[point - length * direction, point]], dtype=np.float32)
        self._push_arrow.visible = True
        self._push_until = time.monotonic() + PUSH_ARROW_S

    @property
    def push_arrow_visible(self) -> bool:
        return bool(self._push_arrow.visible)

    # --- per frame ------------------------------------------------------------------------
    def update(self, data: mujoco.MjData, markers: BalanceMarkers | None) -> None:
        """Pose every body and marker; call inside `server.atomic()` so a frame lands whole."""
        for body, frame in self._body_frames.items():
            frame.position = data.xpos[body]
            frame.wxyz = data.xquat[body]
        if markers is not None:
            self._update_markers(markers)
        if self._push_arrow.visible and time.monotonic() > self._push_until:
            self._push_arrow.visible = False

    def _update_markers(self, m: BalanceMarkers) -> None:
        self._com.visible = _finite(m.com)
        if self._com.visible:
            self._com.position = m.com
        has_cop = m.has_cop and _finite(m.cop, m.com_cop_true)
        self._cop.visible = has_cop and self.show_cop
        self._com_cop_arrows.visible = has_cop
        self._com_estimate.visible = has_cop and _finite(m.com_cop_estimate)
        if has_cop:
            self._cop.position = m.cop
            self._set_pair(self._com_cop_arrows, m.cop, m.com_cop_true, m.com_cop_estimate)
            if self._com_estimate.visible:
                self._com_estimate.position = m.cop + m.com_cop_estimate
        show_velocity = self.show_velocity and _finite(m.com, m.velocity_true)
        self._velocity_arrows.visible = show_velocity
        if show_velocity:
            s = VELOCITY_ARROW_SECONDS
            self._set_pair(self._velocity_arrows, m.com, s * m.velocity_true, s * m.velocity_estimate)
        self._update_feet(m)

    def _update_feet(self, m: BalanceMarkers) -> None:
        """Contact-force arrows up from each loaded foot and the support polygon (the convex hull
        of the loaded feet, drawn at their contact points)."""
        have = m.feet_pos is not None and m.feet_force is not None
        loaded = np.zeros(0, dtype=int)
        if have:
            pos, force = np.asarray(m.feet_pos, float).reshape(-1, 3), np.asarray(m.feet_force, float).reshape(-1)
            ok = np.isfinite(force) & np.all(np.isfinite(pos), axis=1)
            loaded = np.flatnonzero(ok & (force > LOADED_N))
        show_arrows = self.show_foot_forces and len(loaded) > 0
        self._foot_arrows.visible = show_arrows
        if show_arrows:
            starts = pos[loaded]
            ends = starts + np.outer(FOOT_FORCE_M_PER_N * force[loaded], [0.0, 0.0, 1.0])
            if len(self._foot_arrows.points) != len(loaded):
                self._foot_arrows.colors = np.tile(np.array(FOOT_FORCE_RGB, dtype=np.uint8), (len(loaded), 1))
            self._foot_arrows.points = np.stack([starts, ends], axis=1).astype(np.float32)
        show_support = self.show_support and len(loaded) >= 2
        self._support.visible = show_support
        if show_support:
            corners = pos[loaded][convex_hull_2d(pos[loaded][:, :2])] + np.array([0.0, 0.0, 0.003])
            loop = corners if len(corners) == 2 else np.concatenate([corners, corners[:1]])
            segments = np.stack([loop[:-1], loop[1:]], axis=1).astype(np.float32)
            # the colour stays the one uniform RGB it was made with: viser 1.1.1 draws per-vertex
            # line colours white (seen in headless Chromium), a uniform one as given
            self._support.points = segments

    @staticmethod
    def _set_pair(arrows, start: np.ndarray, truth: np.ndarray, estimate: np.ndarray) -> None:
        """Truth and estimate arrows from one point; the truth alone when there is no estimate."""
        pairs = [[start, start + truth]] + ([[start, start + estimate]] if _finite(estimate) else [])
        if len(pairs) != len(arrows.points):   # colours go out only when the arrow count changes
            arrows.colors = np.array([TRUTH_RGB, ESTIMATE_RGB][:len(pairs)], dtype=np.uint8)
        arrows.points = np.array(pairs, dtype=np.float32)

    def set_view(self, offset: np.ndarray) -> None:
        """Point every tab's camera (and the view of tabs opened later) at FOCUS from `offset`."""
        self.server.initial_camera.position = FOCUS + offset
        self.server.initial_camera.look_at = FOCUS
        for client in self.server.get_clients().values():
            with client.atomic():
                client.camera.position = FOCUS + offset
                client.camera.look_at = FOCUS

    def center_on(self, robot_xy: np.ndarray, ground_z: float) -> None:
        """Shift the world so the robot stays at the origin of every tab's view (see module doc);
        the ground height, not the trunk's, so rearing up does not bob the view."""
        if self.follow:
            self._world.position = (-float(robot_xy[0]), -float(robot_xy[1]), -float(ground_z))
