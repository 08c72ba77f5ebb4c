"""``skydodge bench detector``: frames per second of every detector at 320×240, batch 1, CPU.

Figures (JSON keys), each the best of three timed windows on the same rendered frames:

* ``fps_cnn_onnx`` / ``fps_cnn_torch`` — the shipped CNN on ONNX Runtime and on eager PyTorch;
* ``fps_u2netp_onnx`` — the U²-NetP reference on ONNX Runtime (its speed does not depend on its
  weights, so untrained ones serve when none are shipped);
* ``fps_sr``, ``fps_fg``, ``fps_ft``, ``fps_tophat`` — the classical baselines;
* ``cnn_vs_u2netp`` — the ratio of the two ONNX figures, measured in the same run;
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


def run_detector_benchmark(seconds: float = 3.0, progress: bool = True) -> dict[str, float]:
    """Every figure of the module docstring."""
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
    results["threads"] = float(os.cpu_count() or 1)
    return results
