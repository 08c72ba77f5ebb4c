"""A detector's saliency maps of the user's own images, written all or nothing.

The maps are named by the image's stem (``x.png`` → ``x.png`` in the output folder); images
that share a stem (``x.png`` and ``x.jpg``) keep their whole name (``x.png.png``, ``x.jpg.png``)
so that no map replaces another. The maps are written into a hidden folder beside the output
and moved into it only when every image was read: a bad image stops the run with nothing
half-done to clean up.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
from rich.progress import track

from skydodge.perception import PerceptionError
from skydodge.perception.saliency.data import IMAGE_SUFFIXES, read_image, write_png
from skydodge.perception.saliency.method import SaliencyMethod


def map_names(paths: list[Path]) -> dict[Path, str]:
    """Each image's map file name (module docstring)."""
    stems = Counter(path.stem for path in paths)
    return {path: f"{path.stem if stems[path.stem] == 1 else path.name}.png" for path in paths}


def predict_folder(
    detector: SaliencyMethod, paths: list[Path], out: Path, progress: bool = False
) -> list[Path]:
    """The saliency maps of the images among ``paths`` (by suffix) in ``out``; the maps'
    paths. Nothing is written unless every image is read (module docstring)."""
    images = [path for path in paths if path.suffix.lower() in IMAGE_SUFFIXES]
    if not images:
        where = paths[0].parent if paths else "the input"
        raise PerceptionError(f"no images ({', '.join(IMAGE_SUFFIXES)}) in {where}")
    names = map_names(images)
    out.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=out, prefix=".predict-"))
    try:
        for path in track(images, description="saliency", transient=True, disable=not progress):
            saliency = detector.predict(read_image(path))
            write_png(staging / names[path], np.round(saliency * 255).astype(np.uint8))
        for name in names.values():
            os.replace(staging / name, out / name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return [out / name for name in names.values()]
