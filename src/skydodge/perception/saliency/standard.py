"""The standard salient-object metrics of a group of frames, computed by ``pysodmetrics``.

max-F, mean-F and adaptive F (β² = 0.3), MAE, S-measure and E-measure, on maps in [0, 1] as the
detector gives them (``normalize=False``: a detector that is sure of nothing is scored as
such). ``metrics.py`` says what each one is and which frames it is averaged over; this module
is apart from it only because importing pysodmetrics (and through it scikit-learn) takes
seconds, which only an evaluation should pay.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from py_sod_metrics import (
    MAE,
    Emeasure,
    FmeasureHandler,
    FmeasureV2,
    PrecisionHandler,
    RecallHandler,
    Smeasure,
)

BETA2 = 0.3


class _Smeasure(Smeasure):
    """pysodmetrics' S-measure, except that an empty quadrant (the object's centroid on the
    right or bottom edge of the image) adds nothing, as its zero weight says, instead of NaN."""

    def ssim(self, pred: np.ndarray, gt: np.ndarray) -> float:
        return super().ssim(pred, gt) if pred.size else 0.0


@dataclass
class StandardMetrics:
    """pysodmetrics' accumulators of one group of frames, and their results under the names
    ``metrics.py`` gives them."""

    fmeasure: FmeasureV2 = field(
        default_factory=lambda: FmeasureV2(
            {
                "f": FmeasureHandler(with_dynamic=True, with_adaptive=True, beta=BETA2),
                "p": PrecisionHandler(with_dynamic=True, with_adaptive=False),
                "r": RecallHandler(with_dynamic=True, with_adaptive=False),
            }
        )
    )
    mae: MAE = field(default_factory=MAE)
    sm: Smeasure = field(default_factory=_Smeasure)
    em: Emeasure = field(default_factory=Emeasure)
    frames: int = 0

    def step(self, saliency: np.ndarray, mask: np.ndarray) -> None:
        for metric in (self.fmeasure, self.mae, self.sm, self.em):
            metric.step(saliency, mask, normalize=False)
        self.frames += 1

    def results(self) -> dict[str, Any]:
        if not self.frames:
            return dict.fromkeys(("maxF", "meanF", "adpF", "MAE", "Sm", "Em"))
        fm = self.fmeasure.get_results()
        curve = fm["f"]["dynamic"]
        return {
            "maxF": float(curve.max()),
            "meanF": float(curve.mean()),
            "adpF": float(fm["f"]["adaptive"]),
            "MAE": float(self.mae.get_results()["mae"]),
            "Sm": float(self.sm.get_results()["sm"]),
            "Em": float(self.em.get_results()["em"]["curve"].mean()),
        }

    def curves(self) -> dict[str, list[float]]:
        """Precision, recall and F per threshold 0, 1/255 … 1 (pysodmetrics stores them from
        the highest threshold down)."""
        fm = self.fmeasure.get_results() if self.frames else {}
        return {
            name: [float(v) for v in fm[key]["dynamic"][::-1]] if fm else []
            for name, key in (("precision", "p"), ("recall", "r"), ("F", "f"))
        }
