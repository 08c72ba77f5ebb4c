"""Where the shipped artefacts live: the trained weights and policies under ``models/``.

In a checkout (and an editable install) they are the repository's ``models/`` folder; a wheel
carries the same files as ``skydodge/models``. Every shipped file has a model card beside it
(``NAME.md``) with the command and seed that reproduce it.
"""

from __future__ import annotations

from pathlib import Path

from skydodge.errors import SkydodgeError

_CANDIDATES = (
    Path(__file__).resolve().parent / "models",  # inside a wheel
    Path(__file__).resolve().parents[2] / "models",  # a checkout: src/skydodge/ → ../../models
)

DETECTOR = "detector_cnn"  # the saliency CNN: NAME.pt (PyTorch) and NAME.onnx (ONNX Runtime)
POLICY = "rbf_ac_policy.npz"  # the RBF actor–critic


def shipped(name: str) -> Path:
    """The path of the shipped file ``name`` (e.g. ``detector_cnn.onnx``)."""
    for folder in _CANDIDATES:
        if (folder / name).is_file():
            return folder / name
    raise SkydodgeError(
        f"shipped file {name!r} not found in {' or '.join(str(f) for f in _CANDIDATES)}; "
        "its model card says which command makes it"
    )


def display_path(path: Path) -> str:
    """``path`` as a result file records it: a shipped file as ``models/NAME``, where it lies in
    every checkout, so that a committed result does not name the machine that wrote it; any
    other path as given."""
    path = Path(path)
    if any(path.resolve().parent == folder for folder in _CANDIDATES):
        return f"models/{path.name}"
    return str(path)
