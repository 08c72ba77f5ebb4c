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
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from skydodge.cockpit.app import CockpitSettings, create_app
from skydodge.control.demos import PilotInfo
from skydodge.control.pilots import PilotConfig, ScriptedPilot
from skydodge.control.record import fly_demo
from skydodge.envs.avoid import EnvConfig
from skydodge.errors import SkydodgeError
from skydodge.sim.encounters import EncounterSpec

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


def fly_in_page(page, suite: str, index: int, name: str, presses: list[Press], timeout_s: float):
    """Fly encounter ``index`` of ``suite`` through the page's form, pressing ``presses`` as
    its frames come; the flight's outcome as the page got it."""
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
    for press in presses:
        page.wait_for_function(
            f"window.cockpit.ended !== null || window.cockpit.last.index >= {press.frame}",
            timeout=timeout_ms,
            polling=5,
        )
        for key in press.keys:
            page.keyboard.press(key)
    page.wait_for_function("window.cockpit.ended !== null", timeout=timeout_ms)
    return page.evaluate("window.cockpit.ended")
