"""``skydodge report`` on a hand-made results folder: tables, claims, figures, HTML, errors."""

import json
import re

import imageio.v2 as imageio
import pytest
from typer.testing import CliRunner

from skydodge.cli import app
from skydodge.eval import EvalError
from skydodge.eval.metrics import EncounterResult, summarise
from skydodge.eval.report import write_report

PNG = b"\x89PNG\r\n\x1a\n"


def detector_result(method: str, max_f: float) -> dict:
    """A `detector eval` result shaped like the real ones (256-point curves, four size bands)."""
    band = {"frames": 10, "obstacle_frames": 10, "maxF": max_f, "Pd": 0.5, "FA_per_image": 1.0}
    return {
        "method": method,
        "frames": 40,
        "obstacle_frames": 30,
        "maxF": max_f,
        "meanF": max_f / 2,
        "adpF": 0.1,
        "MAE": 0.01,
        "Sm": 0.5,
        "Em": 0.4,
        "Pd": 0.75,
        "FA_per_image": 1.5,
        "centroid_err_px": 3.0,
        "O_rel_err": 0.5,
        "by_size": {
            "none": {"frames": 10, "obstacle_frames": 0, "Pd": None, "FA_per_image": 2.0},
            "<10": band,
            "10-100": band,
            ">100": band,
        },
        "curves": {
            "precision": [i / 255 for i in range(256)],
            "recall": [1 - i / 255 for i in range(256)],
            "F": [max_f * (1 - abs(i - 128) / 128) for i in range(256)],
        },
    }


def record(index: int, agent: str, colliding: bool) -> EncounterResult:
    """An encounter: the geometric agent misses every colliding one by 200 m except index 0;
    the unequipped one has an NMAC in every colliding encounter."""
    nmac = colliding and (agent == "none" or index == 0)
    miss = 50.0 if nmac else 200.0 if colliding else 400.0
    return EncounterResult(
        index=index,
        name=f"mc-{index:05d}",
        intruder=("bird", "fixed_wing")[index % 2],
        geometry=("head_on", "crossing_left")[index // 2 % 2],
        outcome="nmac" if nmac else "goal",
        nmac=nmac,
        lowc=nmac,
        collision=False,
        min_horizontal_m=miss,
        min_vertical_m=5.0,
        min_separation_m=miss,
        first_detection_s=0.0,
        first_detection_range_m=800.0,
        manoeuvre_onset_s=None,
        path_deviation_m=0.0 if agent == "none" else 100.0,
        duration_s=30.0,
        tracked_before_alert_s=5.0,
        reaches_alert=colliding,
        false_tracks=0,
        nmac_unequipped=colliding,
        lowc_unequipped=colliding,
        min_separation_unequipped_m=50.0 if colliding else 400.0,
    )


def write_safety(folder, agent: str) -> dict:
    """A `skydodge eval` summary and its JSONL (header line, then one result line each)."""
    records = [record(i, agent, colliding=i < 10) for i in range(20)]
    header = {"skydodge_eval": 1, "suite": "mc", "agent": agent, "fingerprint": "x"}
    lines = [header] + [{"result": r.model_dump(mode="json"), "timing_ms": {}} for r in records]
    jsonl = folder / f"mc20_{agent}.jsonl"
    jsonl.write_text("".join(json.dumps(line) + "\n" for line in lines))
    summary = {"suite": "mc:20", "agent": agent, "results": str(jsonl)} | summarise(records)
    (folder / f"mc20_{agent}.json").write_text(json.dumps(summary))
    return summary


def learning_summary(ppo_median: float) -> dict:
    def run(median: float | None, demos: float = 10_000.0) -> dict:
        return {
            "steps_to_90": [median] * 3,
            "median_steps_to_90": median,
            "final_success": [0.95] * 3,
            "best_success": [0.97] * 3,
            "final_success_mean": 0.95,
            "ratio": None if median is None else median / demos,
        }

    return {
        "steps": 50000,
        "seeds": [0, 1, 2],
        "target": 0.9,
        "runs": {
            "rbf-ac+demos": run(10_000.0),
            "rbf-ac": run(20_000.0),
            "sac": run(None),
            "ppo": run(ppo_median),
        },
        "references": {"unequipped": 0.0, "geometric": 0.99, "pilot": 0.94},
    }


@pytest.fixture
def results(tmp_path):
    """A results folder with every part."""
    root = tmp_path / "results"
    for part in (
        "detector",
        "motion",
        "sensor",
        "tracking",
        "learning",
        "safety",
        "sight",
        "bench",
    ):
        (root / part).mkdir(parents=True)
    detectors = [detector_result("cnn", 0.6), detector_result("tophat", 0.3)]
    (root / "detector" / "all.json").write_text(json.dumps(detectors))
    rate = {"n": 40, "rate": 0.625, "ci95": [0.47, 0.76]}
    point = {"threshold": 0.9, "false_alarms_per_frame": 0.01, "pd": rate}
    point |= {"by_size": {"1-4 px": rate}, "by_background": {"sky": rate}}
    motion = {
        "request": {"seed": 303, "windows": 40, "cameras": ["daa"]},
        "motion": {"at_0.5": point},
    }
    (root / "motion" / "test.json").write_text(json.dumps(motion))
    side = {"encounters": 30, "risk_ratio": 0.1, "risk_ratio_ci95": [0.0, 0.23], "edr": 0.58}
    side |= {"edr_ci95": [0.32, 0.81], "edr_encounters": 12, "induced_nmac_rate": 0.03}
    side |= {"false_tracks_per_hour": 40.0, "first_detection_range_median_m": 1409.2}
    model = side | {"encounters": 600, "risk_ratio": 0.2, "risk_ratio_ci95": [0.16, 0.23]}
    model |= {"edr": 0.7, "induced_nmac_rate": 0.12, "false_tracks_per_hour": 61.0}
    model |= {"first_detection_range_median_m": 1377.6}
    verdict = {"pixels": side, "sensor_model": model, "risk_ratio_intervals_overlap": True}
    check = {"replicates": 20, "by_group": {"all": verdict, "fixed_wing": verdict}}
    (root / "sensor" / "check_heldout.json").write_text(json.dumps(check))
    tracking = {"method": "cnn", "suite": "tracking", "track_held": 0.875, "pred_rmse_px": 1.234}
    tracking |= {"pred_err_median_px": 0.5, "pred_rmse_hold_px": 2.5, "pred_rmse_drop30_px": 1.75}
    tracking |= {"ttc_rel_err_median": 0.2, "false_tracks_per_min": 0.5}
    tracking |= {"by_kind": {"bird": {"track_held": 0.5, "pred_rmse_px": 9.0}}}
    (root / "tracking" / "cnn.json").write_text(json.dumps(tracking))
    (root / "learning" / "summary.json").write_text(json.dumps(learning_summary(40_000.0)))
    (root / "learning" / "learning_curves.png").write_bytes(PNG + b"stand-in")
    write_safety(root / "safety", "geometric")
    write_safety(root / "safety", "none")
    seen = {"range_median_m": 321.4, "before_nmac": 0.99, "lead_median_s": 3.456}
    camera = {"width": 320, "height": 240}
    sight = {
        "suite": "mc",
        "camera": camera,
        "by_class": {"fixed_wing": {"colliding": 10, "px_4": seen}},
    }
    (root / "sight" / "mc.json").write_text(json.dumps(sight))
    bench = {"pipeline_hz": 123.456, "stage_ms": {"render": 4.5}, "agent": "oracle"}
    (root / "bench" / "pipeline.json").write_text(json.dumps(bench))
    return root


def test_the_report_holds_every_table_with_its_numbers(results, tmp_path):
    out = tmp_path / "out"
    write_report(results, out)
    text = (out / "report.md").read_text()
    assert "| cnn | 0.600 | 0.300 |" in text and "| tophat | 0.300 | 0.150 |" in text
    assert "| cnn | tracking | 87.5% | 1.23 | 0.50 | 2.50 | 1.75 | 20.0% | 0.50 |" in text
    assert "| cnn, bird | tracking | 50.0% | 9.00 |" in text  # each intruder kind's figures
    motion_row = "| seed 303, 40 (daa) | motion | at 0.5 | 0.90 | 0.01 | 0.625 (40) | 0.625 (40) |"
    assert motion_row in text
    sensor_row = (
        "| `heldout` | fixed_wing | 30 / 600 | 0.100 [0.00, 0.23] | 0.200 [0.16, 0.23] | yes "
        "| 0.58 [0.32, 0.81] (12) | 0.70 | 3.0% / 12.0% | 40.00 / 61.00 | 1409 / 1378 |"
    )
    assert sensor_row in text  # one class: no separate row for all of them
    assert "| rbf-ac | 20,000, 20,000, 20,000 | 20,000 | 2.00 | 95% | 97% |" in text
    assert "Non-learning references on the evaluation suite: unequipped 0.0%" in text
    assert "### Suite `mc:20`" in text
    # geometric: 1 NMAC of 10 colliding; none: 10 of 10. Misses over the colliding: 50 and 200.
    assert "| geometric | 20 (10) | 10.0% | 0.100 | 0.0% | 95.0% | 118 | 200 | 100 |" in text
    assert "| none | 20 (10) | 100.0% | 1.000 | 0.0% | 50.0% | 50 | 50 | 0 |" in text
    assert "| mc, 320×240 px | fixed_wing | 10 | 321 m · 99.0% · 3.46 s |" in text
    assert "| pipeline_hz | 123.5 |" in text and "| stage_ms.render | 4.5 |" in text
    # Provenance: every section names its files, relative to the results folder.
    assert "**Detector**: `detector/all.json`" in text
    assert "`safety/mc20_geometric.json`, `safety/mc20_none.json`" in text
    assert "Not measured" not in text


def test_a_parts_notes_head_its_section(results, tmp_path):
    (results / "detector" / "NOTES.md").write_text("The reference trained half as long.\n")
    write_report(results, tmp_path / "out")
    text = (tmp_path / "out" / "report.md").read_text()
    section = text.split("## Detector", 1)[1]
    assert section.lstrip().startswith("The reference trained half as long.")
    assert "**Detector**: `detector/NOTES.md`, `detector/all.json`" in text


def test_the_claims_read_yes_from_the_numbers(results, tmp_path):
    write_report(results, tmp_path / "out")
    text = (tmp_path / "out" / "report.md").read_text()
    assert "the detector beats the baselines: yes.** The CNN's max-F, 0.600" in text
    assert "learns avoidance from manual experiences: yes.**" in text
    assert "median 10,000 steps" in text and "ppo (40,000, ratio 4.00)" in text


def test_the_claims_read_no_when_a_rival_is_better(results, tmp_path):
    detectors = [detector_result("cnn", 0.25), detector_result("u2netp", 0.3)]
    (results / "detector" / "all.json").write_text(json.dumps(detectors))
    (results / "learning" / "summary.json").write_text(json.dumps(learning_summary(8_000.0)))
    write_report(results, tmp_path / "out")
    text = (tmp_path / "out" / "report.md").read_text()
    assert "the detector beats the baselines: no.** The CNN's max-F, 0.250, is not higher " in text
    assert "u2netp 0.300" in text
    assert "from manual experiences: no.**" in text and "not fewer than ppo (8,000" in text


def test_figures_are_png_files_and_the_html_page_embeds_them(results, tmp_path):
    out = tmp_path / "out"
    write_report(results, out)
    for name in ("detector_curves.png", "safety_mc_20_miss.png", "safety_mc_20_nmac_by_type.png"):
        image = imageio.imread(out / name)
        assert image.ndim == 3 and image.shape[0] > 100, name
    assert (out / "learning_curves.png").read_bytes() == PNG + b"stand-in"  # copied as is
    page = (out / "report.html").read_text()
    assert page.startswith("<!DOCTYPE html>") and "<style>" in page
    assert page.count("<table") == 9  # detector, motion, sensor, tracking, learning, safety,
    # by class, sight, bench
    assert 'src="detector_curves.png"' in page and 'src="learning_curves.png"' in page


def test_records_fall_back_to_the_path_the_summary_names(results, tmp_path):
    safety = results / "safety"
    moved = tmp_path / "elsewhere.jsonl"
    (safety / "mc20_none.jsonl").rename(moved)
    summary = json.loads((safety / "mc20_none.json").read_text()) | {"results": str(moved)}
    (safety / "mc20_none.json").write_text(json.dumps(summary))
    write_report(results, tmp_path / "out")
    assert f"`{moved}`" in (tmp_path / "out" / "report.md").read_text()


def test_a_missing_part_says_which_command_measures_it(tmp_path):
    results = tmp_path / "empty"
    results.mkdir()
    write_report(results, tmp_path / "out")
    text = (tmp_path / "out" / "report.md").read_text()
    assert text.count("Not measured yet") == 8
    assert "skydodge sensor check --suite SUITE --pixels RECORDS.jsonl" in text
    assert "skydodge detector motion score --weights models/detector_motion.onnx" in text
    assert f"skydodge track eval --method cnn --json {results / 'tracking' / 'cnn.json'}" in text
    assert f"skydodge eval --suite mc:1000 --agent vision --json {results / 'safety'}" in text
    assert "skydodge detector eval --data DATA" in text and "skydodge policy compare" in text
    assert "skydodge bench detector --json" in text
    assert f"skydodge sim sight --suite mc:1000 --json {results}/sight/mc1000.json" in text
    assert not list((tmp_path / "out").glob("*.png"))


@pytest.mark.parametrize(
    ("relative", "content"),
    [
        ("detector/all.json", "{not json"),
        ("tracking/cnn.json", "[1, 2"),
        ("learning/summary.json", '{"runs": {}}'),  # valid JSON, not a summary
        ("safety/mc20_none.json", '{"agent": "none"}'),
        ("safety/mc20_none.jsonl", '{"result": {"index": 0}}\n'),
    ],
)
def test_an_unreadable_file_is_an_error_that_names_it(results, tmp_path, relative, content):
    (results / relative).write_text(content)
    with pytest.raises(EvalError, match=re.escape(str(results / relative))):
        write_report(results, tmp_path / "out")


def test_the_command_writes_the_report(results, tmp_path):
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["report", "--results", str(results), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "report.md" in result.output
    assert (out / "report.md").is_file() and (out / "report.html").is_file()


def test_the_committed_report_is_the_one_its_results_make(tmp_path, monkeypatch):
    """docs/report/report.md is what `skydodge report` makes of docs/results (run, as its
    README says, from the checkout's root): a result or a note changed without the report
    rebuilt fails here."""
    from pathlib import Path

    monkeypatch.chdir(Path(__file__).parents[1])
    write_report(Path("docs/results"), tmp_path)
    committed = Path("docs/report/report.md").read_text(encoding="utf-8")
    assert (tmp_path / "report.md").read_text(encoding="utf-8") == committed


def test_refreshed_figures_are_recomputed_from_the_records_and_nothing_else_changes(tmp_path):
    """A summary written before the risk ratio's interval had an upper end with no equipped
    NMAC: refreshed from its records, that interval gains its end and every other key stays."""
    import json
    import shutil
    from pathlib import Path

    from skydodge.eval.report import refresh_figures

    name = "heldout6502_fixed_wing_first12_daa-half_vision-motion-nohints"
    (tmp_path / "safety").mkdir()
    for suffix in (".json", ".jsonl"):
        shutil.copy(
            Path(__file__).parents[1] / "docs/results/safety" / f"{name}{suffix}",
            tmp_path / "safety",
        )
    before = json.loads((tmp_path / "safety" / f"{name}.json").read_text())
    before["risk_ratio_ci95"] = [0.0, 0.0]  # as the bootstrap alone gave it
    (tmp_path / "safety" / f"{name}.json").write_text(json.dumps(before))
    assert refresh_figures(tmp_path) == [tmp_path / "safety" / f"{name}.json"]
    after = json.loads((tmp_path / "safety" / f"{name}.json").read_text())
    assert after["risk_ratio_ci95"][1] > 0.2
    assert {k: v for k, v in after.items() if k != "risk_ratio_ci95" and k != "by_class"} == {
        k: v for k, v in before.items() if k != "risk_ratio_ci95" and k != "by_class"
    }
    assert refresh_figures(tmp_path) == []  # a second refresh finds nothing to change


def test_a_run_with_its_convergence_gets_the_plot_of_it(results, tmp_path):
    path = results / "safety" / "mc20_geometric.json"
    summary = json.loads(path.read_text())
    point = {"risk_ratio": 0.2, "risk_ratio_ci95": [0.1, 0.3]}
    summary["convergence"] = [{"encounters": n, "all": point, "bird": point} for n in (10, 20)]
    path.write_text(json.dumps(summary))
    write_report(results, tmp_path / "out")
    text = (tmp_path / "out" / "report.md").read_text()
    assert (
        "![the risk ratio's convergence, geometric on mc:20](convergence_mc20_geometric.png)"
        in text
    )
    assert imageio.imread(tmp_path / "out" / "convergence_mc20_geometric.png").ndim == 3


def test_two_vision_agents_on_one_suite_are_told_apart_by_detector_and_policy():
    from skydodge.eval.report import agent_label

    shipped = {"agent": "vision", "policy": "models/rbf_ac_policy.npz"}
    assert (
        agent_label(shipped | {"detector": "models/detector_cnn.onnx"}) == "vision (detector_cnn)"
    )
    geometric = {
        "agent": "vision",
        "policy": "geometric",
        "detector": "models/detector_motion.onnx",
    }
    assert agent_label(geometric) == "vision (detector_motion, policy geometric)"
    modelled = shipped | {"sensor_model": "models/sensor_model_daa-half.npz"}
    assert agent_label(modelled) == "vision (sensor_model_daa-half)"
    assert (
        agent_label({"agent": "oracle", "policy": "runs/x/policy.npz"}) == "oracle (policy policy)"
    )
    assert agent_label({"agent": "oracle", "policy": "models/rbf_ac_policy.npz"}) == "oracle"
    assert agent_label({"agent": "sb3", "policy": "runs/ppo/policy.zip"}) == "sb3"
