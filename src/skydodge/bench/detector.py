"""``skydodge bench detector``: frames per second of every detector, batch 1, CPU.

Figures (JSON keys), each the best of three timed windows on the same rendered frames, 320×240
unless named otherwise:

* ``fps_cnn_onnx`` / ``fps_cnn_torch`` — the shipped CNN on ONNX Runtime and on eager PyTorch;
* ``fps_u2netp_onnx`` — the U²-NetP reference on ONNX Runtime (its speed does not depend on its
  weights, so untrained ones serve when none are shipped);
* ``fps_sr``, ``fps_fg``, ``fps_ft``, ``fps_tophat`` — the classical baselines;
* ``cnn_vs_u2netp`` — the ratio of the two ONNX figures, measured in the same run;
* ``fps_cnn_<preset>`` — the CNN on ONNX Runtime on whole rendered frames of each camera preset
  (``sim/presets.py``; ``-`` in a name becomes ``_``), greyscale where the preset is, tiled
  where a frame exceeds the detector's ``max_pixels`` (``daa``); ``cnn_<preset>_vs_paper`` is
  its ratio to ``paper``'s, their timed windows taken in turn; ``fps_cnn_daa_untiled`` is
  ``daa`` in one run of the network (what tiling costs);
* ``fps_pipeline_<preset>`` — for each ``daa`` preset, the default detector of that camera
  (the motion detector, ``perception/motion/``) and the tracker together, frames/s on
  consecutive frames of one encounter (each frame seen with the two before it, as in flight);
  ``pipeline_<preset>_vs_single_frame_cnn`` its ratio to ``fps_cnn_<preset>`` (the
  single-frame CNN on the same frames, without a tracker), their windows taken in turn. With
  one such preset asked for (``--camera``), ``fps_pipeline`` and ``fps_single_frame_cnn``
  name its two figures;
* ``threads`` — the CPU threads each method may use (all of the machine's, as deployed).

Every method sees the same frames, so a slow path in one cannot hide behind easier input.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.progress import track

from skydodge.bench.sim import in_turn
from skydodge.perception.saliency import CLASSICAL, SaliencyMethod, default_weights, make_method


def frames(count: int = 8) -> list[np.ndarray]:
    """Rendered 320×240 encounter frames (a fixed seed: every run times the same pixels)."""
    from skydodge.sim.camera import PinholeCamera
    from skydodge.sim.encounters import generate_suite
    from skydodge.sim.render import Renderer
    from skydodge.sim.world import EncounterWorld

    suite = generate_suite("bench", count, seed=5)
    camera = PinholeCamera()
    world = EncounterWorld(camera)
    world.reset(suite.encounters)
    for _ in range(150):  # 15 s into the encounters: intruders in view, at various sizes
        world.step(world.mission_heading, np.zeros(len(suite)))
    renderer = Renderer(camera, seed=0)
    return [renderer.render(scene)[0] for scene in world.scenes()]


def fps(method: SaliencyMethod, images: list[np.ndarray], seconds: float) -> float:
    method.predict(images[0])  # warm-up: sessions, kernels, caches
    best = 0.0
    for _ in range(3):
        done, start = 0, time.perf_counter()
        while (elapsed := time.perf_counter() - start) < seconds / 3:
            method.predict(images[done % len(images)])
            done += 1
        best = max(best, done / elapsed)
    return best


def untrained_u2netp(folder: Path) -> Path:
    """Freshly initialised U²-NetP weights (for timing only)."""
    import torch

    from skydodge.perception.saliency.infer import save_weights
    from skydodge.perception.saliency.models import build

    torch.manual_seed(0)
    path = folder / "u2netp_untrained.pt"
    save_weights(path, "u2netp", build("u2netp"))
    return path


def camera_figures(seconds: float, cameras: list[str]) -> dict[str, float]:
    """The CNN's frames/s on each camera preset's whole frames (module docstring)."""
    from skydodge.bench.sim import encounter_scenes, interleaved_rates
    from skydodge.envs.avoid import EnvConfig
    from skydodge.sim.camera import PinholeCamera
    from skydodge.sim.render import Renderer

    scenes = encounter_scenes(4)
    detector = make_method("cnn", backend="onnx")
    by_camera = {}
    for name in cameras:
        config = EnvConfig(camera_preset=name)
        renderer = Renderer(PinholeCamera(config.camera), config.render, seed=0)
        by_camera[name] = [renderer.render(scene)[0] for scene in scenes]
    works = {name: in_turn(detector.predict, images) for name, images in by_camera.items()}
    if "daa" in by_camera:
        from skydodge.perception.saliency.infer import LearnedSaliency

        untiled = LearnedSaliency("cnn", default_weights("cnn"), "onnx", max_pixels=1 << 62)
        works["daa_untiled"] = in_turn(untiled.predict, by_camera["daa"])
    daa = [name for name in cameras if name.startswith("daa")]
    for name in daa:
        works[f"pipeline_{name}"] = _pipeline_work(name)
    rates = interleaved_rates(works, seconds)
    figures = {
        f"fps_cnn_{name.replace('-', '_')}": fps
        for name, fps in rates.items()
        if not name.startswith("pipeline_")
    }
    for name in cameras:
        if name != "paper":
            figures[f"cnn_{name.replace('-', '_')}_vs_paper"] = rates[name] / rates["paper"]
    for name in daa:
        key = name.replace("-", "_")
        figures[f"fps_pipeline_{key}"] = rates[f"pipeline_{name}"]
        figures[f"pipeline_{key}_vs_single_frame_cnn"] = rates[f"pipeline_{name}"] / rates[name]
    if len(daa) == 1:
        figures["fps_pipeline"] = figures[f"fps_pipeline_{daa[0].replace('-', '_')}"]
        figures["fps_single_frame_cnn"] = figures[f"fps_cnn_{daa[0].replace('-', '_')}"]
    return figures


def _pipeline_work(camera: str, frames_count: int = 12):
    """A work for :func:`interleaved_rates`: the vision agent's observer (the default detector
    of ``camera`` and the tracker) on the next of ``frames_count`` consecutive frames of one
    encounter, with their attitudes."""
    from skydodge.envs.avoid import EnvConfig
    from skydodge.geometry import wrap_angle
    from skydodge.pipeline import AgentSpec, make_agent
    from skydodge.sim.camera import PinholeCamera
    from skydodge.sim.encounters import generate_suite
    from skydodge.sim.render import Renderer
    from skydodge.sim.world import EncounterWorld

    config = EnvConfig(camera_preset=camera)
    world = EncounterWorld(PinholeCamera(config.camera))
    world.reset(generate_suite("bench", 1, seed=0).encounters)
    renderer = Renderer(PinholeCamera(config.camera), config.render, seed=0)
    for _ in range(int(10 / world.dt)):  # 10 s in: the intruder in view
        world.step(world.mission_heading, np.zeros(1))
    sequence = []
    for _ in range(frames_count):
        own = world.ownship.state
        attitude = np.column_stack(
            [own.roll, own.pitch, wrap_angle(own.yaw - world.mission_heading)]
        )
        sequence.append((renderer.render(world.scenes()[0])[0][None], attitude))
        world.step(world.mission_heading + 0.2, np.full(1, 0.3))  # turning: the view rotates
    observer = make_agent(AgentSpec(name="vision"), config).observer
    observer.reset([0])
    active = np.ones(1, bool)
    return in_turn(lambda item: observer.observe(item[0], item[1], active), sequence)


def run_detector_benchmark(
    seconds: float = 3.0, progress: bool = True, cameras: list[str] | None = None
) -> dict[str, float]:
    """Every figure of the module docstring; the presets' at ``cameras`` (default all; paper,
    the ratios' reference, always)."""
    from skydodge.bench.sim import preset_names

    cameras = preset_names(cameras)
    images = frames()
    with tempfile.TemporaryDirectory() as folder:
        try:
            u2netp = default_weights("u2netp")
        except Exception:
            u2netp = untrained_u2netp(Path(folder))
        cnn_pt = default_weights("cnn").with_suffix(".pt")
        methods = {
            "cnn_onnx": make_method("cnn", backend="onnx"),
            "cnn_torch": make_method("cnn", cnn_pt, backend="torch"),
            "u2netp_onnx": make_method("u2netp", u2netp, backend="onnx"),
            **{name: make_method(name) for name in CLASSICAL},
        }
        results: dict[str, float] = {}
        for name, method in track(
            methods.items(), description="timing detectors", disable=not progress
        ):
            results[f"fps_{name}"] = fps(method, images, seconds)
    results["cnn_vs_u2netp"] = results["fps_cnn_onnx"] / results["fps_u2netp_onnx"]
    results |= camera_figures(seconds, cameras)
    results["threads"] = float(os.cpu_count() or 1)
    return results
