"""The phenotype: a genome compiled once into arrays and stepped once per control cycle
(docs/odneat_algorithm.md §3).

Every hidden and output node computes ``sigmoid(slope * (bias + sum_k w_k * value_k))`` with the steepened
sigmoid ``1 / (1 + exp(-slope * x))`` (slope 4.9, NEAT's) and the node's fixed bias (+1). Input nodes hold the
sensor values. Update order: each node's depth is its shortest distance (in enabled links) to an output, found
by a breadth-first search backwards from the outputs (outputs have depth 0). Inputs come first, then hidden
nodes that reach no output, then hidden nodes from the deepest to the shallowest, then the outputs; ties go by
node id. Nodes are updated in place in that order, so a link whose source is updated earlier in the cycle
carries this cycle's value and any other link (a self-loop, a link backwards in the order) carries last
cycle's value: that is how recurrent links work. Activations persist between cycles and are reset to 0 when a
controller is installed.

:class:`NetworkBank` holds many compiled networks padded into shared arrays and evaluates all of them in one
numba-compiled call; :class:`Network` is a one-network convenience around it.
"""

from __future__ import annotations

import math
import numbers
from collections import deque
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from odneat.config import OdneatConfig
from odneat.genome import Genome
from odneat.numba_cache import compile_on_fresh_stack as _compile_on_fresh_stack

__all__ = [
    "REFERENCE_WHEEL_GAIN",
    "REFERENCE_WHEEL_LIMIT_MPS",
    "REFERENCE_WHEEL_OFFSET",
    "CompiledNetwork",
    "Network",
    "NetworkBank",
    "compile_genome",
    "outputs_to_wheel_speeds",
]

# the reference's double mapping: v = 0.8 o - 0.6 m/s, clamped to +-0.2 m/s (docs/task.md §4)
REFERENCE_WHEEL_GAIN = 0.8
REFERENCE_WHEEL_OFFSET = -0.6
REFERENCE_WHEEL_LIMIT_MPS = 0.2


@dataclass(frozen=True)
class CompiledNetwork:
    """A genome's network as flat arrays (slots: inputs ``0..I-1``, outputs ``I..I+O-1``, then hidden).

    ``order[e]`` is the slot of the ``e``-th updated node, ``bias[e]`` its bias, and its incoming links are
    ``src[ptr[e]:ptr[e+1]]`` / ``weight[ptr[e]:ptr[e+1]]`` (source slots and weights, in innovation order).
    ``node_ids[slot]`` maps slots back to node ids; ``recurrent`` lists the innovations of the links that
    carry last cycle's value.
    """

    n_inputs: int
    n_outputs: int
    node_ids: tuple[int, ...]
    order: NDArray[np.int64]
    bias: NDArray[np.float64]
    ptr: NDArray[np.int64]
    src: NDArray[np.int64]
    weight: NDArray[np.float64]
    depth: dict[int, float]
    recurrent: frozenset[int]

    @property
    def n_slots(self) -> int:
        """Number of nodes."""
        return len(self.node_ids)

    @property
    def n_eval(self) -> int:
        """Number of nodes updated per cycle (all but the inputs)."""
        return int(self.order.shape[0])

    @property
    def n_links(self) -> int:
        """Number of enabled links."""
        return int(self.src.shape[0])

    @property
    def evaluation_order(self) -> tuple[int, ...]:
        """Node ids of the updated nodes in update order."""
        return tuple(self.node_ids[s] for s in self.order)


def compile_genome(genome: Genome) -> CompiledNetwork:
    """Compile ``genome`` into a :class:`CompiledNetwork` (cached on the genome; genomes are immutable)."""
    cached: CompiledNetwork | None = genome._cache.get("network")
    if cached is not None:
        return cached
    in_ids, out_ids, hid_ids = genome.input_ids, genome.output_ids, genome.hidden_ids
    node_ids = in_ids + out_ids + hid_ids
    slot = {nid: k for k, nid in enumerate(node_ids)}
    bias_of = {n.id: n.bias for n in genome.nodes}
    links = [lk for lk in genome.links if lk.enabled]
    incoming: dict[int, list[int]] = {nid: [] for nid in node_ids}
    for lk in links:
        incoming[lk.to_id].append(lk.from_id)
    # breadth-first search backwards from the outputs: depth = shortest path to an output
    depth: dict[int, float] = {nid: 0.0 for nid in out_ids}
    queue = deque(out_ids)
    while queue:
        nid = queue.popleft()
        for src_id in incoming[nid]:
            if src_id not in depth:
                depth[src_id] = depth[nid] + 1.0
                queue.append(src_id)
    inf = float("inf")
    for nid in in_ids:
        depth[nid] = inf
    unreached = float(len(node_ids) + 1)  # "infinity - 1": after the inputs, before every reached hidden node
    for nid in hid_ids:
        depth.setdefault(nid, unreached)
    eval_ids = sorted(out_ids + hid_ids, key=lambda nid: (-depth[nid], nid))
    position = {nid: k for k, nid in enumerate(eval_ids)}
    by_target: dict[int, list[tuple[int, float, int]]] = {nid: [] for nid in eval_ids}
    for lk in links:
        by_target[lk.to_id].append((slot[lk.from_id], lk.weight, lk.innovation))
    recurrent = frozenset(
        lk.innovation for lk in links if lk.from_id in position and position[lk.from_id] >= position[lk.to_id]
    )
    ptr = [0]
    src: list[int] = []
    weight: list[float] = []
    for nid in eval_ids:
        for s, w, _ in by_target[nid]:
            src.append(s)
            weight.append(w)
        ptr.append(len(src))
    # read-only: the network is cached on the (shared, immutable) genome and copied into every bank that installs it
    net = CompiledNetwork(
        n_inputs=len(in_ids),
        n_outputs=len(out_ids),
        node_ids=node_ids,
        order=_frozen(np.array([slot[nid] for nid in eval_ids], dtype=np.int64)),
        bias=_frozen(np.array([bias_of[nid] for nid in eval_ids], dtype=np.float64)),
        ptr=_frozen(np.array(ptr, dtype=np.int64)),
        src=_frozen(np.array(src, dtype=np.int64)),
        weight=_frozen(np.array(weight, dtype=np.float64)),
        depth=depth,
        recurrent=recurrent,
    )
    genome._cache["network"] = net
    return net


def _frozen(a: NDArray[Any]) -> NDArray[Any]:
    """``a`` made read-only (its own data: nothing else can write it)."""
    a.flags.writeable = False
    return a


def _read_only(a: NDArray[Any]) -> NDArray[Any]:
    """A read-only view of ``a``."""
    v = a.view()
    v.flags.writeable = False
    return v


@numba.njit(cache=True)
def _forward(
    x: np.ndarray,
    out: np.ndarray,
    act: np.ndarray,
    order: np.ndarray,
    bias: np.ndarray,
    ptr: np.ndarray,
    src: np.ndarray,
    weight: np.ndarray,
    n_eval: np.ndarray,
    lo: int,
    slope: float,
) -> None:  # pragma: no cover - compiled
    n_rows = x.shape[0]
    n_in = x.shape[1]
    n_out = out.shape[1]
    for r in range(n_rows):
        k = lo + r
        for i in range(n_in):
            act[k, i] = x[r, i]
        for e in range(n_eval[k]):
            s = bias[k, e]
            for m in range(ptr[k, e], ptr[k, e + 1]):
                s += weight[k, m] * act[k, src[k, m]]
            act[k, order[k, e]] = 1.0 / (1.0 + np.exp(-slope * s))
        for j in range(n_out):
            out[r, j] = act[k, n_in + j]


@numba.njit(cache=True)
def _check_bank_rows(who, lo, x, out, act, order, bias, ptr, src, weight, n_eval):  # pragma: no cover - compiled
    """Raise ValueError (message from ``who``, a constant: the caller's name) unless :func:`_forward` can step rows
    ``lo .. lo + X - 1`` (X = ``x.shape[0]``) on ``x`` into ``out``: those rows exist in ``act`` and the bank's
    arrays, ``act`` has a column per input and output, and for each row ``n_eval`` is in [0, columns of ``order``,
    ``bias``, ``ptr`` - 1], the pointers ``ptr[k, :n_eval[k] + 1]`` in [0, columns of ``src`` and ``weight``] and the
    node indices they reach (``order[k, :n_eval[k]]``, ``src[k, ptr...]``) columns of ``act``, and every input
    ``x`` is finite. One pass over the inputs and the networks' index arrays, about the cost of a step: the
    bank's arrays are public attributes, and :func:`odneat.kernels.quiet_cycle` takes them as arguments."""
    x_n = x.shape[0]
    n_nodes = act.shape[1]
    if lo < 0 or out.shape[0] < x_n or act.shape[0] < lo + x_n or order.shape[0] < lo + x_n \
            or bias.shape[0] < lo + x_n or ptr.shape[0] < lo + x_n or src.shape[0] < lo + x_n \
            or weight.shape[0] < lo + x_n or n_eval.shape[0] < lo + x_n or n_nodes < x.shape[1] + out.shape[1]:
        raise ValueError(who + ": out and the bank's arrays must have a row per row of x (from lo on), its "
                         "activations a column per input and output")
    for k in range(x_n):
        for c in range(x.shape[1]):
            if not math.isfinite(x[k, c]):
                raise ValueError(who + ": every input must be finite (a NaN or infinity would stay in a recurrent "
                                 "network's activations)")
    for k in range(lo, lo + x_n):
        ne = n_eval[k]
        if ne < 0 or ne > order.shape[1] or ne > bias.shape[1] or ne >= ptr.shape[1]:
            raise ValueError(who + ": every n_eval[k] must be in [0, columns of order, bias and ptr - 1]")
        for e in range(ne + 1):
            if ptr[k, e] < 0 or ptr[k, e] > src.shape[1] or ptr[k, e] > weight.shape[1]:
                raise ValueError(who + ": the pointers ptr[k, :n_eval[k] + 1] must be in [0, columns of src and "
                                 "weight]")
        for e in range(ne):
            if order[k, e] < 0 or order[k, e] >= n_nodes:
                raise ValueError(who + ": every order[k, e] (e < n_eval[k]) must be a column of the activations")
            for m in range(ptr[k, e], ptr[k, e + 1]):
                if src[k, m] < 0 or src[k, m] >= n_nodes:
                    raise ValueError(who + ": every src[k, m] a row's pointers reach must be a column of the "
                                     "activations")


@numba.njit(cache=True)
def _forward_checked(x, out, act, order, bias, ptr, src, weight, n_eval, lo, slope):  # pragma: no cover - compiled
    """:func:`_forward` after :func:`_check_bank_rows` (else ValueError, nothing written)."""
    _check_bank_rows("NetworkBank.forward", lo, x, out, act, order, bias, ptr, src, weight, n_eval)
    _forward(x, out, act, order, bias, ptr, src, weight, n_eval, lo, slope)


class NetworkBank:
    """Compiled networks of many robots padded into shared arrays, evaluated in one numba call.

    A row is repacked only when :meth:`install` puts a new network in it (this also resets its activations);
    the arrays grow when a network does not fit.
    """

    def __init__(self, n_rows: int, n_inputs: int, n_outputs: int, slope: float) -> None:
        if n_rows < 1:
            raise ValueError(f"n_rows must be >= 1, got {n_rows!r}")
        self.n_rows = n_rows
        self.n_inputs = n_inputs
        self.n_outputs = n_outputs
        self.slope = float(slope)
        self._allocate(n_inputs + n_outputs + 4, n_outputs + 4, n_inputs * n_outputs + 8)
        self.networks: list[CompiledNetwork | None] = [None] * n_rows

    def _allocate(self, slots: int, evals: int, links: int) -> None:
        n = self.n_rows
        #: counts the allocations: a cached tuple of these arrays is stale once it changes
        self.generation = getattr(self, "generation", -1) + 1
        self.act = np.zeros((n, slots), dtype=np.float64)
        self.order = np.zeros((n, evals), dtype=np.int64)
        self.bias = np.zeros((n, evals), dtype=np.float64)
        self.ptr = np.zeros((n, evals + 1), dtype=np.int64)
        self.src = np.zeros((n, links), dtype=np.int64)
        self.weight = np.zeros((n, links), dtype=np.float64)
        self.n_eval = np.zeros(n, dtype=np.int64)
        self._views()

    def _views(self) -> None:
        # what _forward only reads, as read-only views: the argument types of odneat.kernels.quiet_cycle's call,
        # so that one compiled version of _forward serves both
        self._read_views = tuple(_read_only(a) for a in (self.order, self.bias, self.ptr, self.src, self.weight,
                                                         self.n_eval))

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["_read_views"]  # views of the arrays: a pickled copy would not follow them
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._views()

    def _grow(self, net: CompiledNetwork) -> None:
        slots = max(self.act.shape[1], 2 * net.n_slots)
        evals = max(self.order.shape[1], 2 * net.n_eval)
        links = max(self.src.shape[1], 2 * net.n_links)
        old = (self.act, self.order, self.bias, self.ptr, self.src, self.weight, self.n_eval)
        self._allocate(slots, evals, links)
        for new_arr, old_arr in zip(
            (self.act, self.order, self.bias, self.ptr, self.src, self.weight, self.n_eval), old
        ):
            if new_arr.ndim == 1:
                new_arr[:] = old_arr
            else:
                new_arr[:, : old_arr.shape[1]] = old_arr

    def install(self, row: int, net: CompiledNetwork) -> None:
        """Put ``net`` in ``row`` and reset that row's activations to 0."""
        if net.n_inputs != self.n_inputs or net.n_outputs != self.n_outputs:
            raise ValueError(
                f"network has {net.n_inputs} inputs / {net.n_outputs} outputs, the bank expects "
                f"{self.n_inputs} / {self.n_outputs}"
            )
        if (
            net.n_slots > self.act.shape[1]
            or net.n_eval > self.order.shape[1]
            or net.n_links > self.src.shape[1]
        ):
            self._grow(net)
        ne, nl = net.n_eval, net.n_links
        self.order[row, :ne] = net.order
        self.bias[row, :ne] = net.bias
        self.ptr[row, : ne + 1] = net.ptr
        self.src[row, :nl] = net.src
        self.weight[row, :nl] = net.weight
        self.n_eval[row] = ne
        self.act[row, :] = 0.0
        self.networks[row] = net

    def reset(self, row: int) -> None:
        """Zero the activations of ``row``."""
        self.act[row, :] = 0.0

    def forward(self, x: NDArray[np.float64], lo: int = 0) -> NDArray[np.float64]:
        """Step rows ``lo .. lo + len(x) - 1`` on inputs ``x`` (``(rows, n_inputs)``); returns the outputs."""
        if type(lo) is not int:  # (the common call passes an int: one type test)
            if isinstance(lo, bool) or not isinstance(lo, numbers.Integral):
                raise ValueError(f"lo must be a row index in [0, {self.n_rows}), got {lo!r}")
            lo = int(lo)
        if not (type(x) is np.ndarray and x.dtype == np.float64 and x.flags.c_contiguous):
            x = np.ascontiguousarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.n_inputs:
            raise ValueError(f"x must have shape (rows, {self.n_inputs}), got {x.shape}")
        rows = x.shape[0]
        if not 0 <= lo < self.n_rows:
            raise ValueError(f"lo must be a row index in [0, {self.n_rows}), got {lo!r}")
        if rows > self.n_rows - lo:
            raise ValueError(f"x has {rows} rows: rows {lo} .. {lo + rows - 1} are not all rows of this bank "
                             f"({self.n_rows})")
        return self._forward_rows(x, lo)

    def _forward_rows(self, x: NDArray[np.float64], lo: int) -> NDArray[np.float64]:
        """:meth:`forward` for a C-contiguous float64 ``x`` of ``n_inputs`` columns whose rows from the int ``lo`` on
        are rows of the bank (checked by the caller)."""
        out = np.empty((x.shape[0], self.n_outputs), dtype=np.float64)
        # the bank's arrays are public attributes: the kernel checks what it indexes with before stepping
        _forward_checked(x, out, self.act, *self._read_views, lo, self.slope)
        return out

    def values(self, row: int) -> dict[int, float]:
        """Current activation of every node of ``row``, by node id."""
        net = self.networks[row]
        if net is None:
            return {}
        return {nid: float(self.act[row, k]) for k, nid in enumerate(net.node_ids)}


def as_inputs(inputs: ArrayLike, rows: int, n_inputs: int) -> NDArray[np.float64]:
    """``inputs`` as a C-contiguous float64 ``(rows, n_inputs)`` array, or a ValueError naming the shape."""
    if (
        type(inputs) is np.ndarray
        and inputs.shape == (rows, n_inputs)
        and inputs.dtype == np.float64
        and inputs.flags.c_contiguous
    ):
        return inputs  # the common case, checked cheaply
    x = np.ascontiguousarray(inputs, dtype=np.float64)
    if rows == 1 and x.ndim == 1:
        x = x.reshape(1, -1)
    if x.shape != (rows, n_inputs):
        want = f"({n_inputs},)" if rows == 1 else f"({rows}, {n_inputs})"
        raise ValueError(f"inputs must have shape {want}, got {np.shape(inputs)}")
    return x


class Network:
    """One genome's network with persistent activations."""

    def __init__(self, genome: Genome, config: OdneatConfig | None = None) -> None:
        cfg = config if config is not None else OdneatConfig()
        self.compiled = compile_genome(genome)
        self._bank = NetworkBank(1, self.compiled.n_inputs, self.compiled.n_outputs, cfg.activation_slope)
        self._bank.install(0, self.compiled)

    def step(self, inputs: ArrayLike) -> NDArray[np.float64]:
        """One update of every node; returns the outputs (float64, in [0, 1])."""
        out: NDArray[np.float64] = self._bank._forward_rows(as_inputs(inputs, 1, self.compiled.n_inputs), 0)[0]
        return out

    def reset(self) -> None:
        """Zero all activations."""
        self._bank.reset(0)

    @property
    def values(self) -> dict[int, float]:
        """Current activation of every node, by node id."""
        return self._bank.values(0)


def outputs_to_wheel_speeds(outputs: ArrayLike, config: OdneatConfig) -> NDArray[np.float64]:
    """Map network outputs in [0, 1] to wheel speeds in m/s.

    Ours: ``(2 o - 1) * max_wheel_speed_mps``. With ``reference_output_mapping``: ``0.8 o - 0.6`` clamped to
    ``[-0.2, 0.2]`` m/s (the reference's double mapping, biased to reverse).
    """
    o = np.asarray(outputs, dtype=np.float64)
    if config.reference_output_mapping:
        return np.clip(
            REFERENCE_WHEEL_GAIN * o + REFERENCE_WHEEL_OFFSET,
            -REFERENCE_WHEEL_LIMIT_MPS,
            REFERENCE_WHEEL_LIMIT_MPS,
        )
    return (2.0 * o - 1.0) * config.max_wheel_speed_mps


_compile_on_fresh_stack(globals())
