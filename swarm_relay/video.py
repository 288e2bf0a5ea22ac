"""Episode videos written frame by frame (``swarm-relay run --video``): memory stays at one frame, not one episode.

* ``.gif``: Pillow's GIF encoder, one frame at a time (the header from the first frame, then each frame as the
  rectangle that changed since the previous one, with its own adaptive 256-colour palette, then the trailer). A
  10,000-step episode at one frame per 10 steps no longer holds 1,000 RGB frames before writing (imageio's GIF
  writer keeps every frame until it closes); only the previous frame is kept, to find what changed.
* ``.mp4``: imageio-ffmpeg's writer, which pipes each frame to an ffmpeg process.

:func:`open_video` opens (creates) the file at once, so an unwritable path fails before the episode runs.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

__all__ = ["VIDEO_SUFFIXES", "VideoError", "VideoWriter", "open_video"]

VIDEO_SUFFIXES = (".gif", ".mp4")


class VideoError(Exception):
    """A video that cannot be written (the message says why and what to install or change)."""


class VideoWriter:
    """``append(frame)`` for each ``(H, W, 3 or 4)`` uint8 frame, then ``close()``; ``frames`` counts them."""

    def __init__(self, path: Path, fps: float) -> None:
        self.path = path
        self.fps = fps
        self.frames = 0

    def append(self, frame: Any) -> None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def discard(self) -> None:
        """Close without finishing and remove the partial file (best effort: never raises)."""
        try:
            self.close()
        except Exception:  # noqa: BLE001, S110 - the file is being thrown away
            pass
        try:
            self.path.unlink()
        except OSError:
            pass


class _GifWriter(VideoWriter):
    def __init__(self, path: Path, fps: float) -> None:
        super().__init__(path, fps)
        from PIL import GifImagePlugin, Image

        self._gif = GifImagePlugin
        self._image = Image
        self._fh: BinaryIO | None = open(path, "wb")  # noqa: SIM115 - closed in close()
        self._duration_ms = max(10, round(1000 / fps))
        self._previous: np.ndarray | None = None

    def append(self, frame: Any) -> None:
        if self._fh is None:
            raise ValueError("the video is closed")
        rgb = np.ascontiguousarray(np.asarray(frame, dtype=np.uint8)[..., :3])
        if rgb.ndim != 3 or rgb.shape[0] < 1 or rgb.shape[1] < 1:
            raise ValueError(f"a video frame must be an (H, W, 3 or 4) array, got shape {np.shape(frame)}")
        prev = self._previous
        if prev is not None and prev.shape != rgb.shape:
            raise ValueError(f"all frames of a video must have one size: {prev.shape} then {rgb.shape}")
        if prev is None:
            y0, y1, x0, x1 = 0, rgb.shape[0], 0, rgb.shape[1]
        else:  # only the rectangle that changed, drawn over the previous frame (disposal 1: keep it)
            rows = np.flatnonzero(np.any(prev != rgb, axis=(1, 2)))
            cols = np.flatnonzero(np.any(prev != rgb, axis=(0, 2)))
            if rows.size == 0:
                y0, y1, x0, x1 = 0, 1, 0, 1  # nothing changed: one unchanged pixel carries the frame's duration
            else:
                y0, y1, x0, x1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
        im = self._image.fromarray(rgb[y0:y1, x0:x1]).quantize(colors=256)
        if prev is None:
            header, _ = self._gif.getheader(im, info={"loop": 0, "duration": self._duration_ms})
            for chunk in header:
                self._fh.write(chunk)
        # every frame carries its own palette (frames quantised one by one have different ones)
        for chunk in self._gif.getdata(im, offset=(x0, y0), duration=self._duration_ms, disposal=1,
                                       include_color_table=True):
            self._fh.write(chunk)
        self._previous = rgb
        self.frames += 1

    def close(self) -> None:
        if self._fh is None:
            return
        fh, self._fh = self._fh, None
        try:
            if self.frames:
                fh.write(b";")  # GIF trailer
            fh.flush()
            os.fsync(fh.fileno())
        finally:
            fh.close()


class _Mp4Writer(VideoWriter):
    def __init__(self, path: Path, fps: float) -> None:
        super().__init__(path, fps)
        import imageio.v2 as iio2

        path.touch()  # fail now if the path cannot be written; ffmpeg rewrites the file
        self._writer: Any = iio2.get_writer(path, format="FFMPEG", mode="I", fps=fps, macro_block_size=1)

    def append(self, frame: Any) -> None:
        self._writer.append_data(np.asarray(frame, dtype=np.uint8)[..., :3])
        self.frames += 1

    def close(self) -> None:
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.close()


def open_video(path: str | os.PathLike[str], *, fps: float = 10.0) -> VideoWriter:
    """A streaming writer for ``path`` (.gif or .mp4), created now (parent directories too).

    Raises:
        VideoError: an unknown suffix, or a missing optional dependency (the message names the package).
        OSError: the file cannot be created (read-only directory, a file where a directory should be, ...).
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise VideoError(f"a video must end in .gif or .mp4, got {p.name!r}")
    if suffix == ".gif" and importlib.util.find_spec("PIL") is None:
        raise VideoError('writing .gif needs Pillow: pip install "swarm-relay[render]" (or pip install pillow)')
    if suffix == ".mp4" and (importlib.util.find_spec("imageio") is None
                             or importlib.util.find_spec("imageio_ffmpeg") is None):
        raise VideoError("writing .mp4 needs imageio and imageio-ffmpeg: pip install imageio imageio-ffmpeg "
                         "(or save a .gif)")
    if p.is_dir():
        raise IsADirectoryError(21, "Is a directory (give a file name ending in .gif or .mp4)", str(p))
    p.parent.mkdir(parents=True, exist_ok=True)
    return _GifWriter(p, fps) if suffix == ".gif" else _Mp4Writer(p, fps)
