"""``skydodge cockpit``: the browser cockpit's server (``app.py``)."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

LOCAL = "127.0.0.1"


class Camera(StrEnum):
    """The cameras a person can fly live (the full daa frame renders at 8 frames/s)."""

    PAPER = "paper"
    DAA_HALF = "daa-half"


console = Console()


def cockpit_command(
    host: Annotated[
        str, typer.Option(help="Address to listen on; anything but 127.0.0.1 opens it to others.")
    ] = LOCAL,
    port: Annotated[int, typer.Option(min=1, max=65535, help="Port to listen on.")] = 8000,
    camera: Annotated[Camera, typer.Option(help="Camera preset (sim/presets.py).")] = Camera.PAPER,
    suite: Annotated[
        str | None, typer.Option(help="A suite (name or JSON file) to offer beside the shipped.")
    ] = None,
    demos: Annotated[Path, typer.Option(help="Folder of the recorded flights.")] = Path(
        "out/cockpit"
    ),
    max_flights: Annotated[int, typer.Option(min=1, help="Flights flown at once, at most.")] = 4,
    frame_rate: Annotated[
        float | None,
        typer.Option(
            min=1,
            max=100,
            help="The sim's frames per second (default: the camera's 10); flights are recorded "
            "at it, and `policy train` learns at its own env's (10 unless its config says).",
        ),
    ] = None,
) -> None:
    """Fly encounters by hand in the browser, record them as demonstrations, watch any agent.

    Prints the page's address and opens nothing; stop it with Ctrl-C (flights in progress are
    kept as far as they were flown).
    """
    import logging

    import uvicorn

    from skydodge.cockpit.app import CockpitSettings, create_app
    from skydodge.config import validate

    settings = validate(
        CockpitSettings,
        {
            "camera": camera.value,
            "suite": suite,
            "demos": demos,
            "max_flights": max_flights,
            "frame_rate_hz": frame_rate,
        },
        "command-line options",
    )
    app = create_app(settings)
    if host != LOCAL:
        console.print(
            f"[bold yellow]warning:[/] listening on {host}: anyone who can reach this machine "
            "can fly, record and delete flights (there is no login)"
        )
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    console.print(f"skydodge cockpit: http://{host}:{port}/  (recordings in {demos})")
    uvicorn.run(app, host=host, port=port, log_level="warning", ws_max_size=1 << 16)
