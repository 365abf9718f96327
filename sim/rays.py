"""Wall segments on the floor plane: rays from one point against them, every ray against every
wall at once (the ray casting both the depth camera and the maze camera do, per image column),
and how far a point is from the nearest (what a robot there touches, and a pose's clearance)."""

import numpy as np


def cast(x: float, y: float, angles: np.ndarray, walls: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For rays from (x, y) at `angles` against walls (S, 2, 2): each pair's distance along the ray
    t, where along the wall it lands s (0 at its first end, 1 at its second), and the cross product
    of the ray with the wall, negative where the ray crosses the wall from its left to its right;
    all (len(angles), S). A ray parallel to a wall gives non-finite t and s."""
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)[:, None, :]  # (W, 1, 2)
    p, q = walls[None, :, 0, :], walls[None, :, 1, :]  # (1, S, 2)
    e = q - p
    w = p - np.array([x, y])
    denom = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[..., 1] - w[..., 1] * e[..., 0]) / denom
        s = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / denom
    return t, s, denom


def clearance(walls: np.ndarray, x: float, y: float) -> float:
    """The distance from (x, y) to the nearest wall face."""
    p, q = walls[:, 0], walls[:, 1]
    e = q - p
    t = np.clip(((np.array([x, y]) - p) * e).sum(axis=1) / np.maximum((e * e).sum(axis=1), 1e-12), 0, 1)
    return float(np.linalg.norm(p + t[:, None] * e - (x, y), axis=1).min())
