"""Render a captioned grid of typical frames into a PNG.

Run as ``uv run python scripts/gallery.py --out docs/gallery.png``.

Each tile is one ``Renderer.render`` call; far targets get a 4× inset of their ground-truth box.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from skydodge.geometry import body_to_world
from skydodge.sim.camera import CameraConfig, PinholeCamera
from skydodge.sim.intruders import bird_shape, fixed_wing_shape, multirotor_shape
from skydodge.sim.render import IntruderPose, RenderConfig, Renderer, Scene

ALTITUDE = 250.0
SHAPES = {
    "fixed-wing": fixed_wing_shape(),
    "multirotor": multirotor_shape(),
    "bird": bird_shape(0.7),
}

# caption, preset, camera (roll, pitch, yaw) in degrees, intruder (kind, ahead, right, up, yaw°)
TILES = [
    ("clear sky", "clear", (0, 18, 0), None),
    ("clouds", "overcast", (0, 12, 40), None),
    ("horizon, clear", "clear", (0, 0, 90), None),
    ("horizon, rolled 25 deg", "clear", (25, -2, 200), None),
    ("fixed-wing near, 60 m", "clear", (0, 3, 0), ("fixed-wing", 60, 6, 4, 70)),
    ("fixed-wing far, 1.5 km", "clear", (0, 0, 0), ("fixed-wing", 1500, 120, 30, 100)),
    ("fixed-wing below horizon", "hazy", (0, -12, 120), ("fixed-wing", 400, -20, -70, 30)),
    ("low sun, fixed-wing 300 m", "low_sun", (0, 2, 250), ("fixed-wing", 300, -30, 15, 150)),
    ("multirotor near, 8 m", "clear", (0, 0, 30), ("multirotor", 8, 0.5, 0.4, 20)),
    ("multirotor far, 150 m", "hazy", (0, 0, 300), ("multirotor", 150, 10, 3, 0)),
    ("multirotor over clutter", "clear", (0, -20, 60), ("multirotor", 40, 2, -12, 45)),
    ("dusk, multirotor 30 m", "dusk", (0, 4, 280), ("multirotor", 30, -4, 2, 0)),
    ("bird near, 6 m", "clear", (0, 2, 180), ("bird", 6, -0.6, 0.3, 60)),
    ("bird far, 120 m", "clear", (0, 0, 10), ("bird", 120, 8, 2, 90)),
    ("bird over ground, 40 m", "overcast", (0, -14, 90), ("bird", 40, 3, -8, 200)),
    ("hazy horizon", "hazy", (5, 1, 30), None),
]


def render_tile(camera: PinholeCamera, caption, preset, attitude, target, seed) -> np.ndarray:
    renderer = Renderer(camera, RenderConfig(preset=preset), seed=seed)
    roll, pitch, yaw = np.radians(attitude)
    rotation = body_to_world(roll, pitch, yaw) @ camera.config.mount_rotation
    position = np.array([1000.0 * seed, -700.0 * seed, -ALTITUDE])
    intruders = []
    if target is not None:
        kind, ahead, right, up, heading = target
        heading_frame = body_to_world(0.0, 0.0, yaw)
        offset = heading_frame @ np.array([ahead, right, -up])
        attitude_i = body_to_world(0.0, 0.0, yaw + np.radians(heading))
        intruders.append(IntruderPose(position + offset, attitude_i, SHAPES[kind]))
    image, truth = renderer.render(Scene(position, rotation, intruders, time=10.0 * seed))
    tile = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    if truth.visible and truth.pixels < 150:
        x0, y0, x1, y1 = truth.bbox
        cx, cy = (x0 + x1) // 2, (y0 + y1) // 2
        crop = tile[max(cy - 10, 0) : cy + 10, max(cx - 10, 0) : cx + 10]
        inset = cv2.resize(crop, None, fx=4, fy=4, interpolation=cv2.INTER_NEAREST)
        h, w = inset.shape[:2]
        tile[4 : 4 + h, -4 - w : -4] = inset
        cv2.rectangle(tile, (tile.shape[1] - 5 - w, 3), (tile.shape[1] - 4, 4 + h), (255, 255, 255))
    label = f"{caption}  [{preset}]" + (f"  O={truth.pixels}" if target else "")
    draw_caption(tile, label)
    return tile


def draw_caption(tile: np.ndarray, text: str) -> None:
    """White text on a black bar along the tile's bottom edge, in place."""
    cv2.rectangle(tile, (0, tile.shape[0] - 18), (tile.shape[1], tile.shape[0]), (0, 0, 0), -1)
    cv2.putText(
        tile,
        text,
        (4, tile.shape[0] - 5),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.38,
        (255, 255, 255),
        1,
        cv2.LINE_AA,
    )


def write_grid(tiles: list[np.ndarray], columns: int, out: Path) -> None:
    """The tiles (of one size) row by row into a PNG, the last row filled out with black."""
    tiles = tiles + [np.zeros_like(tiles[0])] * (-len(tiles) % columns)
    rows = [np.hstack(tiles[i : i + columns]) for i in range(0, len(tiles), columns)]
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), np.vstack(rows))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/gallery.png"))
    parser.add_argument("--columns", type=int, default=4)
    args = parser.parse_args()
    camera = PinholeCamera(CameraConfig())
    tiles = [render_tile(camera, *spec, seed=i + 1) for i, spec in enumerate(TILES)]
    write_grid(tiles, args.columns, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
