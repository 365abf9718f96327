"""The maze profile with an event camera, for tests: its world publishes event arrays, and with
two models it runs the event pipeline ("Depth Estimation in Sparse Path Networks")."""

from pathlib import Path

from profiles.loader import PROFILE_DIR


def write_event_profile(folder: Path, stages: tuple[Path, Path] | None = None) -> Path:
    """stages: the depth and the path model; none keeps the maze model, which the world never loads."""
    text = (PROFILE_DIR / "maze.toml").read_text()
    text = text.replace('format = "bgr8"', 'format = "events"')
    text = text.replace('kind = "image"', 'kind = "voxel"').replace('color = "bgr"\nmask_radius_px = 0\n', "bins = 5\n")
    if stages is not None:
        depth, path = stages
        text = text.replace(
            'path = "maze.onnx"',
            f'stages = [{{ name = "depth", path = "{depth}", budget_ms = 3.0 }},'
            f' {{ name = "path", path = "{path}", budget_ms = 2.0 }}]',
        )
    out = folder / "event-test.toml"
    out.write_text(text)
    return out
