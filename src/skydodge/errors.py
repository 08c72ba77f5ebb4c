"""The exception hierarchy: one type per package area, all under :class:`SkydodgeError`.

The CLI catches :class:`SkydodgeError` and prints its message without a traceback, so every
message must name the file, field or value at fault.
"""


class SkydodgeError(Exception):
    """Base class of every error skydodge raises on purpose."""


class ConfigError(SkydodgeError, ValueError):
    """A configuration file or value is invalid."""


class SimError(SkydodgeError):
    """The simulator was given an impossible state, spec or request."""


class EncounterError(SimError, ValueError):
    """An encounter spec or suite file is invalid or cannot be found."""


class RenderError(SimError):
    """The renderer was asked for something it cannot draw."""


class EnvError(SkydodgeError):
    """An environment was misused (bad action, bad options)."""


class Interrupted(SkydodgeError):
    """A run stopped by Ctrl-C or SIGTERM; the message says what was kept and how to resume.
    The CLI prints it as one line and exits 130, the shell's code for an interrupted command."""
