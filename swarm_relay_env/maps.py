"""Arenas from small text map files: the arena's size, its interior walls and the placement square.

Format (docs/scenarios.md, "Map files"): one statement per line, ``#`` starts a comment, blank lines are
ignored, numbers in metres. Coordinates are measured from the **Home corner** (x to the right, y up, 0 <= x <= W,
0 <= y <= H); Home is the corner (0, 0) and Sink the opposite corner (W, H), as in every arena of the env.

``arena W H``
    the size (exactly once, before any wall);
``wall X0 Y0 X1 Y1``
    an interior wall from (X0, Y0) to (X1, Y1);
``rect X0 Y0 X1 Y1``
    the four sides of the rectangle with corners (X0, Y0) and (X1, Y1);
``thickness T``
    the walls' thickness (``RelayConfig.obstacle_thickness_m``; default 0.04);
``placement OFFSET SPAN``
    the robots' starting square (``placement_offset_m``, ``placement_span_m``; default the paper's).

A map becomes RelayConfig overrides (:func:`load_map`; ``make_config(map=...)`` and
``swarm_relay_v0.parallel_env(map=...)`` take a shipped map's name or a file's path). Any error names the file
and the line (:class:`MapError`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from .obstacles import rectangle

__all__ = ["MAPS_DIR", "MapError", "load_map", "map_names", "parse_map"]

#: The shipped maps (``<name>.map``).
MAPS_DIR = Path(__file__).with_name("maps")


class MapError(ValueError):
    """A map file that cannot be read: the message names the file and the line."""


def map_names() -> list[str]:
    """The names of the shipped maps."""
    return sorted(p.stem for p in MAPS_DIR.glob("*.map"))


def _numbers(where: str, words: list[str], count: int) -> list[float]:
    if len(words) != count + 1:
        raise MapError(f"{where}: '{words[0]}' takes {count} numbers, got {len(words) - 1}: {' '.join(words)!r}")
    try:
        vals = [float(w) for w in words[1:]]
    except ValueError:
        raise MapError(f"{where}: '{words[0]}' takes {count} numbers, got {' '.join(words[1:])!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise MapError(f"{where}: the numbers must be finite, got {' '.join(words[1:])!r}")
    return vals


def parse_map(text: str, source: str = "<map>") -> dict[str, Any]:
    """The RelayConfig overrides of a map's ``text`` (``source`` names it in errors)."""
    size: tuple[float, float] | None = None
    walls: list[tuple[float, float, float, float]] = []
    out: dict[str, Any] = {}
    for no, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        where = f"{source}, line {no}"
        words = line.split()
        key = words[0].lower()
        if key == "arena":
            if size is not None:
                raise MapError(f"{where}: 'arena' given twice")
            w, h = _numbers(where, words, 2)
            if not (0.5 <= w <= 100.0 and 0.5 <= h <= 100.0):
                raise MapError(f"{where}: the arena must be 0.5 to 100 m on each side, got {w:g} x {h:g}")
            size = (w, h)
            continue
        if key in ("wall", "rect"):
            if size is None:
                raise MapError(f"{where}: '{key}' before 'arena W H' (the size comes first)")
            x0, y0, x1, y1 = _numbers(where, words, 4)
            w, h = size
            for x, y in ((x0, y0), (x1, y1)):
                if not (-1e-9 <= x <= w + 1e-9 and -1e-9 <= y <= h + 1e-9):
                    raise MapError(f"{where}: the point ({x:g}, {y:g}) is outside the {w:g} x {h:g} arena "
                                   f"(0 <= x <= {w:g}, 0 <= y <= {h:g}, from the Home corner)")
            if key == "wall":
                if math.hypot(x1 - x0, y1 - y0) < 1e-6:
                    raise MapError(f"{where}: a wall needs two distinct end points")
                segs = [(x0, y0, x1, y1)]
            else:
                if abs(x1 - x0) < 1e-6 or abs(y1 - y0) < 1e-6:
                    raise MapError(f"{where}: a rectangle needs a width and a height")
                segs = list(rectangle(x0, y0, x1, y1))
            walls.extend((a - w / 2, b - h / 2, c - w / 2, d - h / 2) for a, b, c, d in segs)
            continue
        if key == "thickness":
            (t,) = _numbers(where, words, 1)
            out["obstacle_thickness_m"] = t
            continue
        if key == "placement":
            out["placement_offset_m"], out["placement_span_m"] = _numbers(where, words, 2)
            continue
        raise MapError(f"{where}: unknown statement {words[0]!r} (allowed: arena, wall, rect, thickness, "
                       "placement; '#' starts a comment)")
    if size is None:
        raise MapError(f"{source}: no 'arena W H' line")
    return {"arena_width_m": size[0], "arena_height_m": size[1], "obstacles": tuple(walls), **out}


def load_map(map_: str | Path) -> dict[str, Any]:
    """The overrides of a shipped map (by name) or of a map file (by path)."""
    if isinstance(map_, str) and map_ in map_names():
        path = MAPS_DIR / f"{map_}.map"
    else:
        path = Path(map_)
        if not path.is_file():
            raise MapError(f"map={str(map_)!r} is neither a shipped map ({', '.join(map_names())}) nor a file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise MapError(f"{path}: cannot read the map file ({exc})") from exc
    return parse_map(text, str(path))

