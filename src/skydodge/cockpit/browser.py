"""The cockpit flown in a real browser: a server in a thread, the system's Chromium driven by
Playwright, and a pilot whose hands press the page's keys.

The browser tests, the cockpit benchmark and the recording of demonstrations through the
browser (``skydodge.bench.cockpit``) all fly this way. The keys follow a plan: the scripted
pilot (``control/pilots.py``) flies the encounter first, without the shaking of its hands (keys
cannot shake), and each change of its command becomes the key presses that move the page's
command there (``cockpit.js``: 0.05 of ``a₀`` and 0.1 of ``a₁`` a press), pressed when the page
shows that frame. Playwright is a development dependency (``uv sync`` installs it); Chromium
comes from the system's packages (``apt-get install chromium``).
"""

from __future__ import annotations

import shutil
import socket
import sys
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skydodge.cockpit.app import CockpitSettings, create_app
from skydodge.control.demos import PilotInfo
from skydodge.control.pilots import PilotConfig, ScriptedPilot
from skydodge.control.record import fly_demo
from skydodge.envs.avoid import EnvConfig
from skydodge.errors import SkydodgeError
from skydodge.sim.encounters import EncounterSpec, EncounterSuite, save_suite

HEADING_STEP, BANK_STEP = 0.05, 0.1  # what one key press moves (cockpit.js)
START = (0.0, 0.6)  # the page's command before the first press
BROWSERS = ("chromium", "chromium-browser", "google-chrome")


def find_chromium() -> str:
    """The system's Chromium, or an error saying how to install it."""
    for name in BROWSERS:
        if path := shutil.which(name):
            return path
    raise SkydodgeError(
        "no Chromium found (looked for chromium, chromium-browser, google-chrome); install it "
        "from the system's packages: sudo apt-get install -y chromium"
    )


@contextmanager
def serve(settings: CockpitSettings) -> Iterator[str]:
    """The cockpit's server on a free local port, in a thread, for as long as the block runs."""
    import uvicorn

    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    port = listener.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(create_app(settings), log_level="warning"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [listener]}, daemon=True)
    thread.start()
    while not server.started:
        if not thread.is_alive():
            raise SkydodgeError("the cockpit's server did not start")
        threading.Event().wait(0.02)
    try:
        yield f"http://127.0.0.1:{port}/"
    finally:
        server.should_exit = True
        thread.join(timeout=10)
        listener.close()


@contextmanager
def browser_page(url: str) -> Iterator:
    """A headless Chromium tab showing ``url``, with the page's script running."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=find_chromium(), headless=True)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 1000})
            page.goto(url)
            page.wait_for_function("window.cockpit && window.cockpit.socket.readyState === 1")
            page.wait_for_function("document.getElementById('suite').options.length > 0")
            yield page
        finally:
            browser.close()


@dataclass(frozen=True)
class Press:
    """Keys to press once the page shows frame ``frame``."""

    frame: int
    keys: tuple[str, ...]


def scripted_plan(spec: EncounterSpec, config: EnvConfig, seed: int) -> tuple[np.ndarray, list]:
    """The scripted pilot's commands over ``spec`` without its hands' noise (module
    docstring), and the key presses that follow them."""
    pilot = ScriptedPilot(PilotConfig(noise=0.0), frame_rate_hz=config.frame_rate_hz, seed=seed)
    info = PilotInfo(kind="scripted", name="careful-human")
    actions = fly_demo(pilot, info, spec, config).demo().actions
    return actions, key_presses(actions)


def key_presses(actions: np.ndarray) -> list[Press]:
    """The presses that move the page's command to each action where the action changes."""
    presses, (heading, bank) = [], START
    for frame, (a0, a1) in enumerate(actions):
        steps0 = round((a0 - heading) / HEADING_STEP)
        steps1 = round((a1 - bank) / BANK_STEP)
        if steps0 or steps1:
            keys = ("ArrowRight" if steps0 > 0 else "ArrowLeft",) * abs(steps0)
            keys += ("ArrowUp" if steps1 > 0 else "ArrowDown",) * abs(steps1)
            presses.append(Press(frame, keys))
            heading = float(np.clip(heading + steps0 * HEADING_STEP, -1, 1))
            bank = float(np.clip(bank + steps1 * BANK_STEP, -1, 1))
    return presses


def fly_in_page(
    page, suite: str, index: int, name: str, presses: list[Press], timeout_s: float, photo=None
):
    """Fly encounter ``index`` of ``suite`` through the page's form, pressing ``presses`` as
    its frames come; the flight's outcome as the page got it. ``photo``: a (press, file) to
    take a screenshot at."""
    page.check("input[name=source][value=suite]")
    page.select_option("#suite", suite)
    page.fill("#index", str(index))
    page.select_option("#pilot", "human")
    page.fill("#name", name)
    page.evaluate("window.cockpit.ended = null; window.cockpit.last = null")
    page.click("#fly")
    timeout_ms = timeout_s * 1000
    page.wait_for_function("window.cockpit.last !== null", timeout=timeout_ms)
    page.focus("#view")
    for press in sorted(presses, key=lambda press: press.frame):
        page.wait_for_function(
            f"window.cockpit.ended !== null || window.cockpit.last.index >= {press.frame}",
            timeout=timeout_ms,
            polling=5,
        )
        for key in press.keys:
            page.keyboard.press(key)
        if photo is not None and press is photo[0]:
            page.screenshot(path=photo[1], full_page=True)
    page.wait_for_function("window.cockpit.ended !== null", timeout=timeout_ms)
    return page.evaluate("window.cockpit.ended")


def record_in_browser(suite: EncounterSuite, folder, work, progress: bool = False) -> list[dict]:
    """Fly every encounter of ``suite`` in the browser by the scripted pilot's key presses
    (module docstring; encounter ``i``'s pilot seeded ``i``), recording each flight in
    ``folder``; the outcomes as the page got them. ``work`` holds the suite's file."""
    from rich.progress import track

    from skydodge.control.train import training_env

    suite_file = Path(work) / f"{suite.name}.json"
    save_suite(suite, suite_file)
    config = training_env()
    outcomes = []
    settings = CockpitSettings(suite=str(suite_file), demos=Path(folder))
    with serve(settings) as url, browser_page(url) as page:
        for index in track(
            range(len(suite.encounters)), "flying in the browser", disable=not progress
        ):
            _, presses = scripted_plan(suite.encounters[index], config, seed=index)
            outcomes.append(fly_in_page(page, suite.name, index, "keys", presses, timeout_s=120))
    return outcomes


def screenshots(folder: Path) -> list[Path]:
    """The page flying (the scripted pilot's turn under way) and after the flight, as PNGs."""
    from skydodge.control.train import training_env
    from skydodge.sim.encounters import resolve_suite

    index = 10  # a light aircraft head-on
    spec = resolve_suite("smoke").encounters[index]
    planned, presses = scripted_plan(spec, training_env(), seed=0)
    turn = int(np.flatnonzero(planned[:, 0])[0])
    flying, after = Path(folder) / "cockpit_flying.png", Path(folder) / "cockpit_after.png"
    at = Press(turn + 10, ())  # a photo frame: the turn under way
    with (
        tempfile.TemporaryDirectory() as work,
        serve(CockpitSettings(demos=Path(work))) as url,
        browser_page(url) as page,
    ):
        fly_in_page(page, "smoke", index, "scripted keys", [*presses, at], 120, photo=(at, flying))
        page.wait_for_function("document.getElementById('flights').rows.length === 1")
        page.screenshot(path=after, full_page=True)
    return [flying, after]


def main() -> None:
    """``python -m skydodge.cockpit.browser record COUNT SEED OUT``: the encounters ``skydodge
    demos record --count COUNT --seed SEED`` flies, flown in the browser instead;
    ``… screenshots DIR``: the README's pictures of the page."""
    from skydodge.control.train import training_env
    from skydodge.sim.encounters import generate_suite

    if sys.argv[1:2] == ["screenshots"] and len(sys.argv) == 3:
        print("wrote", *screenshots(Path(sys.argv[2])))
        return
    if sys.argv[1:2] != ["record"] or len(sys.argv) != 5:
        raise SystemExit(main.__doc__)
    count, seed, out = int(sys.argv[2]), int(sys.argv[3]), Path(sys.argv[4])
    suite = generate_suite(f"demo{seed}", count, seed, training_env().generator)
    with tempfile.TemporaryDirectory() as work:
        outcomes = record_in_browser(suite, out, work, progress=True)
    goals = sum(outcome["outcome"] == "goal" for outcome in outcomes)
    print(f"flew {count} encounters in the browser, {goals} reached the goal; recorded in {out}")


if __name__ == "__main__":
    main()
