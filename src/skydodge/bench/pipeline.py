"""``skydodge bench pipeline``: how fast an agent closes the loop, and how fast a suite is flown.

Figures (JSON keys):

* ``pipeline_hz`` — camera frames per second through the agent's stages, one encounter at a
  time (one UAV's control loop): detector + tracker + policy for the vision agent, the policy
  for the others; the renderer and the dynamics excluded;
* ``pipeline_hz_with_render`` — the same with each frame rendered first (320×240 by default),
  the loop as the simulator closes it;
* ``stage_ms`` — milliseconds per frame in each stage, ``render`` included;
* ``encounters_per_s_1w`` / ``encounters_per_s_2w`` — encounters per second of the evaluation
  runner on an ``mc:N`` suite (agent and unequipped reference, in batches of the default size
  or half the suite, whichever is smaller) with one worker (in this process) and two (a local
  process pool, its start-up included: what a user waits for); left out with
  ``suite_encounters=0`` (the vision agent at the ``daa`` presets flies a suite in hours);
* ``camera`` — the camera preset the loop saw (``--camera``; ``paper`` by default).

Any agent can be measured (``--agent``); the control-loop figures use encounters of the reserved
evaluation seed, so every agent sees the same frames.
"""

from __future__ import annotations

import time

from rich.progress import Progress

from skydodge.envs.avoid import EnvConfig
from skydodge.eval.runner import RunConfig, encounter_seeds, resolve_eval_suite, run_suite
from skydodge.pipeline import AgentSpec, make_agent
from skydodge.rollout import fly
from skydodge.shipped import display_path
from skydodge.sim.camera import PinholeCamera
from skydodge.sim.render import Renderer


def control_loop(agent: AgentSpec, encounters: int, config: EnvConfig) -> dict:
    """Fly ``encounters`` one at a time, rendering every frame; the agent's stage timings."""
    config = config.model_copy(update={"terminate_on_nmac": False})  # as the runner flies
    flyer = make_agent(agent, config)
    renderer = Renderer(PinholeCamera(config.camera), config.render, config.scenery_seed)
    suite = resolve_eval_suite(f"mc:{encounters}")
    stage_s: dict[str, float] = {}
    frames = 0
    for index, spec in enumerate(suite.encounters):
        flight = fly(flyer, [spec], [encounter_seeds(suite.seed, index)], config, renderer)
        for stage, seconds in flight.stage_s.items():
            stage_s[stage] = stage_s.get(stage, 0.0) + seconds
        frames += flight.encounter_frames
    agent_s = sum(seconds for stage, seconds in stage_s.items() if stage != "render")
    return {
        "pipeline_hz": frames / agent_s,
        "pipeline_hz_with_render": frames / (agent_s + stage_s["render"]),
        "stage_ms": {stage: 1000.0 * seconds / frames for stage, seconds in stage_s.items()},
        "control_loop_frames": frames,
    }


def runner_rate(run: RunConfig, encounters: int, workers: int) -> float:
    suite = resolve_eval_suite(f"mc:{encounters}")
    start = time.perf_counter()
    run_suite(suite, run, workers=workers)
    return encounters / (time.perf_counter() - start)


def run_pipeline_benchmark(
    agent: AgentSpec,
    loop_encounters: int = 5,
    suite_encounters: int = 400,
    config: EnvConfig | None = None,
    progress: bool = False,
) -> dict:
    """All figures of this benchmark, measured in one run (module docstring)."""
    config = config or EnvConfig()
    # At most half the suite per batch, so that the two-worker pool has two batches to share
    # (a 10-encounter suite in one default 100-encounter batch leaves a worker idle); the same
    # batches for both figures, so that their ratio is the pool's alone.
    # (JSBSim flies one encounter at a time.)
    chunk = max(1, min(RunConfig.model_fields["chunk"].default, -(-suite_encounters // 2)))
    run = RunConfig(agent=agent, env=config, chunk=1 if config.backend == "jsbsim" else chunk)
    with Progress(transient=True, disable=not progress) as bar:
        task = bar.add_task(f"control loop of {agent.name}", total=3)
        results = control_loop(agent, loop_encounters, config)
        for workers in (1, 2) if suite_encounters else ():
            bar.update(task, advance=1, description=f"runner, {workers} worker(s)")
            results[f"encounters_per_s_{workers}w"] = runner_rate(run, suite_encounters, workers)
        bar.advance(task)
    return results | {
        "agent": agent.name,
        "policy": display_path(agent.policy_path) if agent.policy_path else None,
        "suite_encounters": suite_encounters,
        "chunk": run.chunk,
        "camera": config.camera_preset,
    }
