"""Training runs: the RBF actor–critic or an SB3 baseline, with logs, checkpoints and resume.

A run lives in one folder::

    OUT/config.json       the TrainConfig (a resumed run must ask for the same, bar its budget)
    OUT/episodes.csv      one row per finished training episode: step, episode, return, length,
                          goal, nmac
    OUT/evals.csv         the deterministic policy on the evaluation suite every ``eval_every``
                          steps: step, episodes, success_rate, nmac_rate, miss_median_m
    OUT/tensorboard/      the same rows for TensorBoard (``boards.py``); an SB3 run adds its
                          own losses and rates under ``tensorboard/sb3/``
    OUT/checkpoint.pkl    everything needed to continue (RBF: agent, traces, RNG, the vector
                          env mid-flight) — written atomically every ``checkpoint_every`` steps
    OUT/policy.npz|zip    the trained policy (RBF actor–critic ``.npz``, SB3 ``.zip``)

*Steps* are environment transitions summed over the parallel envs, the unit every algorithm is
budgeted and plotted in. A run that learns from demonstrations starts its step count at the
number of demonstrated transitions: the pilot's flying is experience too, and counting it keeps
the comparison with learners that start from nothing honest.

Resume is exact for the RBF actor–critic: the checkpoint holds the agent, its eligibility
traces, its RNG, the vector env mid-flight (every encounter's state and the env's RNG) and the
log lengths, so a run stopped and resumed produces the same weights and logs as one that never
stopped. SB3 runs resume from the saved model, replay buffer and step count; SB3 re-seeds and
resets its env on load, so they continue the run but do not repeat it bit for bit.
"""

from __future__ import annotations

import csv
import json
import os
import pickle
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from skydodge.boards import add_figures, open_board
from skydodge.config import StrictModel
from skydodge.control import ControlError
from skydodge.control.actor_critic import ActorCriticConfig, RBFActorCritic
from skydodge.control.demos import load_demos
from skydodge.control.evaluate import evaluate
from skydodge.control.policy import Policy
from skydodge.envs.avoid import EnvConfig
from skydodge.envs.vector import AvoidVectorEnv
from skydodge.errors import Interrupted
from skydodge.files import atomic_write_bytes, atomic_write_text
from skydodge.outputs import check_output_folder
from skydodge.sim.encounters import GeneratorConfig, resolve_suite

Algo = Literal["rbf-ac", "sac", "ppo"]
EPISODE_FIELDS = ("step", "episode", "return", "length", "goal", "nmac")
EVAL_FIELDS = ("step", "episodes", "success_rate", "nmac_rate", "miss_median_m")


def training_env() -> EnvConfig:
    """The env every algorithm trains in: random encounters, all of them colliding if flown
    straight (the ones worth learning from), ending at an NMAC."""
    return EnvConfig(generator=GeneratorConfig(colliding_fraction=1.0))


class TrainConfig(StrictModel):
    """One training run (module docstring for the units)."""

    algo: Algo = "rbf-ac"
    seed: int = Field(0, ge=0)
    steps: int = Field(60_000, ge=1, description="budget: environment steps")
    max_episodes: int | None = Field(
        None, ge=1, description="budget: training episodes, demonstrations included"
    )
    num_envs: int = Field(8, ge=1, description="parallel encounters")
    eval_every: int = Field(2_000, ge=1)
    eval_suite: str = Field("validation", description="suite name or file")
    checkpoint_every: int = Field(10_000, ge=1)
    demos: str | None = Field(None, description="folder of demonstrations (rbf-ac only)")
    observer: Literal["truth", "sensor-model"] = Field(
        "truth",
        description="what the learner observes: the true state, or what the camera chain would "
        "give (the shipped sensor model of env's camera); the reward, and the evaluations on "
        "eval_suite, stay the true state's",
    )
    agent: ActorCriticConfig = Field(default_factory=ActorCriticConfig)
    env: EnvConfig = Field(default_factory=training_env)

    def same_run(self, other: TrainConfig) -> bool:
        """Is ``other`` this run, perhaps with a larger budget?"""
        budget = {"steps", "max_episodes"}
        return self.model_dump(exclude=budget) == other.model_dump(exclude=budget)


def training_vector_env(config: TrainConfig) -> AvoidVectorEnv:
    """The run's parallel encounters, observed as ``config.observer`` says."""
    sensor = None
    if config.observer == "sensor-model":
        from skydodge.perception.sensor_model.model import SensorObserver, load_for_env

        sensor = SensorObserver(load_for_env(None, config.env), config.env.frame_rate_hz)
    return AvoidVectorEnv(config.num_envs, config.env, sensor=sensor)


class RunLog:
    """The CSV logs of a run, appended as it goes and cut back to a checkpoint on resume, and
    their TensorBoard twin (``boards.py``), written again from the rows the CSVs keep."""

    def __init__(self, out: Path, rows: dict[str, int] | None = None) -> None:
        self.files = {"episodes": out / "episodes.csv", "evals": out / "evals.csv"}
        self.fields = {"episodes": EPISODE_FIELDS, "evals": EVAL_FIELDS}
        self.rows = {"episodes": 0, "evals": 0}
        self.last_eval: tuple[int, float] | None = None  # (step, success rate)
        board_rows = []
        for name, fields in self.fields.items():
            path = self.files[name]
            kept = path.read_text().splitlines()[1 : 1 + rows[name]] if rows else []
            self.rows[name] = len(kept)
            atomic_write_text(path, "\n".join([",".join(fields), *kept]) + "\n")
            board_rows += [self._board_row(name, line.split(",")) for line in kept]
            if name == "evals" and kept:
                step, _, success, *_ = kept[-1].split(",")
                self.last_eval = int(step), float(success)
        self.board = open_board(out / "tensorboard", board_rows)

    def _board_row(self, name: str, values: list) -> tuple[str, int, dict]:
        step, *figures = values
        return name, int(step), dict(zip(self.fields[name][1:], map(float, figures), strict=True))

    def _append(self, name: str, values: list) -> None:
        with self.files[name].open("a", newline="") as file:
            csv.writer(file).writerow(values)
        self.rows[name] += 1
        add_figures(self.board, *self._board_row(name, values))

    def flush(self) -> None:
        """Put the board's pending events on disk: at each checkpoint, which is all that an
        interrupted run keeps."""
        self.board.flush()

    def close(self) -> None:
        self.board.close()

    def episodes(self, step: int, done: int, final_info: dict, ended: np.ndarray) -> int:
        """Log the episodes that ended this step, numbered on from ``done``; returns how many."""
        for number, row in enumerate(np.flatnonzero(ended), start=done + 1):
            self._append(
                "episodes",
                [
                    step,
                    number,
                    f"{final_info['episode_return'][row]:.6g}",
                    int(final_info["episode_length"][row]),
                    int(final_info["goal"][row]),
                    int(final_info["nmac"][row]),
                ],
            )
        return int(ended.sum())

    def evaluation(self, step: int, episodes: int, summary: dict) -> None:
        self.last_eval = step, summary["success_rate"]
        self._append(
            "evals",
            [
                step,
                episodes,
                f"{summary['success_rate']:.4f}",
                f"{summary['nmac_rate']:.4f}",
                f"{summary['miss_median_m']:.1f}",
            ],
        )


class Schedule:
    """Fires once each time the step count passes a multiple of ``every``."""

    def __init__(self, every: int, step: int = 0) -> None:
        self.every, self.next = every, step

    def due(self, step: int) -> bool:
        if step < self.next:
            return False
        self.next = (step // self.every + 1) * self.every
        return True


@contextmanager
def progress_bar(config: TrainConfig, enabled: bool) -> Iterator:
    columns = (
        TextColumn(f"{config.algo} seed {config.seed}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[status]}"),
        TimeElapsedColumn(),
    )
    with Progress(*columns, disable=not enabled, transient=True) as bar:
        task = bar.add_task("train", total=config.steps, status="")

        def update(step: int, log: RunLog) -> None:
            success = f"{log.last_eval[1]:.0%}" if log.last_eval else "-"
            status = f"episodes {log.rows['episodes']}, eval success {success}"
            bar.update(task, completed=min(step, config.steps), status=status)

        yield update


def train(config: TrainConfig, out: Path, resume: bool = False, progress: bool = False) -> Path:
    """Run (or resume) training into ``out``; returns the trained policy's path. The inputs
    (demonstrations, the eval suite) are read before anything is written, so a bad one leaves
    no run folder behind; an interrupted run keeps its last checkpoint."""
    if config.demos is not None and config.algo != "rbf-ac":
        raise ControlError("--demos is for the RBF actor–critic; SB3 baselines learn online only")
    check_output_folder(out, [config.demos], "--out")
    demos = load_demos(config.demos) if config.demos and not resume else []
    resolve_suite(config.eval_suite)
    out.mkdir(parents=True, exist_ok=True)
    saved_config = out / "config.json"
    if resume:
        if not saved_config.exists():
            raise ControlError(f"nothing to resume in {out}: no config.json")
        previous = TrainConfig.model_validate_json(saved_config.read_text())
        if not previous.same_run(config):
            raise ControlError(
                f"{out} holds a different run ({saved_config}); resume takes the same options, "
                "bar --steps/--episodes"
            )
    elif (out / "checkpoint.pkl").exists():
        raise ControlError(f"{out} already holds a run; pass --resume or choose another --out")
    atomic_write_text(saved_config, config.model_dump_json(indent=1))
    try:
        if config.algo == "rbf-ac":
            return train_rbf(config, out, resume, progress, demos)
        return train_sb3(config, out, resume, progress)
    except KeyboardInterrupt:
        if (out / "checkpoint.pkl").exists():
            kept = "its last checkpoint: the same command with --resume goes on from there"
        else:
            kept = "no checkpoint (none was due yet): the same command starts it again"
        raise Interrupted(f"interrupted: {out} keeps {kept}") from None


def evaluate_into(
    log: RunLog, policy: Policy, suite, config: TrainConfig, step: int, episodes: int
) -> None:
    """Evaluate the policy at ``step``, once: a resumed run does not repeat its last eval."""
    if log.last_eval is None or log.last_eval[0] != step:
        log.evaluation(step, episodes, evaluate(policy, suite, config.env).summary())


# ------------------------------------------------------------------ RBF actor–critic
def train_rbf(
    config: TrainConfig, out: Path, resume: bool, progress: bool, demos: list | None = None
) -> Path:
    suite = resolve_suite(config.eval_suite)
    checkpoint = out / "checkpoint.pkl"
    if resume:
        state = read_checkpoint(checkpoint)
        agent, rng, env = state["agent"], state["rng"], state["env"]
        observation, step, episodes = state["observation"], state["step"], state["episodes"]
        log = RunLog(out, state["log_rows"])
        evals = Schedule(config.eval_every, state["next_eval"])
        saves = Schedule(config.checkpoint_every, state["next_checkpoint"])
    else:
        env = training_vector_env(config)
        agent, rng = RBFActorCritic(config.agent), np.random.default_rng(config.seed)
        step = episodes = 0
        if demos:
            agent.fit_demos(demos)
            step, episodes = sum(map(len, demos)), len(demos)
        agent.reset_traces(config.num_envs)
        observation, _ = env.reset(seed=config.seed)
        log = RunLog(out)
        evals, saves = Schedule(config.eval_every, step), Schedule(config.checkpoint_every, step)

    def save() -> None:
        state = {
            "agent": agent,
            "rng": rng,
            "env": env,
            "observation": observation,
            "step": step,
            "episodes": episodes,
            "log_rows": dict(log.rows),
            "next_eval": evals.next,
            "next_checkpoint": saves.next,
        }
        atomic_write_bytes(checkpoint, pickle.dumps(state))
        log.flush()

    def budget_left() -> bool:
        return step < config.steps and (
            config.max_episodes is None or episodes < config.max_episodes
        )

    with progress_bar(config, progress) as update:
        while budget_left():
            if evals.due(step):
                evaluate_into(log, agent, suite, config, step, episodes)
            if saves.due(step):
                save()
            phi = agent.phi(observation)
            action = agent.explore(phi, rng)
            flown = agent.oriented(action, observation)
            observation, reward, terminated, truncated, infos = env.step(flown)
            ended = terminated | truncated
            next_phi = agent.phi(observation)
            if ended.any():
                final = np.stack(infos["final_obs"][ended])
                next_phi[ended] = agent.phi(final)
            agent.learn(phi, action, reward, next_phi, terminated, ended)
            step += config.num_envs
            if ended.any():
                episodes += log.episodes(step, episodes, infos["final_info"], ended)
            update(step, log)
        evaluate_into(log, agent, suite, config, step, episodes)
        save()
    env.close()
    log.close()
    policy = out / "policy.npz"
    agent.save(policy)
    return policy


def read_checkpoint(path: Path) -> dict:
    """A checkpoint written by this code (pickle: resume only runs you made yourself)."""
    if not path.exists():
        raise ControlError(f"nothing to resume: {path} not found")
    try:
        return pickle.loads(path.read_bytes())
    except (pickle.UnpicklingError, EOFError, AttributeError, ImportError) as reason:
        raise ControlError(f"cannot resume from {path}: {reason}") from None


# ------------------------------------------------------------------ SB3 baselines
def train_sb3(config: TrainConfig, out: Path, resume: bool, progress: bool) -> Path:
    from skydodge.control.baselines import sb3_module

    sb3 = sb3_module()
    from stable_baselines3.common.callbacks import BaseCallback

    suite = resolve_suite(config.eval_suite)
    model_file, buffer_file = out / "checkpoint.zip", out / "replay_buffer.pkl"
    state = read_checkpoint(out / "checkpoint.pkl") if resume else None
    counts = {"episodes": state["episodes"] if state else 0}

    def on_step(infos: dict) -> None:
        if "final_info" in infos:
            step = model.num_timesteps + config.num_envs
            ended = infos["_final_info"]
            counts["episodes"] += log.episodes(step, counts["episodes"], infos["final_info"], ended)

    venv = sb3.SB3VecEnv(training_vector_env(config), on_step)
    board = out / "tensorboard" / "sb3"
    if state:
        model = sb3.ALGORITHMS[config.algo].load(
            model_file, env=venv, device="cpu", tensorboard_log=str(board)
        )
        if buffer_file.exists():
            model.load_replay_buffer(buffer_file)
    else:
        model = sb3.make_model(config.algo, venv, config.seed, board)
    step0 = model.num_timesteps
    log = RunLog(out, state["log_rows"] if state else None)
    evals = Schedule(config.eval_every, state["next_eval"] if state else 0)
    saves = Schedule(config.checkpoint_every, state["next_checkpoint"] if state else 0)

    def save() -> None:
        atomic_save(model.save, model_file)
        if hasattr(model, "replay_buffer"):
            atomic_save(model.save_replay_buffer, buffer_file)
        checkpoint = {
            "episodes": counts["episodes"],
            "log_rows": dict(log.rows),
            "next_eval": evals.next,
            "next_checkpoint": saves.next,
        }
        atomic_write_bytes(out / "checkpoint.pkl", pickle.dumps(checkpoint))
        log.flush()

    with progress_bar(config, progress) as update:

        class Hooks(BaseCallback):
            def _on_step(self) -> bool:
                step = model.num_timesteps
                if evals.due(step):
                    evaluate_into(
                        log, sb3.SB3Policy(model), suite, config, step, counts["episodes"]
                    )
                if saves.due(step):
                    save()
                update(step, log)
                return config.max_episodes is None or counts["episodes"] < config.max_episodes

        if evals.due(step0):
            evaluate_into(log, sb3.SB3Policy(model), suite, config, step0, counts["episodes"])
        model.learn(
            total_timesteps=max(config.steps - step0, 0),
            callback=Hooks(),
            reset_num_timesteps=False,
        )
        evaluate_into(
            log, sb3.SB3Policy(model), suite, config, model.num_timesteps, counts["episodes"]
        )
        save()
    policy = out / "policy.zip"
    atomic_save(model.save, policy)
    venv.close()
    log.close()
    return policy


def atomic_save(save: Callable[[Path], None], path: Path) -> None:
    """``save(path)`` for savers that write in place (SB3's): write aside, then rename."""
    temporary = path.with_name(f".{path.stem}.tmp{path.suffix}")
    save(temporary)
    os.replace(temporary, path)


def read_evals(out: Path) -> dict[str, np.ndarray]:
    """``evals.csv`` of a run as arrays by column."""
    with (out / "evals.csv").open() as file:
        rows = list(csv.DictReader(file))
    return {name: np.array([float(row[name]) for row in rows]) for name in EVAL_FIELDS}


def write_summary(out: Path, summary: dict) -> None:
    atomic_write_text(out, json.dumps(summary, indent=2))
