"""Score detectors on a dataset: what ``skydodge detector eval`` writes, callable from Python.

Each detector's maps are scored frame by frame by :class:`~.metrics.SaliencyEvaluator` (the SOD
metrics and the detection metrics, overall, by size band and by the horizon where the dataset's
metadata tells it); with several detectors, each after the first is also compared with the
first target by target (``paired_with_first``, :func:`~.metrics.paired_detections`), the
comparison that tells two close models apart. ::

    from skydodge.perception.saliency.evaluate import evaluate_detectors

    cnn, tophat = evaluate_detectors("data/sal-test", ["cnn", "tophat"])
    cnn["maxF"], cnn["by_size"]["10-100"]["Pd"], tophat["paired_with_first"]["all"]["p_value"]
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rich.progress import track

from skydodge.perception import PerceptionError
from skydodge.perception.saliency import LEARNED, SaliencyMethod, make_method
from skydodge.perception.saliency.data import SaliencyDataset


def make_detectors(
    methods: Sequence[str | SaliencyMethod], weights: Sequence[Path | str] = ()
) -> list[SaliencyMethod]:
    """The detector of each method: a name of ``make_method`` (the learned ones taking
    ``weights`` in their order, the shipped weights after the last), or a detector as it is."""
    learned = [name for name in methods if isinstance(name, str) and name in LEARNED]
    if len(weights) > len(learned):
        raise PerceptionError(
            f"{len(weights)} --weights for {len(learned)} learned methods ({', '.join(learned)})"
        )
    queue = [Path(w) for w in weights]
    detectors = []
    for method in methods:
        if isinstance(method, SaliencyMethod):
            detectors.append(method)
        else:
            chosen = queue.pop(0) if method in LEARNED and queue else None
            detectors.append(make_method(method, chosen))
    return detectors


def evaluate_detectors(
    data: Path | str | SaliencyDataset,
    methods: Sequence[str | SaliencyMethod],
    weights: Sequence[Path | str] = (),
    limit: int | None = None,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """Every method's results on the first ``limit`` frames of ``data`` (a dataset folder in
    any SOD layout, or a dataset), one JSON-ready dict each, in the order of ``methods``
    (names or detectors, as :func:`make_detectors` takes them): every metric overall, then
    ``by_size``, ``by_horizon`` where known and the curves; each after the first also holds
    ``paired_with_first``. ``detector eval --json`` writes this list, or its one dict."""
    from skydodge.perception.saliency.metrics import SaliencyEvaluator, paired_detections

    dataset = data if isinstance(data, SaliencyDataset) else SaliencyDataset(data)
    detectors = make_detectors(methods, weights)
    frames = range(min(limit or len(dataset), len(dataset)))
    evaluators = [SaliencyEvaluator(d.size_calibration) for d in detectors]
    description = f"evaluating on {dataset.root}"
    for index in track(frames, description=description, disable=not progress, transient=True):
        sample = dataset[index]
        above = (sample.meta or {}).get("above_horizon")
        for detector, evaluator in zip(detectors, evaluators, strict=True):
            evaluator.step(detector.predict(sample.image), sample.mask, above)
    results = [e.results(d.name) for d, e in zip(detectors, evaluators, strict=True)]
    for evaluator, result in zip(evaluators[1:], results[1:], strict=True):
        result["paired_with_first"] = paired_detections(evaluators[0].scores, evaluator.scores)
    return results


def evaluate_detector(
    data: Path | str | SaliencyDataset,
    method: str | SaliencyMethod,
    weights: Path | str | None = None,
    limit: int | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """One method's results (:func:`evaluate_detectors`): what ``detector eval --json`` writes
    for one ``--method``."""
    return evaluate_detectors(data, [method], [weights] if weights else [], limit, progress)[0]
