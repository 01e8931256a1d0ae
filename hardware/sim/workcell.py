"""The simulated workcell: table, Jaco2 arm with movable fingers, top-down RGB-D camera and a scene of objects.

``SimWorkcell.robot`` is a hardware.interfaces.Robot; its clock is simulated
(``robot.advance(dt)`` steps physics at 240 Hz). The ground-truth methods
(segmentation, poses, ``held``) are for evaluation and tests, never for
perception. Object ids in the segmentation mask are indices into
``SimWorkcell.objects`` (``SceneObject.id``), -1 for table, robot and background.
"""
from __future__ import annotations

import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pybullet

from hardware.errors import HardwareError, HardwareReason, SceneError
from hardware.interfaces import Robot
from hardware.robot_description import load_description
from hardware.sim.arm import SimArm
from hardware.sim.camera import SimCamera
from hardware.sim.gripper import SimGripper
from hardware.sim.scenes import SCENE_NAMES, ObjectSpec, SceneSpec, build_scene_spec, load_scene_file, spawn_object
from hardware.sim.world import SimWorld

SETTLE_S = 0.25  # the scene's poses are already at rest; this lets contacts with the new world form
HELD_HEIGHT = 0.10  # m above the table: the paper's success criterion
HELD_SLIP = 0.01  # m the object may move relative to the tool while it is held
HELD_CHECK_S = 0.1


@dataclass(frozen=True)
class SceneObject:
    """One object in the workcell. ``id`` is its index in ``SimWorkcell.objects`` and its value in the segmentation."""

    id: int
    body_id: int
    name: str
    category: str
    spec: ObjectSpec


def resolve_scene(scene: str | Path | SceneSpec, seed: int, shape_variants: bool = False,
                  category: str | None = None) -> SceneSpec:
    """A scene name, a scene file path, or a SceneSpec -> SceneSpec; ``shape_variants`` draws a named scene's
    objects in shape variants (the randomised world's scenes) and ``category`` its target's category
    (``build_scene_spec``), a file or a spec holds its own objects."""
    if isinstance(scene, SceneSpec):
        return scene
    if not isinstance(scene, Path) and scene in SCENE_NAMES:
        return build_scene_spec(str(scene), int(seed), category=category, shape_variants=shape_variants)
    text = str(scene)
    if isinstance(scene, Path) or text.lower().endswith(".json") or "/" in text or Path(text).is_file():
        return load_scene_file(scene)
    raise SceneError(f"unknown scene '{scene}': use one of {', '.join(SCENE_NAMES)} or a scene file (.json)")


def _pose_matrix(position, orientation) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.array(pybullet.getMatrixFromQuaternion(orientation)).reshape(3, 3)
    T[:3, 3] = position
    return T


def load_scene_objects(world: SimWorld, scene: SceneSpec) -> list[SceneObject]:
    """Spawn the scene's objects in ``world`` with the workcell's contact friction (also for data rendering)."""
    objects = []
    for index, spec in enumerate(scene.objects):
        body = spawn_object(world.client, spec, scene.base_dir)
        world.apply_contact_friction(body)
        objects.append(SceneObject(index, body, f"{spec.category}_{index}", spec.category, spec))
    return objects


def object_segmentation(camera: SimCamera, objects: list[SceneObject]) -> np.ndarray:
    """HxW int array: the SceneObject id the camera sees at each pixel, -1 for table, robot and background."""
    _, _, bodies = camera.render()
    ids = np.full(bodies.shape, -1, dtype=np.int64)
    for obj in objects:
        ids[bodies == obj.body_id] = obj.id
    return ids


class SimWorkcell:
    """A pybullet workcell with the Jaco2 at its home pose and the objects of ``scene`` resting on the table."""

    def __init__(self, scene: str | Path | SceneSpec = "single", seed: int = 0, gui: bool = False,
                 realtime: bool = False, depth_noise: bool = True, camera_size: tuple[int, int] = (640, 480),
                 camera_position=None, camera_look_at=None, camera_up=None, variation=None):
        """``camera_position`` / ``camera_look_at`` / ``camera_up`` (base frame, m) override the [camera] config pose;
        ``variation`` (hardware.sim.randomised.WorldVariation) dresses the scene and places the camera instead.
        A variation changes looks only: the randomised world's shape variants come with its scene
        (``resolve_scene(..., shape_variants=True)``)."""
        self.scene = resolve_scene(scene, seed)
        self.seed = int(seed)
        self.description = load_description()
        self.world = SimWorld(gui=gui, realtime=realtime)
        try:
            self._load_robot()
            self.objects = load_scene_objects(self.world, self.scene)
            if variation is None:
                self.camera = SimCamera(self.world, size=camera_size, noise=depth_noise, seed=self.seed,
                                        position=camera_position, look_at=camera_look_at, up=camera_up)
            else:
                self.camera = SimCamera(self.world, size=camera_size, noise=depth_noise, seed=self.seed, **asdict(variation.camera),
                                        light=variation.render_light(), depth_model=variation.depth_model)
                variation.dress(self.client, [o.body_id for o in self.objects], self.world.table_id)
            self.world.advance(SETTLE_S)
        except BaseException:
            self.world.close()
            raise
        self.robot = Robot(arm=self.arm, gripper=self.gripper, camera=self.camera, now=self.world.now,
                           advance=self.world.advance, shutdown=self.close, name="sim-jaco2")

    @property
    def client(self) -> int:
        return self.world.client

    def _load_robot(self) -> None:
        d = self.description
        with tempfile.TemporaryDirectory(prefix="hardware-sim-urdf-") as folder:
            urdf = Path(folder) / "j2s6s200.urdf"
            urdf.write_text(d.urdf_text(movable_fingers=True))
            try:
                self.robot_id = pybullet.loadURDF(str(urdf), basePosition=[0, 0, 0], useFixedBase=True,
                                                  flags=pybullet.URDF_USE_INERTIA_FROM_FILE, physicsClientId=self.client)
            except pybullet.error as exc:
                raise HardwareError(HardwareReason.BAD_URDF, f"{d.urdf_path}: pybullet cannot load the robot URDF ({exc})") from exc
        joints, links = {}, {}
        for index in range(pybullet.getNumJoints(self.robot_id, physicsClientId=self.client)):
            info = pybullet.getJointInfo(self.robot_id, index, physicsClientId=self.client)
            joints[info[1].decode()] = (index, info)
            links[info[12].decode()] = index
        missing = [n for n in d.arm_joints + d.finger_joints + d.finger_tip_joints if n not in joints]
        if missing or d.end_effector_frame not in links:
            raise HardwareError(HardwareReason.BAD_URDF, f"{d.urdf_path}: joints/links missing from the URDF: {', '.join(missing or [d.end_effector_frame])}")
        self.end_effector_link = links[d.end_effector_frame]
        arm_info = [joints[n][1] for n in d.arm_joints]
        urdf_text = d.urdf_text()
        continuous = np.array([f'<joint name="{n}" type="continuous"' in urdf_text for n in d.arm_joints])
        self.arm = SimArm(
            self.world, self.robot_id, [joints[n][0] for n in d.arm_joints], d.arm_joints, continuous,
            lower=np.array([i[8] for i in arm_info]), upper=np.array([i[9] for i in arm_info]),
            velocity=d.max_velocity, effort=np.array([i[10] for i in arm_info]), home=d.home)
        fingers = [joints[n][0] for n in d.finger_joints]
        tips = [joints[n][0] for n in d.finger_tip_joints]
        for link in fingers + tips:
            self.world.apply_contact_friction(self.robot_id, link)
        for link in (-1, 0, 1):  # the base and shoulder sit on the table top
            pybullet.setCollisionFilterPair(self.robot_id, self.world.table_id, link, -1, 0, physicsClientId=self.client)
        self.gripper = SimGripper(self.world, self.robot_id, fingers, tips, {self.robot_id, self.world.table_id})

    # ---- ground truth (evaluation and tests only) ----

    def segmentation(self) -> np.ndarray:
        """HxW int array: the SceneObject id seen at each camera pixel, -1 for table, robot and background."""
        return object_segmentation(self.camera, self.objects)

    def visible_pixels(self, obj: SceneObject) -> np.ndarray:
        """(N, 2) array of the (u, v) pixels where ``obj`` is visible to the camera."""
        rows, cols = np.nonzero(self.segmentation() == obj.id)
        return np.stack([cols, rows], axis=1)

    def object_pose(self, obj: SceneObject) -> np.ndarray:
        """4x4 T_base_object (the object's centre of mass frame)."""
        return _pose_matrix(*pybullet.getBasePositionAndOrientation(obj.body_id, physicsClientId=self.client))

    def object_height(self, obj: SceneObject) -> float:
        """Height of the object's lowest point above the table top (m)."""
        return float(pybullet.getAABB(obj.body_id, -1, physicsClientId=self.client)[0][2])

    def tcp_pose(self) -> np.ndarray:
        """4x4 T_base_tcp: the end-effector link's pose times T_end_effector_tcp."""
        state = pybullet.getLinkState(self.robot_id, self.end_effector_link, computeForwardKinematics=True,
                                      physicsClientId=self.client)
        return _pose_matrix(state[4], state[5]) @ self.description.T_end_effector_tcp

    def held(self, obj: SceneObject, duration: float = 2.0) -> bool:
        """The paper's success test (steps the simulation ``duration`` s): lifted >= 0.10 m and not slipping in the grip."""
        if self.object_height(obj) < HELD_HEIGHT:
            return False
        start = np.linalg.inv(self.tcp_pose()) @ self.object_pose(obj)
        elapsed = 0.0
        while elapsed < duration - 1e-9:
            step = min(HELD_CHECK_S, duration - elapsed)
            self.world.advance(step)
            elapsed += step
            if self.object_height(obj) < HELD_HEIGHT:
                return False
        now = np.linalg.inv(self.tcp_pose()) @ self.object_pose(obj)
        return bool(np.linalg.norm(now[:3, 3] - start[:3, 3]) <= HELD_SLIP)

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> "SimWorkcell":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
