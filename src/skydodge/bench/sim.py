"""``skydodge bench sim``: how fast the simulator steps and renders, beside PyBullet.

Figures (JSON keys):

* ``sim_steps_per_s`` — ``Avoid-v0`` steps per second, one env (kinematic backend);
* ``sim_steps_per_s_batched`` — env steps per second of ``AvoidVectorEnv`` (``num_envs`` at once);
* ``render_fps`` / ``render_fps_batched`` — 320×240 frames per second of ``Renderer.render`` and
  of ``Renderer.render_batch`` (``batch`` cameras per call) on encounter scenes;
* ``pybullet_tiny_fps`` — PyBullet's ``ER_TINY_RENDERER`` ``getCameraImage`` at 320×240 on a
  comparable scene (a textured ground plane and an intruder built from the same primitives:
  ellipsoids as scaled spheres, boxes), measured in the same run;
* ``render_batched_vs_pybullet`` — the ratio of the two.

Every figure is the best of three timed windows of ``seconds / 3``, so a background hiccup on a
2-core machine does not decide the result.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from rich.progress import Progress

from skydodge.envs.avoid import AvoidEnv, EnvConfig
from skydodge.envs.vector import AvoidVectorEnv
from skydodge.errors import SkydodgeError
from skydodge.sim.camera import PinholeCamera
from skydodge.sim.encounters import generate_suite
from skydodge.sim.render import Renderer
from skydodge.sim.world import EncounterWorld


def rate(work: Callable[[], int], seconds: float) -> float:
    """Units of work per second: ``work()`` returns how many units one call did."""
    work()  # warm-up: caches, lazy imports, thread pools
    best = 0.0
    for _ in range(3):
        done, start = 0, time.perf_counter()
        while (elapsed := time.perf_counter() - start) < seconds / 3:
            done += work()
        best = max(best, done / elapsed)
    return best


def single_env_rate(seconds: float) -> float:
    env = AvoidEnv(EnvConfig())
    env.reset(seed=0)
    action = np.zeros(2, np.float32)

    def work() -> int:
        for _ in range(100):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        return 100

    return rate(work, seconds)


def vector_env_rate(seconds: float, num_envs: int) -> float:
    env = AvoidVectorEnv(num_envs)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (num_envs, 2)).astype(np.float32)

    def work() -> int:
        env.step(actions)
        return num_envs

    return rate(work, seconds)


def encounter_scenes(count: int) -> list:
    """Scenes from real encounters, half-way to CPA (intruders of every size in view)."""
    suite = generate_suite("bench", count, seed=0)
    world = EncounterWorld(PinholeCamera(EnvConfig().camera))
    world.reset(suite.encounters)
    for _ in range(int(10 / world.dt)):
        world.step(world.mission_heading, np.zeros(count))
    return world.scenes()


def render_rates(seconds: float, batch: int) -> tuple[float, float]:
    config = EnvConfig()
    renderer = Renderer(PinholeCamera(config.camera), config.render, seed=0)
    scenes = encounter_scenes(batch)

    def single() -> int:
        for scene in scenes[:8]:
            renderer.render(scene)
        return 8

    def batched() -> int:
        renderer.render_batch(scenes)
        return len(scenes)

    return rate(single, seconds), rate(batched, seconds)


def pybullet_rate(seconds: float, width: int = 320, height: int = 240) -> float:
    """PyBullet's software renderer on a comparable scene: ground plane and a light aircraft."""
    try:
        import pybullet
        import pybullet_data
    except ImportError:
        raise SkydodgeError(
            "the PyBullet peer is not installed; install the dev group "
            "(`uv sync`) to run `skydodge bench sim`"
        ) from None
    from skydodge.sim.intruders import fixed_wing_shape

    client = pybullet.connect(pybullet.DIRECT)
    try:
        pybullet.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
        pybullet.loadURDF("plane.urdf", globalScaling=100.0, physicsClientId=client)
        for part in fixed_wing_shape():
            if part.kind == "box":
                shape = pybullet.createVisualShape(
                    pybullet.GEOM_BOX,
                    halfExtents=part.half_extents.tolist(),
                    physicsClientId=client,
                )
            else:  # an ellipsoid: a unit-sphere mesh scaled per axis
                shape = pybullet.createVisualShape(
                    pybullet.GEOM_MESH,
                    fileName="sphere_smooth.obj",
                    meshScale=part.half_extents.tolist(),
                    physicsClientId=client,
                )
            pybullet.createMultiBody(
                baseVisualShapeIndex=shape,
                basePosition=(part.centre * [1, -1, -1] + [60, 0, 150]).tolist(),
                physicsClientId=client,
            )
        view = pybullet.computeViewMatrix([0, 0, 150], [1, 0, 150], [0, 0, 1])
        projection = pybullet.computeProjectionMatrixFOV(
            fov=float(np.degrees(2 * np.arctan(np.tan(np.radians(30)) * height / width))),
            aspect=width / height,
            nearVal=0.5,
            farVal=20000.0,
        )

        def work() -> int:
            pybullet.getCameraImage(
                width,
                height,
                view,
                projection,
                renderer=pybullet.ER_TINY_RENDERER,
                physicsClientId=client,
            )
            return 1

        return rate(work, seconds)
    finally:
        pybullet.disconnect(client)


def run_sim_benchmark(
    seconds: float = 3.0, num_envs: int = 16384, batch: int = 64, progress: bool = False
) -> dict[str, float]:
    """All figures of this benchmark, measured in one run (module docstring)."""
    steps = [
        ("sim_steps_per_s", lambda: single_env_rate(seconds)),
        ("sim_steps_per_s_batched", lambda: vector_env_rate(seconds, num_envs)),
        ("render", lambda: render_rates(seconds, batch)),
        ("pybullet_tiny_fps", lambda: pybullet_rate(seconds)),
    ]
    results: dict[str, float] = {}
    with Progress(transient=True, disable=not progress) as bar:
        task = bar.add_task("benchmarking", total=len(steps))
        for name, measure in steps:
            bar.update(task, description=f"measuring {name}")
            value = measure()
            if name == "render":
                results["render_fps"], results["render_fps_batched"] = value
            else:
                results[name] = value
            bar.advance(task)
    results["render_batched_vs_pybullet"] = (
        results["render_fps_batched"] / results["pybullet_tiny_fps"]
    )
    results |= {"num_envs": num_envs, "render_batch": batch}
    return results
