"""``skydodge policy`` (train, compare) and ``skydodge demos`` (record). A policy is evaluated
over a suite by ``skydodge eval`` (``eval/cli.py``).

Heavy imports (the envs, SB3, matplotlib) happen inside the commands, so that ``skydodge --help``
stays fast.
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

policy_app = typer.Typer(
    no_args_is_help=True, help="Train, evaluate and compare avoidance policies."
)
demos_app = typer.Typer(no_args_is_help=True, help="Manual experiences: record demonstrations.")
console = Console()


class Algo(StrEnum):
    RBF_AC = "rbf-ac"
    SAC = "sac"
    PPO = "ppo"


class Pilot(StrEnum):
    SCRIPTED = "scripted"


@policy_app.command("train")
def train_command(
    out: Annotated[Path, typer.Option(help="Run folder (logs, checkpoints, policy).")],
    algo: Annotated[Algo, typer.Option(help="Learner.")] = Algo.RBF_AC,
    seed: Annotated[int, typer.Option(help="Seed of the agent and the training encounters.")] = 0,
    demos: Annotated[
        Path | None, typer.Option(help="Folder of demonstrations to learn from first (rbf-ac).")
    ] = None,
    steps: Annotated[int | None, typer.Option(min=1, help="Budget in environment steps.")] = None,
    episodes: Annotated[
        int | None, typer.Option(min=1, help="Budget in training episodes (demos included).")
    ] = None,
    resume: Annotated[bool, typer.Option(help="Continue the run in --out.")] = False,
    config: Annotated[
        Path | None, typer.Option(help="TOML file with a TrainConfig (hyperparameters, env).")
    ] = None,
) -> None:
    """Train a policy; every run logs CSVs, checkpoints atomically and resumes exactly."""
    from skydodge.config import load_toml, validate
    from skydodge.control.train import TrainConfig, train

    base = load_toml(TrainConfig, config) if config else TrainConfig()
    fields = base.model_dump() | {"algo": algo.value, "seed": seed}
    if demos is not None:
        fields["demos"] = str(demos)
    if steps is not None:
        fields["steps"] = steps
    if episodes is not None:
        fields["max_episodes"] = episodes
    run = validate(TrainConfig, fields, "command-line options")
    policy = train(run, out, resume=resume, progress=True)
    console.print(f"wrote {policy} (logs: {out / 'episodes.csv'}, {out / 'evals.csv'})")


@policy_app.command("compare")
def compare_command(
    out: Annotated[Path, typer.Option(help="Folder for every run and the summary.")],
    demos: Annotated[Path, typer.Option(help="Demonstrations for the RBF actor–critic.")],
    seeds: Annotated[list[int] | None, typer.Option(help="Seeds (repeat).")] = None,
    steps: Annotated[int, typer.Option(min=1, help="Budget of every run, env steps.")] = 50_000,
    algos: Annotated[
        list[str] | None, typer.Option(help="Runs (repeat): rbf-ac+demos, rbf-ac, sac, ppo.")
    ] = None,
    figure: Annotated[Path, typer.Option(help="Learning-curve figure.")] = Path(
        "docs/results/learning/learning_curves.png"
    ),
    jobs: Annotated[int, typer.Option(min=1, help="Runs in parallel (processes).")] = 2,
    config: Annotated[
        Path | None,
        typer.Option(
            help="TOML file with a TrainConfig every run starts from (its algo, seed, "
            "budget and demos are the comparison's)."
        ),
    ] = None,
) -> None:
    """Every algorithm for every seed on the same budget: learning curves and steps to 90%."""
    from skydodge.config import load_toml
    from skydodge.control.compare import LABELS, compare
    from skydodge.control.train import TrainConfig

    base = load_toml(TrainConfig, config) if config else None
    summary = compare(
        out,
        demos,
        seeds or [0, 1, 2],
        steps,
        algos or list(LABELS),
        figure,
        jobs,
        base=base,
        progress=True,
    )
    table = Table(title=f"policy compare ({summary['steps']} steps, seeds {summary['seeds']})")
    for column in ("run", "steps to 90% (per seed)", "median", "ratio to rbf-ac+demos", "final"):
        table.add_column(column)
    for label, row in summary["runs"].items():
        table.add_row(
            label,
            ", ".join("—" if s is None else str(s) for s in row["steps_to_90"]),
            "—" if row["median_steps_to_90"] is None else str(row["median_steps_to_90"]),
            "—" if row["ratio"] is None else f"{row['ratio']:.2f}",
            f"{row['final_success_mean']:.2f}",
        )
    console.print(table)
    console.print(f"wrote {figure} and {out / 'summary.json'}")


@demos_app.command("record")
def record_command(
    out: Annotated[Path, typer.Option(help="Folder for the demo files (one .npz per episode).")],
    pilot: Annotated[Pilot, typer.Option(help="Who flies.")] = Pilot.SCRIPTED,
    count: Annotated[int, typer.Option(min=1, help="Number of episodes.")] = 50,
    seed: Annotated[int, typer.Option(help="Seed of the encounters and the pilot.")] = 11,
) -> None:
    """Record demonstrations: the scripted careful pilot flies colliding encounters."""
    from skydodge.control.demos import PilotInfo
    from skydodge.control.pilots import ScriptedPilot
    from skydodge.control.record import record_demos
    from skydodge.control.train import training_env
    from skydodge.sim.encounters import generate_suite

    config = training_env()
    specs = generate_suite(f"demo{seed}", count, seed, config.generator).encounters
    scripted = ScriptedPilot(frame_rate_hz=config.frame_rate_hz, seed=seed)
    info = PilotInfo(
        kind="scripted", name="careful-human", settings=scripted.config.model_dump(mode="json")
    )
    demos = record_demos(scripted, info, specs, out, config, progress=True)
    goals = sum(demo.meta.outcome.goal for demo in demos)
    steps = sum(map(len, demos))
    console.print(f"wrote {count} demos ({steps} steps, {goals} reached the goal) to {out}")
