"""``skydodge bench sim``: how fast the simulator steps and renders, beside PyBullet.

Figures (JSON keys):

* ``sim_steps_per_s`` — ``Avoid-v0`` steps per second, one env (kinematic backend);
* ``sim_steps_per_s_batched`` — env steps per second of ``AvoidVectorEnv`` (``num_envs`` at once);
* ``render_fps`` / ``render_fps_batched`` — 320×240 frames per second of ``Renderer.render`` and
  of ``Renderer.render_batch`` (``batch`` cameras per call) on encounter scenes;
* ``render_fps_<preset>`` — frames per second of ``Renderer.render`` at each camera preset
  (``sim/presets.py``; ``-`` in a name becomes ``_``) on the same encounter scenes, the
  ``paper`` one being ``render_fps``; ``render_<preset>_vs_paper`` is its ratio to
  ``render_fps``. The presets' timed windows are taken in turn, so that a background load slows
  each alike and the ratios stay fair;
* ``renderer_mb_<preset>`` / ``render_peak_mb_<preset>`` — what a renderer holds once it has
  drawn a frame (its scratch images and noise buffer; the textures, shared by every renderer
  of a seed, are not counted) and the most a frame adds on top while it is drawn (its image and
  truth included), both as NumPy allocations traced by ``tracemalloc``, in MB;
* ``pybullet_tiny_fps`` — PyBullet's ``ER_TINY_RENDERER`` ``getCameraImage`` at 320×240 on a
  comparable scene (a textured ground plane and an intruder built from the same primitives:
  ellipsoids as scaled spheres, boxes), measured in the same run;
* ``render_batched_vs_pybullet`` — the ratio of the two.

Every figure is the best of three timed windows of ``seconds / 3``, so a background hiccup on a
2-core machine does not decide the result.
"""

from __future__ import annotations

import time
import tracemalloc
from collections.abc import Callable

import numpy as np
from rich.progress import Progress

from skydodge.envs.avoid import AvoidEnv, EnvConfig
from skydodge.envs.vector import AvoidVectorEnv
from skydodge.errors import SkydodgeError
from skydodge.sim.camera import PinholeCamera
from skydodge.sim.encounters import generate_suite
from skydodge.sim.presets import CAMERA_PRESETS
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


def interleaved_rates(works: dict[str, Callable[[], int]], seconds: float) -> dict[str, float]:
    """:func:`rate` of several works, each given ``seconds``, their timed windows taken in turn."""
    for work in works.values():
        work()
    best = dict.fromkeys(works, 0.0)
    for _ in range(3):
        for name, work in works.items():
            done, start = 0, time.perf_counter()
            while (elapsed := time.perf_counter() - start) < seconds / 3:
                done += work()
            best[name] = max(best[name], done / elapsed)
    return best


def in_turn(call: Callable[[object], object], items: list) -> Callable[[], int]:
    """A work for :func:`rate`: ``call`` on the next of ``items`` (cycling), one unit a call."""
    turn = iter(range(1 << 62))

    def work() -> int:
        call(items[next(turn) % len(items)])
        return 1

    return work


def preset_names(cameras: list[str] | None) -> list[str]:
    """The camera presets to measure: ``paper`` first (the ratios' reference, always), then
    ``cameras`` (default: every preset); an unknown name is refused."""
    names = ["paper", *(c for c in cameras or CAMERA_PRESETS if c != "paper")]
    unknown = [c for c in names if c not in CAMERA_PRESETS]
    if unknown:
        raise SkydodgeError(f"unknown camera presets {unknown}; choose from {list(CAMERA_PRESETS)}")
    return names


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


def batched_render_rate(seconds: float, batch: int) -> float:
    """320×240 frames/s of ``render_batch`` over ``batch`` encounter scenes a call."""
    config = EnvConfig()
    renderer = Renderer(PinholeCamera(config.camera), config.render, seed=0)
    scenes = encounter_scenes(batch)

    def batched() -> int:
        renderer.render_batch(scenes)
        return len(scenes)

    return rate(batched, seconds)


def camera_render_figures(seconds: float, cameras: list[str]) -> dict[str, float]:
    """Each preset's single-frame render rate, its ratio to paper's, and its memory (module
    docstring), on the same eight encounter scenes."""
    scenes = encounter_scenes(8)
    config = EnvConfig(camera={"width": 16, "height": 16})
    Renderer(PinholeCamera(config.camera), config.render, seed=0)  # the shared textures, cached
    renderers, figures = {}, {}
    for name in cameras:  # memory, traced apart from the timing (tracing slows allocation)
        key = name.replace("-", "_")
        config = EnvConfig(camera_preset=name)
        tracemalloc.start()
        renderer = Renderer(PinholeCamera(config.camera), config.render, seed=0)
        renderer.render(scenes[0])  # its scratch images are made on first use
        held, _ = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        for scene in scenes:
            renderer.render(scene)
        peak = tracemalloc.get_traced_memory()[1] - held
        tracemalloc.stop()
        renderers[name] = renderer
        figures[f"renderer_mb_{key}"] = held / 2**20
        figures[f"render_peak_mb_{key}"] = peak / 2**20

    works = {name: in_turn(renderer.render, scenes) for name, renderer in renderers.items()}
    rates = interleaved_rates(works, seconds)
    for name, fps in rates.items():
        key = name.replace("-", "_")
        figures[f"render_fps_{key}"] = fps
        if name != "paper":
            figures[f"render_{key}_vs_paper"] = fps / rates["paper"]
    return figures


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
    seconds: float = 3.0,
    num_envs: int = 16384,
    batch: int = 64,
    progress: bool = False,
    cameras: list[str] | None = None,
) -> dict[str, float]:
    """All figures of this benchmark, measured in one run (module docstring), the render rates
    at the camera presets ``cameras`` (default all; paper always, the ratios' reference)."""
    cameras = preset_names(cameras)
    steps = [
        ("sim_steps_per_s", lambda: single_env_rate(seconds)),
        ("sim_steps_per_s_batched", lambda: vector_env_rate(seconds, num_envs)),
        ("render_cameras", lambda: camera_render_figures(seconds, cameras)),
        ("render_fps_batched", lambda: batched_render_rate(seconds, batch)),
        ("pybullet_tiny_fps", lambda: pybullet_rate(seconds)),
    ]
    results: dict[str, float] = {}
    with Progress(transient=True, disable=not progress) as bar:
        task = bar.add_task("benchmarking", total=len(steps))
        for name, measure in steps:
            bar.update(task, description=f"measuring {name}")
            value = measure()
            if name == "render_cameras":
                results["render_fps"] = value["render_fps_paper"]
                by_camera = value
            else:
                results[name] = value
            bar.advance(task)
    results["render_batched_vs_pybullet"] = (
        results["render_fps_batched"] / results["pybullet_tiny_fps"]
    )
    return results | {"num_envs": num_envs, "render_batch": batch} | by_camera
