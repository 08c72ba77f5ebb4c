"""How the ``skydodge`` command ends: every error as one line, with an exit code that says why.

- a :class:`~skydodge.errors.SkydodgeError` (bad input, refused output …): its message, exit 2;
- an :class:`~skydodge.errors.Interrupted` run (Ctrl-C, or SIGTERM, which is read as Ctrl-C):
  what was kept and how to resume, exit 130;
- anything else is a bug or an unforeseen case: one line naming it and a hint to rerun with
  ``--debug``, which shows the traceback, exit 1.
"""

from __future__ import annotations

import signal
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

from skydodge.errors import Interrupted, SkydodgeError

INTERRUPTED = 130  # the shell's code for a command stopped by Ctrl-C
console = Console(soft_wrap=True)  # one line, however long
_debug = {"on": False}


def debug_option(
    debug: Annotated[
        bool, typer.Option("--debug", help="Show the traceback of an unexpected error.")
    ] = False,
) -> None:
    """The options every command shares (``app.callback``)."""
    _debug["on"] = debug


def _interrupt(signum: int, frame: object) -> None:
    """Ctrl-C and SIGTERM alike: a KeyboardInterrupt where the program is, remembered, since
    Typer turns one it meets into a silent exit 130."""
    _interrupted["by"] = signal.Signals(signum).name
    raise KeyboardInterrupt


_interrupted: dict[str, str] = {}


def run(app: typer.Typer) -> None:
    """Run ``app``, ending as the module docstring says."""
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # not when ignored
        signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        app()  # usage errors are Typer's to report; it exits itself
    except SystemExit as ended:
        if _interrupted and ended.code == INTERRUPTED:  # Typer's, without a word
            console.print(f"[bold yellow]interrupted by {_interrupted['by']}[/]")
            raise SystemExit(INTERRUPTED) from None
        raise
    except Interrupted as stopped:
        console.print(f"[bold yellow]{escape(str(stopped))}[/]")
        raise SystemExit(INTERRUPTED) from None
    except SkydodgeError as error:
        console.print(f"[bold red]error:[/] {escape(str(error))}")
        raise SystemExit(2) from None
    except KeyboardInterrupt:
        console.print("[bold yellow]interrupted[/]")
        raise SystemExit(INTERRUPTED) from None
    except Exception as error:
        if _debug["on"]:
            raise
        console.print(
            f"[bold red]unexpected error:[/] {type(error).__name__}: {escape(str(error))} "
            "(a bug, or a case skydodge does not foresee: `skydodge --debug …` shows its traceback)"
        )
        raise SystemExit(1) from None
