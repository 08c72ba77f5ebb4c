"""``skydodge bench safety``: encounters per second of the safety evaluation, per observer,
backend and worker count, measured in one run.

Figures (JSON keys):

* ``encounters_per_s_sensor_model`` — the vision agent on the sensor model
  (``perception/sensor_model/``), the runner's figure (its own flights and the unequipped
  references) on ``encounters`` Monte Carlo encounters in chunks of ``chunk``, with all of the
  machine's cores as workers; ``encounters_per_s_sensor_model_workers_<w>`` for each worker
  count, and ``…_ray_<w>`` on a local Ray instance of ``w`` CPUs when asked for;
* ``encounters_per_s_pixels`` — the same agent pixel by pixel (renderer, motion detector,
  tracker) on the first ``pixel_encounters`` of them, one worker per core;
* ``sensor_model_vs_pixels`` — the ratio of the two, measured on the same machine in the same
  run; ``encounters_per_s_oracle`` — the policy on the true state, the ceiling of any
  observer;
* ``encounter_frames_per_s_sensor_model`` — frames answered per second by the sensor model's
  agents (its speed whatever the encounters' length).

The encounters are a Monte Carlo suite of seed 7300, which no evaluation uses. The default
batch of 1000 is this 2-core machine's fastest with both cores busy (2026-12-24: 969, 1292 and
1216 encounters/s at 500, 1000 and 2000 a batch with 2 workers; 1108 at 4000): a batch's arrays
outgrow a core's cache, and two workers then share the memory bus rather than doubling.
"""

from __future__ import annotations

import os

from skydodge.envs.avoid import EnvConfig
from skydodge.eval.runner import RunConfig, first_encounters, resolve_eval_suite, run_suite
from skydodge.pipeline import AgentSpec

BENCH_SEED = 7300


def _rate(suite, run: RunConfig, workers: int, backend: str = "local") -> tuple[float, int]:
    done = run_suite(suite, run, backend=backend, workers=workers)
    frames = sum(round(r.duration_s * run.env.frame_rate_hz) for r in done.results)
    return done.encounters_per_s, frames / done.seconds


def run_safety_benchmark(
    camera: str = "daa-half",
    encounters: int = 16000,
    chunk: int = 1000,
    pixel_encounters: int = 2,
    ray: bool = False,
) -> dict:
    """The figures of the module docstring."""
    env = EnvConfig().with_camera(camera)
    cores = os.cpu_count() or 1
    suite = resolve_eval_suite(f"mc:{encounters}:{BENCH_SEED}", env.generator)
    model = RunConfig(agent=AgentSpec(name="vision", observer="sensor-model"), env=env, chunk=chunk)
    results: dict = {"camera": camera, "encounters": encounters, "chunk": chunk, "cores": cores}
    for workers in sorted({1, cores}):
        rate, frames = _rate(suite, model, workers)
        results[f"encounters_per_s_sensor_model_workers_{workers}"] = rate
        if workers == cores:
            results["encounters_per_s_sensor_model"] = rate
            results["encounter_frames_per_s_sensor_model"] = frames
    if ray:
        rate, _ = _rate(suite, model, cores, backend="ray")
        results[f"encounters_per_s_sensor_model_ray_{cores}"] = rate
    oracle = RunConfig(agent=AgentSpec(name="oracle"), env=env, chunk=chunk)
    results["encounters_per_s_oracle"] = _rate(suite, oracle, cores)[0]
    pixels = RunConfig(agent=AgentSpec(name="vision"), env=env, chunk=1)
    few = first_encounters(suite, pixel_encounters)
    results["pixel_encounters"] = pixel_encounters
    results["encounters_per_s_pixels"] = _rate(few, pixels, min(cores, pixel_encounters))[0]
    results["sensor_model_vs_pixels"] = (
        results["encounters_per_s_sensor_model"] / results["encounters_per_s_pixels"]
    )
    return results
