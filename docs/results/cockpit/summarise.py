"""Held-out success of RBF actor–critics trained on 20 browser-flown vs 20 scripted demos.

Usage: uv run --locked python docs/results/cockpit/summarise.py RUNS_DIR OUT.json
(RUNS_DIR holds eval_{browser,scripted}_s{0,1,2}.jsonl, written by the commands in README.md.)
Per run: the success rate on the 200 held-out encounters and its Wilson 95% interval; per pair
of runs with the same seed: the difference (browser − scripted) and its 95% interval from a
paired bootstrap over the encounters (both flew the same ones).
"""

import json
import sys
from pathlib import Path

import numpy as np

from skydodge.config import atomic_write_text

Z = 1.959964


def successes(path: Path) -> np.ndarray:
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    results = sorted((row["result"] for row in rows if "result" in row), key=lambda r: r["index"])
    return np.array([r["outcome"] == "goal" and not r["nmac"] for r in results])


def wilson(hits: np.ndarray) -> list[float]:
    n, p = len(hits), hits.mean()
    centre = (p + Z**2 / (2 * n)) / (1 + Z**2 / n)
    half = Z * np.sqrt(p * (1 - p) / n + Z**2 / (4 * n**2)) / (1 + Z**2 / n)
    return [float(centre - half), float(centre + half)]


def main() -> None:
    runs, out = Path(sys.argv[1]), Path(sys.argv[2])
    rng = np.random.default_rng(0)
    summary: dict = {"suite": "heldout", "runs": {}, "paired": {}}
    for seed in (0, 1, 2):
        hits = {}
        for source in ("browser", "scripted"):
            hits[source] = successes(runs / f"eval_{source}_s{seed}.jsonl")
            summary["runs"][f"{source}_s{seed}"] = {
                "success_rate": float(hits[source].mean()),
                "wilson95": wilson(hits[source]),
            }
        difference = hits["browser"].astype(float) - hits["scripted"]
        draws = rng.integers(len(difference), size=(10_000, len(difference)))
        means = difference[draws].mean(axis=1)
        summary["paired"][f"s{seed}"] = {
            "difference": float(difference.mean()),
            "bootstrap95": [float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))],
        }
    atomic_write_text(out, json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
