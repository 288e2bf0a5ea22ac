"""The streaming GIF writer of ``swarm-relay run --video``: frame by frame, changed rectangles, per-frame palettes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from swarm_relay.video import VideoError, open_video


def _frames() -> list[np.ndarray]:
    """Few colours (so that quantising is exact): a moving square, a colour only in later frames, a still frame."""
    out = []
    for k in range(6):
        f = np.full((40, 50, 3), (240, 240, 230), np.uint8)
        f[5 + k:15 + k, 3 * k:10 + 3 * k] = (200, 30, 30)
        if k >= 3:
            f[30:35, 40:48] = (20, 160, 60)  # appears later: needs the frame's own palette
        out.append(f)
    out.append(out[-1].copy())  # nothing changed
    out.append(np.dstack([out[0], np.full((40, 50), 255, np.uint8)]))  # RGBA: alpha dropped
    return out


def test_gif_frames_decode_to_what_was_written(tmp_path: Path) -> None:
    import imageio.v3 as iio

    frames = _frames()
    w = open_video(tmp_path / "sub" / "v.gif", fps=10)  # parent directories are created
    for f in frames:
        w.append(f)
    w.close()
    w.close()  # closing twice is harmless
    assert w.frames == len(frames)
    decoded = iio.imread(tmp_path / "sub" / "v.gif", index=None)
    assert decoded.shape == (len(frames), 40, 50, 3)
    for got, want in zip(decoded, frames):
        np.testing.assert_array_equal(got, want[..., :3])
    from PIL import Image

    with Image.open(tmp_path / "sub" / "v.gif") as im:
        assert im.info["loop"] == 0 and im.info["duration"] == 100


def test_gif_writer_refuses_bad_frames_and_paths(tmp_path: Path) -> None:
    w = open_video(tmp_path / "v.gif")
    w.append(np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(ValueError, match="one size"):
        w.append(np.zeros((5, 4, 3), np.uint8))
    with pytest.raises(ValueError, match=r"\(H, W, 3 or 4\)"):
        w.append(np.zeros((4, 4), np.uint8))
    w.discard()
    assert not (tmp_path / "v.gif").exists()
    with pytest.raises(VideoError, match="must end in .gif or .mp4"):
        open_video(tmp_path / "v.avi")
    (tmp_path / "d.gif").mkdir()
    with pytest.raises(IsADirectoryError):
        open_video(tmp_path / "d.gif")
