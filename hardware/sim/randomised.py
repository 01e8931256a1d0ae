"""The randomised world: shape variants, per-object colours and textures, table, light, camera pose and a real depth sensor.

The plain workcell shows each category in one colour under one camera, and
perception tuned there learns those colours and that pixel scale. A
``WorldVariation`` is one seeded draw of everything a real set-up changes:

- every object's colour over the whole hue range, and a texture (stripes,
  spots, a label band) on about half of them;
- the table's colour and texture;
- the light's direction and intensity (TinyRenderer's light model);
- the camera pose: 0.5-1.0 m above the table, tilted up to 20 degrees, looking
  at the table centre, with a vertical field of view of 40-70 degrees; its
  pose and intrinsics are known to the executive (every frame carries them),
  as a calibrated real camera's are;
- a consumer stereo depth sensor's faults (``depth_sensor.StereoDepthModel``).

``WorldVariation.draw(seed)`` is reproducible; ``SimWorkcell(...,
variation=...)`` builds the workcell with it. ``world_scene(world, scene, seed)``
gives a seeded scene of either world with its variation (none in the plain
world): what every evaluation, benchmark and data set builds its workcells from.
A variation changes looks only; the randomised world's shapes come with its
scene: built with ``shape_variants`` (``build_scene_spec``,
``workcell.resolve_scene``), each
procedural object is one of its category's shape variants (a banana's length
and curl, a bottle's profile, a box's proportions, the animals' legs, body,
neck and tail: ``objects.ShapeVariant``). The same scene seed gives the same
categories, variants and places every time, but not the plain world's
shapes, nor, where a variant settles otherwise, its places.
"""
from __future__ import annotations

import atexit
import colorsys
import math
import shutil
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
import pybullet

from hardware.robot_description import load_description
from hardware.sim.depth_sensor import StereoDepthModel
from hardware.sim.scenes import SceneSpec
from hardware.sim.workcell import resolve_scene

TEXTURES = ("plain", "stripes", "spots", "label")
TEXTURE_PX = 128
MAX_TILT_DEG, HEIGHT_RANGE_M, FOV_RANGE_DEG = 20.0, (0.5, 1.0), (40.0, 70.0)


@dataclass(frozen=True)
class Look:
    """How one surface looks: a base colour (rgb 0..1), and a texture with a second colour."""

    rgb: tuple[float, float, float]
    texture: str = "plain"
    second: tuple[float, float, float] = (1.0, 1.0, 1.0)
    period: int = 16  # texture feature size in texture pixels


@dataclass(frozen=True)
class Light:
    direction: tuple[float, float, float]
    ambient: float
    diffuse: float
    specular: float


@dataclass(frozen=True)
class CameraPose:
    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    up: tuple[float, float, float]
    vertical_fov_deg: float


@dataclass(frozen=True)
class WorldVariation:
    seed: int
    object_looks: tuple[Look, ...]  # the scene's objects in order (cycled when the scene has more)
    table: Look
    light: Light
    camera: CameraPose
    depth_model: StereoDepthModel = StereoDepthModel()

    @staticmethod
    def draw(seed: int, objects: int = 8) -> "WorldVariation":
        """One seeded variation; the camera looks at the configured camera's target (the workspace centre)."""
        cfg = load_description().config["camera"]
        rng = np.random.default_rng([int(seed), 2323])
        looks = tuple(_random_look(rng, textured=rng.random() < 0.5) for _ in range(objects))
        table = _random_look(rng, textured=rng.random() < 0.5, saturation=(0.0, 0.4), value=(0.35, 0.9))
        azimuth, elevation = rng.uniform(0, 2 * math.pi), rng.uniform(math.radians(35), math.radians(85))
        light = Light((math.cos(azimuth) * math.cos(elevation), math.sin(azimuth) * math.cos(elevation), math.sin(elevation)),
                      ambient=float(rng.uniform(0.4, 0.8)), diffuse=float(rng.uniform(0.3, 0.7)),
                      specular=float(rng.uniform(0.0, 0.3)))
        height = float(rng.uniform(*HEIGHT_RANGE_M))
        tilt, heading = math.radians(rng.uniform(0.0, MAX_TILT_DEG)), rng.uniform(0, 2 * math.pi)
        cx, cy, cz = (float(v) for v in cfg["look_at"])
        offset = height * math.tan(tilt)
        position = (cx + offset * math.cos(heading), cy + offset * math.sin(heading), cz + height)
        # The configured "up" (image rows along the table): never parallel to a view at most 20 degrees off vertical.
        camera = CameraPose(position, (cx, cy, cz), tuple(float(v) for v in cfg["up"]), float(rng.uniform(*FOV_RANGE_DEG)))
        return WorldVariation(int(seed), looks, table, light, camera)

    def render_light(self) -> dict:
        """``getCameraImage`` keyword arguments for this light (TinyRenderer)."""
        return dict(lightDirection=list(self.light.direction), lightColor=[1.0, 1.0, 1.0], lightDistance=2.0,
                    lightAmbientCoeff=self.light.ambient, lightDiffuseCoeff=self.light.diffuse,
                    lightSpecularCoeff=self.light.specular)

    def dress(self, client: int, bodies: list[int], table: int) -> None:
        """Give the scene's bodies and the table their looks."""
        for i, body in enumerate(bodies):
            _apply_look(client, body, self.object_looks[i % len(self.object_looks)])
        if table >= 0:
            _apply_look(client, table, self.table)


def world_scene(world: str, scene: str | Path | SceneSpec, seed: int,
                category: str | None = None) -> tuple[SceneSpec, WorldVariation | None]:
    """The scene ``scene`` (a name, a scene file or a SceneSpec, see ``resolve_scene``) of ``world`` for ``seed``
    and the variation that dresses it: "plain" is the workcell as configured (no variation), "randomised"
    draws a named scene's objects in shape variants and its look from the same seed."""
    randomised = world == "randomised"
    spec = resolve_scene(scene, seed, shape_variants=randomised, category=category)
    return spec, WorldVariation.draw(seed) if randomised else None


def _random_look(rng: np.random.Generator, textured: bool, saturation=(0.25, 1.0), value=(0.2, 1.0)) -> Look:
    def colour() -> tuple[float, float, float]:
        return tuple(float(c) for c in colorsys.hsv_to_rgb(rng.uniform(0, 1), rng.uniform(*saturation), rng.uniform(*value)))

    texture = str(rng.choice(TEXTURES[1:])) if textured else "plain"
    return Look(colour(), texture, colour(), int(rng.integers(6, 33)))


@lru_cache(maxsize=1)
def _texture_dir() -> Path:
    folder = Path(tempfile.mkdtemp(prefix="hardware-sim-textures-"))
    atexit.register(shutil.rmtree, folder, True)
    return folder


def texture_image(look: Look) -> np.ndarray:
    """The look's texture as a TEXTURE_PX square RGB uint8 image."""
    base = np.array(look.rgb) * 255.0
    second = np.array(look.second) * 255.0
    image = np.tile(base, (TEXTURE_PX, TEXTURE_PX, 1))
    rows, cols = np.mgrid[0:TEXTURE_PX, 0:TEXTURE_PX]
    if look.texture == "stripes":
        image[(rows // look.period) % 2 == 1] = second
    elif look.texture == "spots":
        cell = look.period * 2
        d2 = (rows % cell - cell / 2) ** 2 + (cols % cell - cell / 2) ** 2
        image[d2 < (look.period / 2) ** 2] = second
    elif look.texture == "label":
        band = (rows > TEXTURE_PX * 0.35) & (rows < TEXTURE_PX * 0.65)
        image[band] = second
        image[band & ((cols // max(3, look.period // 3)) % 3 == 0) & ((rows // 4) % 2 == 0)] = base * 0.3
    return image.astype(np.uint8)


def _apply_look(client: int, body: int, look: Look) -> None:
    links = [-1] + list(range(pybullet.getNumJoints(body, physicsClientId=client)))
    if look.texture == "plain":
        for link in links:
            pybullet.changeVisualShape(body, link, rgbaColor=[*look.rgb, 1.0], physicsClientId=client)
        return
    path = _texture_dir() / f"{abs(hash(look))}.png"
    if not path.exists():
        cv2.imwrite(str(path), cv2.cvtColor(texture_image(look), cv2.COLOR_RGB2BGR))
    texture = pybullet.loadTexture(str(path), physicsClientId=client)
    for link in links:  # white: the texture's own colours, not multiplied by a tint
        pybullet.changeVisualShape(body, link, rgbaColor=[1.0, 1.0, 1.0, 1.0], textureUniqueId=texture,
                                   physicsClientId=client)
