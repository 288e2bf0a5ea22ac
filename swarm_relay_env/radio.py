"""Radio models (``RelayConfig.radio_model``) and route-message loss (``RelayConfig.route_loss``).

``radio_model="disc"`` (default, the paper's): two radios are linked when their distance is at most
``comm_range_m``, always.

``radio_model="log-distance"``: the received power of a link of length d is

    P(d) = P0 - 10 n log10(d / d0) + X   [dBm]

with ``P0 = radio_p0_dbm`` the power received at the reference distance ``d0 = radio_reference_distance_m``,
``n = radio_path_loss_exponent`` and X the link's log-normal shadowing (dB). The link exists in a step when
``P(d) >= radio_threshold_dbm``. With ``radio_threshold_dbm=None`` (default) the threshold is
``P0 - 10 n log10(comm_range_m / d0)``: a link without shadowing (X = 0, the median) reaches exactly
``comm_range_m``, so the median range is the disc model's range; with shadowing of sd sigma a link of length d
exists with probability ``Phi((P0 - 10 n log10(d / d0) - threshold) / sigma)``, i.e. 50 % at ``comm_range_m``,
and the range of one link is ``comm_range_m * 10^(X / (10 n))`` (sigma = 4 dB, n = 2.5: from 0.48 to 2.1 times
the range at -+2 sd).

Shadowing is one value per unordered pair of radios (the N robots, Home = index N, Sink = index N + 1; the same
value for both directions), correlated in time as an AR(1) process:

    X_0 ~ N(0, sigma^2),   X_t = rho X_{t-1} + sqrt(1 - rho^2) sigma z_t,   z_t ~ N(0, 1)

(``sigma = radio_shadowing_sd_db``, ``rho = radio_shadowing_corr`` per control step), which keeps X stationary
with sd sigma and gives a correlation time of about ``-1 / ln(rho)`` steps (rho = 0.95: about 20 steps, 2 s).
Links therefore fade in and out near the median range. Stations' links use the same model. The draws come from
the arena's own radio generator (spawned from the episode's seed sequence; never global state): at the reset
X_0 for every pair (``triu_indices(N + 2, 1)`` order), then one z per pair per step, before the step's network.

``route_loss``: each step, each robot receives each neighbour's route message (its home and sink routes of the
step before, see swarm_relay_env.comms) with probability ``1 - route_loss``, independently per ordered pair; a
robot builds its routes only from the messages it received, so routes fade and reappear even on a fixed graph.
Station beacons (being in range of Home or Sink) are not lost. Drawn from the same radio generator, one
uniform per ordered pair (an N x N matrix, row i the receiver) per step. With ``routing="exact"`` (a global
BFS, no messages) route loss is refused by the config.

Connectivity (Home and Sink connected through the graph) is a property of the links, not of the messages: route
loss changes what robots know (their observations, the longest route, the optimal-range flags), not when the
task counts as connected.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["RadioChannel", "link_exists", "pair_index", "received_power_dbm", "shadow_matrix", "threshold_dbm"]


def received_power_dbm(d_m: ArrayLike, *, p0_dbm: float, exponent: float, d0_m: float,
                       shadow_db: ArrayLike = 0.0) -> NDArray[np.float64]:
    """P(d) = P0 - 10 n log10(d / d0) + X, elementwise (dBm; +inf at d = 0)."""
    d = np.asarray(d_m, dtype=np.float64)
    with np.errstate(divide="ignore"):
        return p0_dbm - 10.0 * exponent * np.log10(d / d0_m) + np.asarray(shadow_db, dtype=np.float64)


def threshold_dbm(cfg: Any) -> float:
    """The reception threshold of ``cfg``: ``radio_threshold_dbm``, or (None) the one whose median range is
    ``comm_range_m``: ``P0 - 10 n log10(comm_range_m / d0)``."""
    if cfg.radio_threshold_dbm is not None:
        return float(cfg.radio_threshold_dbm)
    return float(cfg.radio_p0_dbm - 10.0 * cfg.radio_path_loss_exponent
                 * math.log10(cfg.comm_range_m / cfg.radio_reference_distance_m))


def link_exists(d_m: ArrayLike, cfg: Any, shadow_db: ArrayLike = 0.0) -> NDArray[np.bool_]:
    """Whether links of length ``d_m`` with shadowing ``shadow_db`` exist under ``cfg``'s log-distance model."""
    p = received_power_dbm(d_m, p0_dbm=cfg.radio_p0_dbm, exponent=cfg.radio_path_loss_exponent,
                           d0_m=cfg.radio_reference_distance_m, shadow_db=shadow_db)
    return p >= threshold_dbm(cfg)


def kernel_params(cfg: Any) -> NDArray[np.float64]:
    """``[p0, exponent, d0, threshold]`` as the compiled network takes them."""
    return np.array([cfg.radio_p0_dbm, cfg.radio_path_loss_exponent, cfg.radio_reference_distance_m,
                     threshold_dbm(cfg)], dtype=np.float64)


def pair_index(i: int, j: int, m: int) -> int:
    """Index of the unordered pair {i, j} (i != j) of ``m`` radios in the flat shadowing vector (the order of
    ``triu_indices(m, 1)``)."""
    if i > j:
        i, j = j, i
    return i * (2 * m - i - 1) // 2 + (j - i - 1)


def shadow_matrix(x: NDArray[np.float64], m: int) -> NDArray[np.float64]:
    """The flat shadowing vector as a symmetric (m, m) matrix (0 on the diagonal)."""
    out = np.zeros((m, m))
    iu = np.triu_indices(m, 1)
    out[iu] = x
    out[iu[1], iu[0]] = x
    return out


class RadioChannel:
    """The Python side of the radio model and the route loss: the draws of each step, written into the compiled
    step's buffers before the call: ``shadow`` (B, M) dB, one value per unordered pair of the N + 2 radios in
    ``triu_indices(N + 2, 1)`` order (:func:`pair_index`), and ``lost`` (B, N, N)."""

    def __init__(self, cfg: Any, n: int) -> None:
        self.shadowing = cfg.radio_model == "log-distance"
        self.sigma = float(cfg.radio_shadowing_sd_db)
        self.rho = float(cfg.radio_shadowing_corr)
        self.innov = math.sqrt(max(0.0, 1.0 - self.rho * self.rho)) * self.sigma
        self.route_loss = float(cfg.route_loss)
        self.n = n
        self.m = (n + 2) * (n + 1) // 2

    def reset(self, b: int, rng: np.random.Generator, shadow: NDArray[np.float64],
              lost: NDArray[np.bool_]) -> None:
        """Arena b's first shadowing (stationary: sd sigma) and no lost messages for the reset's sensing."""
        if self.shadowing:
            shadow[b] = rng.standard_normal(self.m) * self.sigma
        if lost.shape[1]:
            lost[b] = False

    def step(self, b: int, rng: np.random.Generator, shadow: NDArray[np.float64], lost: NDArray[np.bool_]) -> None:
        """Arena b's draws for its coming step: the AR(1) update of every pair's shadowing, then the lost route
        messages."""
        if self.shadowing:
            x = shadow[b]
            z = rng.standard_normal(self.m)
            z *= self.innov
            x *= self.rho
            x += z  # rho x + (sqrt(1 - rho^2) sigma) z, each product rounded as written
        if self.route_loss > 0.0:
            np.less(rng.random((self.n, self.n)), self.route_loss, out=lost[b])
