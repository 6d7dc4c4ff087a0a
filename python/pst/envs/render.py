"""Frames of the PushT world as `(H, W, 3)` uint8 arrays, drawn with numpy alone."""

from __future__ import annotations

import functools

import numpy as np

from pst import _native

# The geometry is the Rust crate's (pst-pusht-sim); pst.envs.pusht imports this module, so
# the numbers are read from the extension here rather than from there.
WORLD_SIZE = _native.PUSHT_WORLD_SIZE
TARGET = _native.PUSHT_TARGET
AGENT_RADIUS = _native.PUSHT_AGENT_RADIUS
KEYPOINT_X, KEYPOINT_Y = _native.PUSHT_KEYPOINT
# The T's rectangles in the body frame (origin at the middle of the bar's outer edge), px.
T_BOXES = _native.PUSHT_T_BOXES
ID_RADII = _native.PUSHT_ID_RADII
OOD_RADII = _native.PUSHT_OOD_RADII
# The farthest point of the T from its keypoint, px, with a margin for the pixels' extent.
T_REACH = _native.PUSHT_T_REACH + 2.0

BACKGROUND = (255, 255, 255)
T_COLOUR = (119, 136, 153)
AGENT_COLOUR = (65, 105, 225)
TARGET_COLOUR = (220, 20, 60)
ID_COLOUR = (255, 190, 190)
OOD_COLOUR = (210, 210, 210)


def draw_frame(obs: np.ndarray, size: int = 512) -> np.ndarray:
    """`(size, size, 3)` uint8 frame of observation `obs (5,)` = agent x, y, keypoint x, y, θ.

    The world's y axis points down the image, as in Chi et al.'s renderer; the ID torus is
    outlined faintly in red and the OOD one in grey, the target is a red cross.
    """
    background, centres, cross = _static_layer(size)
    frame = background.copy()
    ax, ay, kx, ky, theta = (float(v) for v in obs)
    c, s = np.cos(theta), np.sin(theta)

    # Only the pixels near a body are tested: the static layer is cached, so a frame costs
    # a few small windows instead of several full-image passes.
    rows, cols = _window(centres, kx, ky, T_REACH)
    x, y = np.meshgrid(centres[cols], centres[rows])
    dx, dy = x - kx, y - ky
    bx, by = c * dx + s * dy + KEYPOINT_X, -s * dx + c * dy + KEYPOINT_Y
    inside = np.zeros(x.shape, bool)
    for (cx, cy), (hx, hy) in T_BOXES:
        inside |= (np.abs(bx - cx) <= hx) & (np.abs(by - cy) <= hy)
    frame[rows, cols][inside] = T_COLOUR  # basic slices: a view, so this writes the frame

    frame[cross] = TARGET_COLOUR
    rows, cols = _window(centres, ax, ay, AGENT_RADIUS)
    x, y = np.meshgrid(centres[cols], centres[rows])
    frame[rows, cols][np.hypot(x - ax, y - ay) <= AGENT_RADIUS] = AGENT_COLOUR
    return frame


def _window(centres: np.ndarray, x: float, y: float, radius: float) -> tuple[slice, slice]:
    """Row and column slices of the pixels whose centres lie within `radius` of (x, y) in each axis."""
    lo = np.searchsorted(centres, [y - radius, x - radius])
    hi = np.searchsorted(centres, [y + radius, x + radius], side="right")
    return slice(int(lo[0]), int(hi[0])), slice(int(lo[1]), int(hi[1]))


@functools.lru_cache(maxsize=4)
def _static_layer(size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The background with the torus outlines, the pixel centres in px, and the target's cross mask."""
    scale = WORLD_SIZE / size
    centres = (np.arange(size) + 0.5) * scale
    x, y = np.meshgrid(centres, centres)
    frame = np.empty((size, size, 3), np.uint8)
    frame[:] = BACKGROUND
    r = np.hypot(x - TARGET[0], y - TARGET[1])
    line = 1.5 * scale
    for radius in OOD_RADII[1:]:
        frame[np.abs(r - radius) < line] = OOD_COLOUR
    for radius in ID_RADII:
        frame[np.abs(r - radius) < line] = ID_COLOUR
    arm = 12.0 * scale * 512 / size
    cross = ((np.abs(x - TARGET[0]) < line) & (np.abs(y - TARGET[1]) < arm)) | (
        (np.abs(y - TARGET[1]) < line) & (np.abs(x - TARGET[0]) < arm)
    )
    frame.setflags(write=False)
    return frame, centres, cross
