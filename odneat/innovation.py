"""Robot-local innovation ids without a central database (docs/odneat_algorithm.md §2.4, §4).

The reference stamps every new gene with ``System.nanoTime()`` since start, which makes runs irreproducible.
Here an id is a per-robot counter with the robot id packed into the low bits::

    id = (k << ROBOT_ID_BITS) | robot_id,   k = 1, 2, 3, ...

so ids are strictly increasing on each robot, never collide across robots (distinct robot ids), never collide
between nodes and links (one id space), are deterministic, and are all larger than every initial-genome id
(those are ``0 .. I + O + I*O - 1 < 2**ROBOT_ID_BITS``). Like the reference, two robots making the same
structural change get different ids: odNEAT does not give the same mutation the same id.
"""

from __future__ import annotations

__all__ = [
    "MAX_ROBOT_ID",
    "ROBOT_ID_BITS",
    "InnovationCounter",
    "check_io_sizes",
    "initial_link_id",
    "initial_node_ids",
    "max_initial_id",
    "robot_of",
]

ROBOT_ID_BITS = 16
MAX_ROBOT_ID = (1 << ROBOT_ID_BITS) - 1


def check_io_sizes(n_inputs: int, n_outputs: int) -> None:
    """Raise unless ``n_inputs``/``n_outputs`` are ints >= 1 whose initial ids fit below evolved ids."""
    for name, value in (("n_inputs", n_inputs), ("n_outputs", n_outputs)):
        if isinstance(value, bool) or not isinstance(value, int):
            raise TypeError(f"{name} must be an int, got {value!r}")
        if value < 1:
            raise ValueError(f"{name} must be >= 1, got {value!r}")
    if max_initial_id(n_inputs, n_outputs) > MAX_ROBOT_ID:
        raise ValueError(
            f"n_inputs={n_inputs} and n_outputs={n_outputs} give {n_inputs + n_outputs} nodes and "
            f"{n_inputs * n_outputs} initial links; their ids must stay below 2**{ROBOT_ID_BITS}"
        )


def initial_node_ids(n_inputs: int, n_outputs: int) -> tuple[range, range]:
    """Initial input node ids (``0..I-1``) and output node ids (``I..I+O-1``), the same on every robot."""
    return range(n_inputs), range(n_inputs, n_inputs + n_outputs)


def initial_link_id(i: int, j: int, n_inputs: int, n_outputs: int) -> int:
    """Id of the initial link from input ``i`` to output ``j``: ``I + O + i*O + j`` (input-major)."""
    return n_inputs + n_outputs + i * n_outputs + j


def max_initial_id(n_inputs: int, n_outputs: int) -> int:
    """The largest id in the initial genome."""
    return n_inputs + n_outputs + n_inputs * n_outputs - 1


def robot_of(innovation: int) -> int | None:
    """The robot that created an evolved id, or ``None`` for an initial-genome id."""
    if innovation <= MAX_ROBOT_ID:
        return None
    return innovation & MAX_ROBOT_ID


class InnovationCounter:
    """Hands out one robot's strictly increasing gene ids (shared by node and link genes)."""

    __slots__ = ("_k", "_robot_id")

    def __init__(self, robot_id: int, *, start: int = 0) -> None:
        if isinstance(robot_id, bool) or not isinstance(robot_id, int):
            raise TypeError(f"robot_id must be an int, got {robot_id!r}")
        if not 0 <= robot_id <= MAX_ROBOT_ID:
            raise ValueError(f"robot_id must be in [0, {MAX_ROBOT_ID}], got {robot_id!r}")
        if start < 0:
            raise ValueError(f"start must be >= 0, got {start!r}")
        self._robot_id = robot_id
        self._k = start

    @property
    def robot_id(self) -> int:
        """The robot whose id space this is."""
        return self._robot_id

    @property
    def issued(self) -> int:
        """How many ids this counter has handed out."""
        return self._k

    def next(self) -> int:
        """A new id, larger than every id this counter handed out before and than every initial id."""
        self._k += 1
        return (self._k << ROBOT_ID_BITS) | self._robot_id

    def advance_past(self, innovation: int) -> None:
        """Make sure future ids exceed ``innovation`` (e.g. after loading a genome of this robot)."""
        k = innovation >> ROBOT_ID_BITS
        self._k = max(self._k, k)
