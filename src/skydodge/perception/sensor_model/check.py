"""Does the sensor model fly like the chain it stands for? The same encounters flown through
the model and pixel by pixel, their figures side by side, class by class.

The pixel-level side is either an evaluation's records (``skydodge eval --agent vision``'s
``.jsonl``) or a chain recording (``record.py``) *replayed*: the vision agent flown again with
its observer answering each frame with the estimate recorded for it. The world and the policy
are deterministic, so the replay flies exactly the recorded flight (checked frame by frame:
the true observation must be the recorded one, up to the rounding of another build of the
same arithmetic), and yields the evaluation's records of the
recorded encounters without rendering a pixel again.

The model side flies each encounter ``replicates`` times, each time with other draws (the
suite's seed changed: the encounters stay, the seeds from it do not), so that its figures
are the model's expectation on those encounters rather than one draw of it. The comparison
(:func:`compare`) puts, per class and overall, the risk ratio with its interval, the EDR with
its (Wilson) interval, the false tracks per hour and the median range at first detection of
each side, and says whether the risk ratio intervals overlap, whether the EDRs differ by at
most :data:`EDR_TOLERANCE` (the issue's bar), and whether the model's EDR lies inside the
pixel side's interval: on a few tens of encounters that interval is far wider than 0.03, so
the tolerance alone would judge the sample's luck as much as the model.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from skydodge.control.baselines import load_policy
from skydodge.eval.metrics import EncounterResult, safety, wilson
from skydodge.eval.runner import (
    RunConfig,
    encounter_results,
    encounter_seeds,
    fly_unequipped,
    run_suite,
)
from skydodge.perception import PerceptionError
from skydodge.perception.sensor_model.record import read_recordings
from skydodge.pipeline import AgentSpec, VisionAgent
from skydodge.rollout import fly
from skydodge.sim.encounters import EncounterSuite
from skydodge.sim.world import Truth

EDR_TOLERANCE = 0.03
REPLAY_TOLERANCE = 1e-4  # a replay may differ from its recording by rounding, never more
FIGURES = (
    "encounters",
    "colliding",
    "risk_ratio",
    "risk_ratio_ci95",
    "induced_nmac_rate",
    "edr",
    "edr_encounters",
    "false_tracks_per_hour",
)


class RecordedObserver:
    """The chain's recorded estimates, frame by frame, as an observer (module docstring)."""

    reads_frames = False

    def __init__(self, recorded: list[dict[str, np.ndarray]]) -> None:
        self.recorded = recorded

    def reset(self, seeds) -> None:
        self.frame = 0
        self._ids = np.full(len(self.recorded), -1)

    def observe_truth(self, state: np.ndarray, truth: Truth, active: np.ndarray) -> np.ndarray:
        estimate = np.zeros_like(state)
        for row in np.flatnonzero(active):
            frames = self.recorded[row]
            if self.frame >= len(frames["estimate"]) or not np.allclose(
                frames["observation"][self.frame], state[row], rtol=0.0, atol=REPLAY_TOLERANCE
            ):
                raise PerceptionError(
                    f"the replay of recorded encounter {frames['index']} left its recording at "
                    f"frame {self.frame}: it was recorded with other code or settings"
                )
            estimate[row] = frames["estimate"][self.frame]
            self._ids[row] = frames["track_id"][self.frame]
        self.frame += 1
        return estimate

    def timings(self) -> dict[str, float]:
        return {}

    def track_ids(self) -> np.ndarray:
        return self._ids.copy()


def replayed_results(folder: Path, suite: EncounterSuite) -> list[EncounterResult]:
    """The evaluation's records of the encounters recorded in ``folder`` (from ``suite``, the
    suite they were recorded from), by replaying their estimates (module docstring)."""
    request, recorded = read_recordings(folder)
    if request["suite"] != suite.name or request["suite_seed"] != suite.seed:
        raise PerceptionError(
            f"{folder} was recorded from suite {request['suite']!r} (seed "
            f"{request['suite_seed']}), not {suite.name!r} (seed {suite.seed})"
        )
    run = RunConfig.model_validate(request["run"])
    indices = [frames["index"] for frames in recorded]
    specs = [suite.encounters[index] for index in indices]
    seeds = [encounter_seeds(suite.seed, index) for index in indices]
    policy = load_policy(str(run.agent.policy_path), run.env.frame_rate_hz)
    agent = VisionAgent(RecordedObserver(recorded), policy, run.env.frame_rate_hz)
    flight = fly(agent, specs, seeds, run.flown_env)
    return encounter_results(indices, specs, flight, fly_unequipped(specs, seeds, run))


def replicate(suite: EncounterSuite, number: int) -> EncounterSuite:
    """The same encounters, with the seeds of their draws changed (module docstring)."""
    seed = int(np.random.SeedSequence([suite.seed, 0x5E45, number]).generate_state(1)[0])
    return suite.model_copy(update={"seed": seed % 2**31})


def model_results(
    suite: EncounterSuite, run: RunConfig, replicates: int, workers: int = 1
) -> list[EncounterResult]:
    """Every encounter of ``suite`` flown ``replicates`` times on the sensor model of ``run``."""
    results = []
    for number in range(replicates):
        copy = replicate(suite, number)
        results += run_suite(copy, run, workers=workers).results
    return results


def _figures(results: list[EncounterResult]) -> dict:
    """Overall and per class: the safety figures, the NMACs and the median first-track range."""
    groups = {"all": results} | {
        kind: [r for r in results if r.intruder == kind]
        for kind in sorted({r.intruder for r in results})
    }
    figures = {}
    for name, group in groups.items():
        ranges = [r.first_detection_range_m for r in group if r.first_detection_range_m is not None]
        figures[name] = {key: value for key, value in safety(group).items() if key in FIGURES}
        edr, counted = figures[name]["edr"], figures[name]["edr_encounters"]
        figures[name] |= {
            "edr_ci95": None if edr is None else wilson(round(edr * counted), counted),
            "nmacs": sum(r.nmac for r in group),
            "first_detection_range_median_m": float(np.median(ranges)) if ranges else None,
        }
    return figures


def compare(pixels: list[EncounterResult], model: list[EncounterResult]) -> dict:
    """Per class and overall: each side's figures and whether they agree (module docstring)."""
    measured, predicted = _figures(pixels), _figures(model)
    verdicts = {}
    for group in measured:
        a, b = measured[group], predicted.get(group, {})
        overlap = None
        if a.get("risk_ratio_ci95") and b.get("risk_ratio_ci95"):
            (lo_a, hi_a), (lo_b, hi_b) = a["risk_ratio_ci95"], b["risk_ratio_ci95"]
            overlap = bool(lo_a <= hi_b and lo_b <= hi_a)
        edr_gap = inside = None
        if a.get("edr") is not None and b.get("edr") is not None:
            edr_gap = abs(a["edr"] - b["edr"])
            inside = bool(a["edr_ci95"][0] <= b["edr"] <= a["edr_ci95"][1])
        verdicts[group] = {
            "pixels": a,
            "sensor_model": b,
            "risk_ratio_intervals_overlap": overlap,
            "edr_difference": edr_gap,
            "edr_within_tolerance": None if edr_gap is None else bool(edr_gap <= EDR_TOLERANCE),
            "edr_inside_pixels_interval": inside,
        }
    return verdicts


def check_run(model: str | None, env, policy: str | None = None) -> RunConfig:
    """The vision agent flying ``policy`` (None: the shipped one) on the sensor model ``model``
    (None: the camera's shipped one)."""
    spec = AgentSpec(name="vision", policy=policy, observer="sensor-model", sensor_model=model)
    return RunConfig(agent=spec, env=env, chunk=1000)
