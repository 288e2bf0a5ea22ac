"""Lazy pygame-ce renderer: arena, Home/Sink with range circles, links, the longest home route, robots, IR rays.

It draws a :class:`~swarm_relay_env.snapshot.Snapshot` (plain data copied out of an env), never the env itself.
Imported only when an env renders; importing the package never opens a window. ``rgb_array`` draws off-screen.
"""

from __future__ import annotations

import math
import os

import numpy as np
from numpy.typing import NDArray

from .config import IR_DIRECTION_DEG, IR_MOUNT_DEG, RelayConfig
from .snapshot import Snapshot

__all__ = ["Renderer"]

_BG = (250, 250, 247)
_WALL = (60, 60, 60)
_HOME = (40, 150, 60)
_SINK = (200, 60, 40)
_LINK = (170, 170, 190)
_ROUTE = (30, 90, 220)
_ROBOT = (235, 235, 235)
_ROBOT_ON_ROUTE = (150, 190, 255)
_OUTLINE = (30, 30, 30)
_RAY = (255, 140, 0)
_FAILED = (110, 110, 110)


def _import_pygame():
    try:
        import pygame
    except ImportError as exc:  # pragma: no cover - depends on the install
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            'rendering needs pygame-ce: pip install "swarm-relay[render]" (or pip install pygame-ce)'
        ) from exc
    return pygame


class Renderer:
    def __init__(self, cfg: RelayConfig, *, human: bool, pixels_per_m: float | None = None, fps: float = 10) -> None:
        self.cfg = cfg
        self.human = human
        self.fps = fps
        if not human:
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        pygame = _import_pygame()
        self.pg = pygame
        longest = max(cfg.arena_width_m, cfg.arena_height_m)
        self.scale = pixels_per_m if pixels_per_m is not None else 560.0 / longest
        self.margin = 20
        self.width = int(round(cfg.arena_width_m * self.scale)) + 2 * self.margin
        self.height = int(round(cfg.arena_height_m * self.scale)) + 2 * self.margin + 40
        pygame.font.init()
        self.font = pygame.font.Font(None, 16)
        self.big_font = pygame.font.Font(None, 20)
        if human:
            pygame.display.init()
            self.window = pygame.display.set_mode((self.width, self.height))
            pygame.display.set_caption("swarm_relay_v0")
            self.clock = pygame.time.Clock()
        else:
            self.window = None
        self.surface = pygame.Surface((self.width, self.height))

    def to_px(self, x: float, y: float) -> tuple[int, int]:
        cfg = self.cfg
        px = self.margin + (x + cfg.arena_width_m / 2) * self.scale
        py = self.margin + (cfg.arena_height_m / 2 - y) * self.scale
        return int(round(px)), int(round(py))

    def draw(self, snap: Snapshot, *, show_ir: bool = False) -> NDArray[np.uint8] | None:
        """Draw ``snap`` (IR rays too if ``show_ir`` and the snapshot has them): an (H, W, 3) image, or None
        in human mode (shown in the window)."""
        pg = self.pg
        cfg = self.cfg
        if snap.config != cfg:
            raise ValueError("this renderer was made for another config than the snapshot's")
        s = self.surface
        s.fill(_BG)
        poses = snap.poses
        net = snap.network
        n = cfg.n_robots
        r_px = max(2, int(round(cfg.robot_radius_m * self.scale)))
        comm_px = int(round(cfg.comm_range_m * self.scale))
        home = self.to_px(*cfg.home_xy)
        sink = self.to_px(*(snap.sink_xy if snap.sink_xy is not None else cfg.sink_xy))
        arena = pg.Rect(self.margin, self.margin, self.width - 2 * self.margin, self.height - 2 * self.margin - 40)
        for centre, colour in ((home, _HOME), (sink, _SINK)):
            clip = s.get_clip()
            s.set_clip(arena)
            pg.draw.circle(s, tuple(int(c * 0.25 + 255 * 0.75) for c in colour), centre, comm_px)
            pg.draw.circle(s, colour, centre, comm_px, 1)
            s.set_clip(clip)
        pg.draw.rect(s, _WALL, arena, 3)
        wall_px = max(2, int(round(cfg.obstacle_thickness_m * self.scale)))
        for x0, y0, x1, y1 in cfg.obstacles:  # interior walls
            pg.draw.line(s, _WALL, self.to_px(x0, y0), self.to_px(x1, y1), wall_px)
        pts = [self.to_px(poses[i, 0], poses[i, 1]) for i in range(n)]
        adj = net.adj
        for i in range(n):
            for j in range(i + 1, n):
                if adj[i, j]:
                    pg.draw.line(s, _LINK, pts[i], pts[j], 1)
        # the longest home route: Home -> ... -> its last robot
        length = net.length[0]
        if (length >= 0).any():
            best = int(np.argmax(np.where(length >= 0, length, -1)))
            chain = [home] + [pts[k] for k in net.route[0, best, : length[best]].tolist()] + [pts[best]]
            if len(chain) >= 2:
                pg.draw.lines(s, _ROUTE, False, chain, 4)
        if show_ir and snap.ray_distances is not None:
            rays = snap.ray_distances
            offs = np.deg2rad((np.arange(cfg.ir_rays_per_sensor) - (cfg.ir_rays_per_sensor - 1) / 2)
                              * cfg.ir_ray_spacing_deg)
            for i in range(n):
                x, y, h = poses[i]
                for k, (ma, da) in enumerate(zip(IR_MOUNT_DEG, IR_DIRECTION_DEG)):
                    ox = x + cfg.robot_radius_m * math.cos(h + math.radians(ma))
                    oy = y + cfg.robot_radius_m * math.sin(h + math.radians(ma))
                    for q, o in enumerate(offs):
                        a = h + math.radians(da) + o
                        d = rays[i, k, q]
                        hit = d < cfg.ir_range_m
                        end = (ox + d * math.cos(a), oy + d * math.sin(a))
                        pg.draw.line(s, _RAY if hit else (235, 215, 180), self.to_px(ox, oy), self.to_px(*end), 1)
        on_route = net.on_longest[0]
        faults = snap.faults
        for i in range(n):
            x, y, h = poses[i]
            colour = _ROBOT_ON_ROUTE if on_route[i] else _ROBOT
            failed = faults is not None and faults[i] != 0
            if failed:  # swarm_relay_env.faults: a failed robot / radio / wheel, dark with a red cross
                colour = _FAILED
            pg.draw.circle(s, colour, pts[i], r_px)
            pg.draw.circle(s, _OUTLINE, pts[i], r_px, 1)
            if failed:
                d = max(1, int(r_px * 0.6))
                cx, cy = pts[i]
                pg.draw.line(s, _SINK, (cx - d, cy - d), (cx + d, cy + d), 2)
                pg.draw.line(s, _SINK, (cx - d, cy + d), (cx + d, cy - d), 2)
            tip = self.to_px(x + cfg.robot_radius_m * math.cos(h), y + cfg.robot_radius_m * math.sin(h))
            pg.draw.line(s, _OUTLINE, pts[i], tip, 2)
            label = self.font.render(str(i), True, _OUTLINE)
            s.blit(label, label.get_rect(center=(pts[i][0], pts[i][1] - r_px - 6)))
        for centre, colour, name in ((home, _HOME, "Home"), (sink, _SINK, "Sink")):
            pg.draw.circle(s, colour, centre, 7)
            label = self.big_font.render(name, True, colour)
            dx = 28 if centre[0] < self.width / 2 else -28
            dy = -14 if centre[1] > self.height / 2 else 14
            s.blit(label, label.get_rect(center=(centre[0] + dx, centre[1] + dy)))
        status = "CONNECTED" if net.connected else "not connected"
        first = snap.first_connection_step
        line1 = f"{cfg.arena_name}  N={n}  step {snap.step}  {status}"
        line2 = (f"first at step {first}, " if first is not None else "") + f"travelled {snap.distance_m:.0f} m"
        if faults is not None and faults.any():
            line2 += f", {int(np.count_nonzero(faults))} failed"
        s.blit(self.big_font.render(line1, True, _OUTLINE), (self.margin, self.height - 38))
        s.blit(self.font.render(line2, True, _OUTLINE), (self.margin, self.height - 18))
        if self.human:
            assert self.window is not None
            self.window.blit(s, (0, 0))
            pg.event.pump()
            pg.display.flip()
            self.clock.tick(self.fps)
            return None
        return np.transpose(pg.surfarray.array3d(s), (1, 0, 2)).copy()

    def close(self) -> None:
        if self.human:
            self.pg.display.quit()
