"""``skydodge report``: one Markdown and HTML report from the results the other commands wrote.

The experiments take hours and run on different machines; the report is cheap, so it runs
nothing: it reads the JSON files under a results folder, rebuilds tables and figures from them
(with the same helpers the commands use, so a number here is the number the command printed),
and says from the numbers whether the method's two claims hold. The header lists the file
behind every section, so each number can be traced back.

Layout of the results folder (every part optional; a missing one is a "not measured yet"
paragraph that gives the command producing it; a ``NOTES.md`` in a part's folder heads its
section)::

    detector/*.json        skydodge detector eval --json     (one method or a list of them)
    tracking/*.json        skydodge track eval --json        (the stem names the configuration)
    learning/summary.json  skydodge policy compare           (and its figures, learning/*.png)
    safety/*.json          skydodge eval --json              (the records beside it, X.jsonl)
    sight/*.json           skydodge sim sight --json         (one suite per file)
    bench/*.json           skydodge bench detector|pipeline --json
"""

from __future__ import annotations

import json
import re
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any

from skydodge.eval import EvalError
from skydodge.eval.metrics import EncounterResult, load_records, summarise
from skydodge.files import atomic_write_bytes, atomic_write_text
from skydodge.shipped import POLICY as SHIPPED_POLICY
from skydodge.viz.tables import detector_table, markdown_table, plot_curves

NONE = "—"
CSS = """
body { font-family: system-ui, sans-serif; max-width: 75rem; margin: 2rem auto; padding: 0 1rem;
       line-height: 1.5; color: #222; }
table { border-collapse: collapse; margin: 1rem 0; display: block; overflow-x: auto; }
th, td { border: 1px solid #ccc; padding: 0.2rem 0.5rem; text-align: right; white-space: nowrap; }
th:first-child, td:first-child { text-align: left; }
th { background: #f2f2f2; }
code { background: #f2f2f2; padding: 0 0.2rem; }
img { max-width: 100%; }
"""


@dataclass
class Section:
    """One part of the report: its Markdown body and the files it came from (for the header)."""

    title: str
    body: str
    sources: list[Path] = field(default_factory=list)


def write_report(results: Path, out: Path) -> list[Path]:
    """Write ``OUT/report.md``, ``OUT/report.html`` and the figures; return the two reports."""
    if not results.is_dir():
        raise EvalError(f"results folder not found: {results}")
    builders = {
        "detector": detector_section,
        "motion": motion_section,
        "sensor": sensor_section,
        "tracking": tracking_section,
        "learning": learning_section,
        "safety": safety_section,
        "sight": sight_section,
        "bench": bench_section,
    }
    sections = [with_notes(build(results, out), results / name) for name, build in builders.items()]
    text = render_markdown(sections, results)
    atomic_write_text(out / "report.md", text)
    atomic_write_text(out / "report.html", render_html(text))
    return [out / "report.md", out / "report.html"]


def with_notes(section: Section, folder: Path) -> Section:
    """A results folder's ``NOTES.md`` heads its section: what whoever made the results wants a
    reader to know that the numbers cannot say (a schedule that differs, a subset of a suite)."""
    notes = folder / "NOTES.md"
    if notes.is_file():
        try:
            text = notes.read_text(encoding="utf-8").strip()
        except (OSError, UnicodeDecodeError) as error:
            raise EvalError(f"cannot read notes file {notes}: {error}") from None
        section.body = f"{text}\n\n{section.body}"
        section.sources.insert(0, notes)
    return section


def render_markdown(sections: list[Section], results: Path) -> str:
    def shown(path: Path) -> str:
        return f"`{path.relative_to(results) if path.is_relative_to(results) else path}`"

    header = [
        "# skydodge report",
        "",
        f"Built by `skydodge report` from the results in `{results}`; nothing was re-run. "
        "Where each section comes from:",
        "",
    ]
    for section in sections:
        sources = ", ".join(map(shown, section.sources)) or "not measured yet"
        header.append(f"- **{section.title}**: {sources}")
    parts = ["\n".join(header)] + [f"## {s.title}\n\n{s.body.strip()}" for s in sections]
    return "\n\n".join(parts) + "\n"


def render_html(text: str) -> str:
    """The Markdown as a standalone page: inline CSS, the figures referenced relatively."""
    import markdown

    body = markdown.markdown(text, extensions=["tables"])
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>skydodge report</title>\n<style>{CSS}</style>\n</head>\n"
        f"<body>\n{body}\n</body>\n</html>\n"
    )


# ------------------------------------------------------------------------------------ reading
def load_json(path: Path) -> Any:
    """A results file, or an error naming it (the report must never stop on a bare traceback)."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise EvalError(f"cannot read results file {path}: {error}") from None


def require(payload: dict, *keys: str) -> None:
    """Raise ``KeyError`` (for :func:`reading`) if ``payload`` lacks one of ``keys``."""
    for key in keys:
        if key not in payload:
            raise KeyError(key)


@contextmanager
def reading(paths: list[Path], what: str) -> Iterator[None]:
    """A key missing or of the wrong type in a results file: one error naming the file(s)."""
    try:
        yield
    except (KeyError, TypeError, AttributeError, IndexError) as error:
        names = ", ".join(map(str, paths))
        raise EvalError(f"{names}: not {what} ({type(error).__name__}: {error})") from None


# ----------------------------------------------------------------------------------- sections
def missing(title: str, *commands: str) -> Section:
    code = "".join(f"    {command}\n" for command in commands)
    return Section(title, f"Not measured yet. Produce it with:\n\n{code}")


def detector_section(results: Path, out: Path) -> Section:
    """Every method's table and PR/F curves, and claim 1: the CNN beats the other methods."""
    files = sorted((results / "detector").glob("*.json"))
    if not files:
        return missing(
            "Detector",
            "skydodge data generate --out DATA",
            "skydodge detector eval --data DATA "
            "--method cnn --method u2netp --method tophat --method sr "
            f"--json {results / 'detector' / 'all.json'}",
        )
    methods: list[dict] = []
    for path in files:
        payload = load_json(path)
        entries = payload if isinstance(payload, list) else [payload]
        with reading([path], "a `skydodge detector eval` result"):
            for entry in entries:
                require(entry, "method", "maxF", "by_size", "curves")
        methods += entries
    with reading(files, "`skydodge detector eval` results"):
        table = detector_table(methods)
        plot_curves(methods, out / "detector_curves.png")
        frames = {json.dumps({b: g["frames"] for b, g in m["by_size"].items()}) for m in methods}
    note = (
        "\n\n*These methods were not scored on the same frames (the frame counts per size band "
        "differ), so the comparison is not like for like.*"
        if len(frames) > 1
        else ""
    )
    figure = "![precision–recall and F-measure curves](detector_curves.png)"
    return Section("Detector", f"{detector_claim(methods)}{note}\n\n{table}\n{figure}\n", files)


def detector_claim(methods: list[dict]) -> str:
    """Claim 1, "the detector beats the baselines": the CNN's max-F above every other method's
    (the lowest CNN result if there are several, so that a yes does not depend on the pick)."""
    claim = "**Claim 1 — the detector beats the baselines:"
    cnn = [m["maxF"] for m in methods if m["method"] == "cnn" and m["maxF"] is not None]
    others = [m for m in methods if m["method"] != "cnn" and m["maxF"] is not None]
    if not cnn or not others:
        return f"{claim} cannot be checked.** It needs the max-F of `cnn` and of another method."
    rivals = ", ".join(f"{m['method']} {m['maxF']:.3f}" for m in others)
    if min(cnn) > max(m["maxF"] for m in others):
        return (
            f"{claim} yes.** The CNN's max-F, {min(cnn):.3f}, is higher than every other "
            f"method's ({rivals})."
        )
    beaten = ", ".join(f"{m['method']} {m['maxF']:.3f}" for m in others if m["maxF"] >= min(cnn))
    return (
        f"{claim} no.** The CNN's max-F, {min(cnn):.3f}, is not higher than {beaten} "
        f"(every other method: {rivals})."
    )


TRACKING_COLUMNS = {  # key: (heading, format)
    "track_held": ("track held", "pct"),
    "pred_rmse_px": ("prediction RMSE (px)", "num"),
    "pred_err_median_px": ("median error (px)", "num"),
    "pred_rmse_hold_px": ("hold-last RMSE (px)", "num"),
    "pred_rmse_drop30_px": ("RMSE with drops (px)", "num"),
    "ttc_rel_err_median": ("TTC median rel. error", "pct"),
    "false_tracks_per_min": ("false tracks / min", "num"),
}


MOTION_BANDS = ("1-4 px", "4-10 px", "10-100 px", ">100 px")


def motion_section(results: Path, out: Path) -> Section:
    """The motion detector's frame-level scores (``skydodge detector motion score``): per file,
    a row per detector and operating point, Pd by size band and background with the counts."""
    files = sorted((results / "motion").glob("*.json"))
    if not files:
        return missing(
            "Motion detector (daa cameras)",
            "skydodge detector motion score --weights models/detector_motion.onnx --seed 303 "
            f"--json {results / 'motion' / 'test_seed303.json'}",
        )
    header = ["windows", "detector", "operating point", "threshold", "FA / frame", "Pd"]
    header += [*MOTION_BANDS, "sky", "ground"]
    rows = []
    for path in files:
        payload = load_json(path)
        with reading([path], "a `skydodge detector motion score` result"):
            require(payload, "request")
            request = payload["request"]
            where = (
                f"seed {request['seed']}, {request['windows']} ({', '.join(request['cameras'])})"
            )
            for name, points in payload.items():
                if name == "request":
                    continue
                for point, figures in points.items():
                    size, background = figures["by_size"], figures["by_background"]
                    rows.append(
                        [
                            where,
                            name,
                            point.replace("_", " "),
                            fmt(figures["threshold"], "num"),
                            fmt(figures["false_alarms_per_frame"], "num"),
                            _pd_cell(figures["pd"]),
                            *(_pd_cell(size.get(band, {})) for band in MOTION_BANDS),
                            *(_pd_cell(background.get(b, {})) for b in ("sky", "ground")),
                        ]
                    )
    return Section("Motion detector (daa cameras)", markdown_table(header, rows), files)


def _pd_cell(rate: dict) -> str:
    """A detection rate with its count, e.g. ``0.657 (251)``."""
    if not rate or rate.get("rate") is None:
        return NONE
    return f"{rate['rate']:.3f} ({rate['n']})"


SENSOR_HEADER = [
    "check",
    "class",
    "encounters: pixels / model",
    "risk ratio, pixels",
    "risk ratio, model",
    "overlap",
    "EDR, pixels (encounters)",
    "EDR, model",
    "induced NMACs: pixels / model",
    "false tracks / h: pixels / model",
    "first track, median: pixels / model",
]


def sensor_section(results: Path, out: Path) -> Section:
    """The sensor model against the pixels (``skydodge sensor check``): per check and class,
    both sides' figures and whether they agree."""
    files = sorted((results / "sensor").glob("check_*.json"))
    title = "Sensor model against the pixels"
    if not files:
        return missing(
            title,
            "skydodge sensor check --suite SUITE --pixels RECORDS.jsonl --camera daa-half "
            f"--json {results / 'sensor' / 'check_SUITE.json'}",
        )
    rows = []
    for path in files:
        payload = load_json(path)
        with reading([path], "a `skydodge sensor check` result"):
            require(payload, "by_group", "replicates")
            for group, verdict in payload["by_group"].items():
                if group == "all" and len(payload["by_group"]) == 2:
                    continue  # one class: its row says it all
                a, b = verdict["pixels"], verdict["sensor_model"]
                rows.append(
                    [
                        f"`{path.stem.removeprefix('check_')}`",
                        group,
                        f"{a['encounters']} / {b['encounters']}",
                        _ratio_cell(a),
                        _ratio_cell(b),
                        {True: "yes", False: "no"}.get(
                            verdict["risk_ratio_intervals_overlap"], NONE
                        ),
                        _edr_cell(a),
                        fmt(b.get("edr"), "num"),
                        f"{fmt(a.get('induced_nmac_rate'), 'pct')} / "
                        f"{fmt(b.get('induced_nmac_rate'), 'pct')}",
                        f"{fmt(a.get('false_tracks_per_hour'), 'num')} / "
                        f"{fmt(b.get('false_tracks_per_hour'), 'num')}",
                        f"{fmt(a.get('first_detection_range_median_m'), 'm')} / "
                        f"{fmt(b.get('first_detection_range_median_m'), 'm')}",
                    ]
                )
    return Section(title, markdown_table(SENSOR_HEADER, rows), files)


def _ratio_cell(figures: dict) -> str:
    interval = figures.get("risk_ratio_ci95")
    ci = f" [{interval[0]:.2f}, {interval[1]:.2f}]" if interval else ""
    return fmt(figures.get("risk_ratio"), "ratio") + ci


def _edr_cell(figures: dict) -> str:
    interval = figures.get("edr_ci95")
    ci = f" [{interval[0]:.2f}, {interval[1]:.2f}]" if interval else ""
    return f"{fmt(figures.get('edr'), 'num')}{ci} ({figures.get('edr_encounters', NONE)})"


def tracking_section(results: Path, out: Path) -> Section:
    """One row per tracking configuration (the file stem), then one per intruder kind."""
    files = sorted((results / "tracking").glob("*.json"))
    if not files:
        command = f"skydodge track eval --method cnn --json {results / 'tracking' / 'cnn.json'}"
        return missing("Tracking", command)
    rows = []
    for path in files:
        payload = load_json(path)
        with reading([path], "a `skydodge track eval` result"):
            suite = str(payload.get("suite", NONE))
            parts = {path.stem: payload} | {
                f"{path.stem}, {kind}": figures
                for kind, figures in payload.get("by_kind", {}).items()
            }
            for name, figures in parts.items():
                cells = [fmt(figures.get(key), kind) for key, (_, kind) in TRACKING_COLUMNS.items()]
                rows.append([name, suite, *cells])
    header = ["configuration", "suite", *(heading for heading, _ in TRACKING_COLUMNS.values())]
    return Section("Tracking", markdown_table(header, rows), files)


def learning_section(results: Path, out: Path) -> Section:
    """The comparison table, the learning curves, and claim 2: the demonstrations speed learning."""
    path = results / "learning" / "summary.json"
    if not path.is_file():
        return missing(
            "Learning",
            f"skydodge policy compare --out {results / 'learning'} --demos DEMOS "
            f"--figure {results / 'learning' / 'learning_curves.png'}",
        )
    from skydodge.control.compare import markdown

    summary = load_json(path)
    with reading([path], "a `skydodge policy compare` summary"):
        parts = [learning_claim(summary), markdown(summary)]
        references = summary.get("references") or {}
        if references:
            shown = ", ".join(f"{name} {fmt(value, 'pct')}" for name, value in references.items())
            parts.append(f"Non-learning references on the evaluation suite: {shown}.")
    figures = sorted((results / "learning").glob("*.png"))
    for figure in figures:
        out.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(figure, out / figure.name)
        parts.append(f"![{figure.stem}]({figure.name})")
    return Section("Learning", "\n\n".join(parts) + "\n", [path, *figures])


def learning_claim(summary: dict) -> str:
    """Claim 2, "the learner learns avoidance from manual experiences": ``rbf-ac+demos`` reaches
    the target in fewer steps (median over seeds) than every other run, read off the ratio
    column (another run's median over ``rbf-ac+demos``'s; none when it never got there)."""
    claim = "**Claim 2 — the learner learns avoidance from manual experiences:"
    runs, target = summary["runs"], f"{summary['target']:.0%}"
    demos = runs.get("rbf-ac+demos", {}).get("median_steps_to_90")
    rivals = [label for label in runs if label != "rbf-ac+demos"]
    if "rbf-ac+demos" not in runs or not rivals:
        return f"{claim} cannot be checked.** It needs `rbf-ac+demos` and another run."
    if demos is None:
        return f"{claim} no.** `rbf-ac+demos` did not reach {target} success (median over seeds)."

    def described(label: str) -> str:
        row = runs[label]
        if row["median_steps_to_90"] is None:
            return f"{label} (not reached)"
        return f"{label} ({row['median_steps_to_90']:,.0f}, ratio {row['ratio']:.2f})"

    faster = [label for label in rivals if runs[label]["ratio"] is None or runs[label]["ratio"] > 1]
    slower = [label for label in rivals if label not in faster]
    lead = (
        f"With the demonstrations the RBF actor–critic reaches {target} success in a median "
        f"{demos:,.0f} steps (demonstrated steps included)"
    )
    if not slower:
        return f"{claim} yes.** {lead}, fewer than {', '.join(map(described, faster))}."
    also = f"; fewer than {', '.join(map(described, faster))}" if faster else ""
    return f"{claim} no.** {lead}, not fewer than {', '.join(map(described, slower))}{also}."


SAFETY_HEADER = [
    "agent",
    "encounters (colliding)",
    "NMAC rate",
    "risk ratio",
    "induced NMAC rate",
    "success",
    "miss p05 (m)",
    "miss median (m)",
    "deviation (m)",
    "from",
]


def safety_section(results: Path, out: Path) -> Section:
    """One table per suite (a row per agent), and per suite the miss-distance histogram and the
    NMAC rate by intruder type and geometry, from the records beside each summary."""
    files = sorted((results / "safety").glob("*.json"))
    if not files:
        command = (
            f"skydodge eval --suite mc:1000 --agent vision --json "
            f"{results / 'safety' / 'mc1000_vision.json'}"
        )
        return missing("Safety", command)
    suites: dict[tuple[str, str], list[tuple[Path, dict]]] = {}
    for path in files:
        summary = load_json(path)
        with reading([path], "a `skydodge eval` summary"):
            require(summary, "suite", "agent")
        # A summary made before it named its camera was flown with the only one there was.
        camera = str(summary.get("camera", "paper"))
        suites.setdefault((str(summary["suite"]), camera), []).append((path, summary))
    parts, sources = [], list(files)
    for (suite, camera), runs in suites.items():
        rows = [safety_row(path, summary, agent_label(summary)) for path, summary in runs]
        parts.append(
            f"### Suite `{suite}`, camera `{camera}`\n\n{markdown_table(SAFETY_HEADER, rows)}"
        )
        by_class = [
            row for path, summary in runs for row in class_rows(path, summary, agent_label(summary))
        ]
        if by_class:
            parts.append(
                "Each intruder class against its own volumes (`sim/volumes.py`):\n\n"
                + markdown_table(CLASS_HEADER, by_class)
            )
        for path, summary in runs:
            if summary.get("convergence"):
                name = f"{agent_label(summary)} on {suite}"
                slug = re.sub(r"[^A-Za-z0-9]+", "_", path.stem).strip("_")
                plot_convergence(summary["convergence"], out / f"convergence_{slug}.png", name)
                parts.append(f"![the risk ratio's convergence, {name}](convergence_{slug}.png)")
        records: dict[str, list[EncounterResult]] = {}
        agents = [agent_label(summary) for _, summary in runs]
        for path, summary in runs:
            found = records_path(path, summary)
            if found is not None:
                label = agent_label(summary)
                label = label if agents.count(label) == 1 else path.stem
                records[label] = load_records(found)
                sources.append(found)
                if len(records[label]) != summary.get("encounters"):
                    parts.append(
                        f"*{found.name} holds {len(records[label])} records for "
                        f"{summary.get('encounters')} encounters: its figures are partial.*"
                    )
        if records:
            name = suite if camera == "paper" else f"{suite} {camera}"
            slug = re.sub(r"[^A-Za-z0-9]+", "_", name).strip("_") or "suite"
            plot_miss_histogram(records, out / f"safety_{slug}_miss.png", name)
            plot_nmac_by_type(records, out / f"safety_{slug}_nmac_by_type.png", name)
            parts.append(f"![miss distance, {name}](safety_{slug}_miss.png)")
            parts.append(f"![NMAC rate by type, {name}](safety_{slug}_nmac_by_type.png)")
    return Section("Safety", "\n\n".join(parts) + "\n", sources)


def agent_label(summary: dict) -> str:
    """The agent of a summary, with the vision agent's detector or sensor model where the
    summary names one, and its policy where it is not the shipped one (two vision agents on
    one suite differ by these; so do two oracles)."""
    details = [Path(sensing).stem for sensing in [summary.get("detector")] if sensing]
    details += [Path(model).stem for model in [summary.get("sensor_model")] if model]
    policy = summary.get("policy")
    flies_shipped = summary["agent"] in ("vision", "oracle")  # by default; the others name theirs
    if flies_shipped and policy and Path(policy).name != SHIPPED_POLICY:
        details.append(f"policy {Path(policy).stem}")
    return f"{summary['agent']} ({', '.join(details)})" if details else str(summary["agent"])


def refresh_figures(results: Path) -> list[Path]:
    """Recompute the figures of every safety summary under ``results`` from the records beside
    it (``eval/metrics.py``'s :func:`~skydodge.eval.metrics.summarise`), keeping what only the
    session knew (its speed and timings): after the metrics change, the committed summaries say
    what the metrics now say of the same flights, without flying them again. A summary whose
    records are partial is left alone. Returns the summaries rewritten."""
    from skydodge.eval.metrics import summarise
    from skydodge.files import atomic_write_text

    written = []
    for path in sorted((results / "safety").glob("*.json")):
        summary = load_json(path)
        found = records_path(path, summary)
        if found is None:
            continue
        records = load_records(found)
        if len(records) != summary.get("encounters"):
            continue
        # In the suite's order, as `skydodge eval` summarises them: the bootstrap draws by
        # position, and a file resumed or flown by several workers holds them as they came.
        figures = summarise(sorted(records, key=lambda record: record.index))
        refreshed = {key: figures.get(key, value) for key, value in summary.items()}
        if refreshed != summary:
            atomic_write_text(path, json.dumps(refreshed, indent=2))
            written.append(path)
    return written


def safety_row(path: Path, summary: dict, label: str) -> list[str]:
    with reading([path], "a `skydodge eval` summary"):
        return [
            label,
            f"{summary.get('encounters', NONE)} ({summary.get('colliding', NONE)})",
            fmt(summary.get("nmac_rate"), "pct"),
            fmt(summary.get("risk_ratio"), "ratio"),
            fmt(summary.get("induced_nmac_rate"), "pct"),
            fmt(summary.get("success_rate"), "pct"),
            fmt(summary.get("miss_p05_m"), "m"),
            fmt(summary.get("miss_median_m"), "m"),
            fmt(summary.get("deviation_mean_m"), "m"),
            f"`{path.name}`",
        ]


CLASS_HEADER = [
    "agent",
    "class",
    "encounters (colliding)",
    "risk ratio [95% interval]",
    "LoWC ratio",
    "induced NMAC rate",
    "EDR (encounters)",
    "false tracks / h",
]


def class_rows(path: Path, summary: dict, label: str) -> list[list[str]]:
    """A row per intruder class of one summary (none for a summary made before the classes
    had volumes of their own)."""
    rows = []
    with reading([path], "a `skydodge eval` summary"):
        for kind, row in summary.get("by_class", {}).items():
            interval = row.get("risk_ratio_ci95")
            ci = f" [{interval[0]:.3f}, {interval[1]:.3f}]" if interval else ""
            rows.append(
                [
                    label,
                    kind,
                    f"{row['encounters']} ({row['colliding']})",
                    fmt(row.get("risk_ratio"), "ratio") + ci,
                    fmt(row.get("lowc_ratio"), "ratio"),
                    fmt(row.get("induced_nmac_rate"), "pct"),
                    f"{fmt(row.get('edr'), 'pct')} ({row.get('edr_encounters', NONE)})",
                    fmt(row.get("false_tracks_per_hour"), "num"),
                ]
            )
    return rows


def records_path(path: Path, summary: dict) -> Path | None:
    """The records beside the summary (``X.jsonl`` next to ``X.json``), else the path the
    summary names; none when neither exists (the results folder was copied without them)."""
    for candidate in (path.with_suffix(".jsonl"), summary.get("results")):
        if candidate and Path(candidate).is_file():
            return Path(candidate)
    return None


def sight_section(results: Path, out: Path) -> Section:
    """When the camera first sees each intruder kind, against the NMAC: the bound on vision."""
    files = sorted((results / "sight").glob("*.json"))
    title = "What the camera can see"
    if not files:
        return missing(
            title, f"skydodge sim sight --suite mc:1000 --json {results}/sight/mc1000.json"
        )
    from skydodge.sim.sight import table

    header, rows = [], []
    for path in files:
        payload = load_json(path)
        with reading([path], "a `skydodge sim sight` result"):
            header, kinds = table(payload)
            camera = payload.get("camera", {})
            label = f"{payload['suite']}, {camera.get('width')}×{camera.get('height')} px"
            rows += [[label, *row] for row in kinds]
    header = ["suite, camera", *header]
    intro = (
        "On the colliding encounters, flown unequipped: the median range at which the "
        "intruder's exact projected area first reaches each pixel count, the share of encounters "
        "in which that happens before the NMAC, and the median time left then. No detector sees "
        "a target that covers no pixel."
    )
    return Section(title, f"{intro}\n\n{markdown_table(header, rows)}", files)


def bench_section(results: Path, out: Path) -> Section:
    """A key/value table per benchmark file (nested figures flattened as ``key.sub``)."""
    files = sorted((results / "bench").glob("*.json"))
    if not files:
        bench = results / "bench"
        return missing(
            "Benchmarks",
            f"skydodge bench detector --json {bench / 'detector.json'}",
            f"skydodge bench pipeline --json {bench / 'pipeline.json'}",
        )
    parts = []
    for path in files:
        payload = load_json(path)
        rows = []
        with reading([path], "a `skydodge bench` result"):
            for key, value in payload.items():
                if isinstance(value, dict):
                    rows += [[f"{key}.{sub}", fmt(inner)] for sub, inner in value.items()]
                else:
                    rows.append([key, fmt(value)])
        parts.append(f"### `{path.name}`\n\n{markdown_table(['figure', 'value'], rows)}")
    return Section("Benchmarks", "\n\n".join(parts) + "\n", files)


# --------------------------------------------------------------------------------- formatting
def fmt(value: Any, kind: str = "auto") -> str:
    """Rates as %, metres as integers, ratios and pixels with 2–3 decimals, None as a dash."""
    if value is None:
        return NONE
    if not isinstance(value, int | float) or isinstance(value, bool):
        return str(value)
    return {
        "pct": f"{value:.1%}",
        "m": f"{value:.0f}",
        "ratio": f"{value:.3f}",
        "num": f"{value:.2f}",
        "auto": f"{value:.4g}" if isinstance(value, float) else str(value),
    }[kind]


# ------------------------------------------------------------------------------------ figures
def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(figure, path: Path) -> None:
    buffer = BytesIO()
    figure.tight_layout()
    figure.savefig(buffer, format="png", dpi=120)
    _pyplot().close(figure)
    atomic_write_bytes(path, buffer.getvalue())


def plot_miss_histogram(records: dict[str, list[EncounterResult]], path: Path, suite: str) -> None:
    """Each agent's smallest separation over the colliding encounters (the NMAC unequipped),
    the figure behind ``miss_p05_m`` and ``miss_median_m``, with the NMAC's 500 ft marked (its
    100 ft is a vertical distance, not a cut on this axis)."""
    import numpy as np

    from skydodge.sim.volumes import MANNED_NMAC

    plt = _pyplot()
    misses = {
        agent: [r.min_separation_m for r in rows if r.nmac_unequipped]
        for agent, rows in records.items()
    }
    every = [miss for values in misses.values() for miss in values]
    bins = np.histogram_bin_edges([*every, 0.0, MANNED_NMAC.horizontal_m], bins=30)
    figure, axes = plt.subplots(figsize=(8, 4))
    for agent, values in misses.items():
        axes.hist(values, bins=bins, histtype="step", lw=1.5, label=f"{agent} ({len(values)})")
    axes.axvline(
        MANNED_NMAC.horizontal_m, color="red", ls="--", lw=1, label="500 ft (NMAC vs aircraft)"
    )
    axes.set(
        xlabel="smallest 3-D separation (m)",
        ylabel="colliding encounters",
        title=f"miss distance over the colliding encounters — {suite}",
    )
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8)
    save_figure(figure, path)


def plot_nmac_by_type(records: dict[str, list[EncounterResult]], path: Path, suite: str) -> None:
    """NMAC rate over the colliding encounters by intruder type and by geometry, a bar per
    agent; each rate is ``summarise``'s ``nmac_rate`` on that group of encounters."""
    import numpy as np

    plt = _pyplot()
    figure, panels = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    width = 0.8 / max(len(records), 1)
    for axes, key in zip(panels, ("intruder", "geometry"), strict=True):
        groups = sorted({getattr(r, key) for rows in records.values() for r in rows})
        for offset, (agent, rows) in enumerate(records.items()):
            rates = [
                summarise([r for r in rows if getattr(r, key) == g])["nmac_rate"] for g in groups
            ]
            heights = [np.nan if rate is None else 100 * rate for rate in rates]
            axes.bar(np.arange(len(groups)) + offset * width, heights, width, label=agent)
        axes.set_xticks(np.arange(len(groups)) + 0.4 - width / 2, groups, rotation=20)
        axes.set(xlabel=key, title=f"NMAC rate by {key} — {suite}")
        axes.grid(alpha=0.3, axis="y")
    panels[0].set_ylabel("NMAC rate over colliding encounters (%)")
    panels[1].legend(fontsize=8)
    save_figure(figure, path)


def plot_convergence(rows: list[dict], path: Path, title: str) -> None:
    """The risk ratio and its 95% interval over the first ``n`` encounters, per class and
    overall (``metrics.convergence``), against ``n`` on a log scale."""
    plt = _pyplot()
    figure, axes = plt.subplots(figsize=(7, 4))
    groups = [key for key in rows[-1] if key != "encounters"]
    for group in groups:
        points = [(r["encounters"], r[group]) for r in rows if r[group]["risk_ratio"] is not None]
        n = [count for count, _ in points]
        axes.plot(n, [f["risk_ratio"] for _, f in points], marker="o", ms=3, label=group)
        low = [f["risk_ratio_ci95"][0] for _, f in points]
        high = [f["risk_ratio_ci95"][1] for _, f in points]
        axes.fill_between(n, low, high, alpha=0.2)
    axes.set(xscale="log", xlabel="encounters", ylabel="risk ratio (95% interval)", title=title)
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8)
    save_figure(figure, path)
