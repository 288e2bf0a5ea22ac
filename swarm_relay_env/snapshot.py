"""What a picture of the arena needs, copied out of an env at one step: :class:`Snapshot`.

The renderer (:mod:`swarm_relay_env.render`) draws a snapshot, never the env itself, so it depends on plain data
only: a snapshot can be taken from a single env (:meth:`SwarmRelayEnv.snapshot`) or from one arena of the batched
env (:meth:`SwarmRelayVectorEnv.snapshot`), stored, pickled and drawn later.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .comms import NetworkState
from .config import RelayConfig

__all__ = ["Snapshot"]


@dataclass(frozen=True)
class Snapshot:
    """One arena at one step (global view, for pictures and analysis; controllers never see it).

    Its arrays are read-only copies: keeping a snapshot does not keep the env's buffers alive, and writing into
    it cannot change the env.
    """

    config: RelayConfig
    step: int
    poses: NDArray[np.float64]
    """(N, 3): x [m], y [m], heading [rad] of every robot."""
    network: NetworkState
    """The radio network after the step (links, routes, the longest home route, connectivity)."""
    first_connection_step: int | None
    distance_m: float
    """Distance travelled by all robots so far."""
    ray_distances: NDArray[np.float64] | None = None
    """(N, 7, rays) hit distance of every IR ray (capped at the IR range), or None if not taken."""
    faults: NDArray[np.int64] | None = None
    """(N,) every robot's fault code (``swarm_relay_env.faults.FAULT_NAMES``), or None (an env without faults)."""
    sink_xy: tuple[float, float] | None = None
    """Where the Sink is (a moving Sink, ``RelayConfig.sink_motion``); None: ``config.sink_xy``."""

    def __post_init__(self) -> None:
        for name in ("poses", "ray_distances"):
            a = getattr(self, name)
            if a is not None:
                a = np.array(a, dtype=np.float64)  # a copy
                a.flags.writeable = False
                object.__setattr__(self, name, a)
        n = self.config.n_robots
        if self.poses.shape != (n, 3):
            raise ValueError(f"Snapshot.poses must have shape ({n}, 3) for {n} robots, got {self.poses.shape}")
        if self.faults is not None:
            f = np.array(self.faults, dtype=np.int64)
            if f.shape != (n,):
                raise ValueError(f"Snapshot.faults must have shape ({n},) for {n} robots, got {f.shape}")
            f.flags.writeable = False
            object.__setattr__(self, "faults", f)
