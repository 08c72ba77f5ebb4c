"""The cockpit's speed as a person at the page sees it: frames/s drawn in the browser and the
time from a key press to the first frame drawn with its command, at 640 × 480.

``skydodge bench cockpit [--json OUT] [--seconds S]`` serves the cockpit, opens it in
headless Chromium (``cockpit/browser.py``), flies an encounter by hand and presses a heading
key at random moments (0.25–0.5 s apart, left and right in turn). Two runs: the sim at the
paper camera's 10 frames/s, and at 30 frames/s, which a frame rate of the sim must reach for the
page to show 20 frames/s and more. The figures (JSON keys, per run ``rate_<hz>``):

* ``fps_delivered``: frames drawn on the page's canvas per second while flying (after decode);
* ``latency_ms_median``, ``latency_ms_p95``, ``presses``: from the page's ``keydown`` handler
  to the end of ``drawImage`` of the first frame whose header echoes that command. It includes
  the wait for the sim's next frame (up to one frame period: 100 ms at 10 frames/s, uniform over
  it as the presses fall at random), the render, the drawing, JPEG encoding, the WebSocket, and
  the browser's decode; it leaves out the keyboard and the screen, which a headless browser
  has not;
* ``server_frame_ms``: render + draw + JPEG encode of one 640 × 480 view, measured in-process
  on the same frames: the most frames/s one flight can send is 1000 over it.
"""

from __future__ import annotations

import os
import platform
import random
import tempfile
import time
from pathlib import Path

import numpy as np

from skydodge.cockpit.app import CockpitSettings
from skydodge.cockpit.browser import browser_page, serve
from skydodge.cockpit.flight import draw_view, encode_jpeg
from skydodge.control.train import training_env
from skydodge.perception.track_eval import fly_unequipped
from skydodge.sim.camera import PinholeCamera
from skydodge.sim.encounters import resolve_suite
from skydodge.sim.render import Renderer

SUITE, INDEX = "smoke", 0


def page_run(rate_hz: float, seconds: float, seed: int = 0) -> dict:
    """Fly by hand for ``seconds`` with the sim at ``rate_hz``; the page's figures."""
    rng = random.Random(seed)
    with tempfile.TemporaryDirectory() as folder:
        settings = CockpitSettings(demos=Path(folder), frame_rate_hz=rate_hz)
        with serve(settings) as url, browser_page(url) as page:
            page.select_option("#suite", SUITE)
            page.fill("#index", str(INDEX))
            page.click("#fly")
            page.wait_for_function("window.cockpit.last !== null", timeout=60_000)
            page.focus("#view")
            time.sleep(1.0)  # past the first frames
            page.evaluate("window.cockpit.frameTimes = []; window.cockpit.latencies = []")
            began, key = time.perf_counter(), "ArrowLeft"
            while time.perf_counter() - began < seconds:
                time.sleep(rng.uniform(0.25, 0.5))
                if page.evaluate("window.cockpit.ended !== null"):
                    break
                page.keyboard.press(key)
                key = "ArrowRight" if key == "ArrowLeft" else "ArrowLeft"
            time.sleep(0.3)  # the last press's frame
            drawn = np.array(page.evaluate("window.cockpit.frameTimes"))
            latencies = np.array(page.evaluate("window.cockpit.latencies"))
    span_s = (drawn[-1] - drawn[0]) / 1000
    return {
        "sim_rate_hz": rate_hz,
        "fps_delivered": (len(drawn) - 1) / span_s,
        "frames": len(drawn),
        "latency_ms_median": float(np.median(latencies)),
        "latency_ms_p95": float(np.percentile(latencies, 95)),
        "presses": len(latencies),
    }


def server_frame_ms() -> dict:
    """Render, and draw + encode, one view of the cockpit, milliseconds (module docstring)."""
    config = training_env()
    renderer = Renderer(PinholeCamera(config.camera), config.render, config.scenery_seed)
    path: list = []
    drawing: list[float] = []

    def view(frame) -> None:
        start = time.perf_counter()
        path.append(frame.positions)
        encode_jpeg(draw_view(frame, path, config))
        drawing.append(time.perf_counter() - start)

    flight = fly_unequipped(resolve_suite(SUITE).encounters[INDEX], config, 0, renderer, view)
    render_ms = 1000 * flight.stage_s["render"] / len(drawing)
    draw_ms = 1000 * float(np.mean(drawing))
    return {
        "render_ms": render_ms,
        "draw_encode_ms": draw_ms,
        "server_frame_ms": render_ms + draw_ms,
    }


def run_cockpit_benchmark(seconds: float) -> dict:
    return {
        "machine": f"{platform.node()}: {platform.processor() or platform.machine()}",
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "load_average_1min": os.getloadavg()[0],  # the machine is shared: how busy it was
        "view": "640x480 (paper camera 320x240 drawn at 2x)",
        "rate_10": page_run(10.0, seconds),
        "rate_30": page_run(30.0, seconds),
        **server_frame_ms(),
    }
