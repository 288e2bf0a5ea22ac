"""One step's deliveries on the broadcast channel (``env.broadcast``), stored once for the whole swarm.

With unlimited range every message reaches every other robot: N senders make N (N - 1) inbox entries. Building
N Python lists of them every broadcast step costs more than the rest of the step, so the env keeps the step's
messages once, with a boolean matrix of who received which, and builds a robot's inbox list only when something
asks for it (``infos[agent]["inbox"]``, ``inboxes[i]``). Controllers that act for the whole swarm can read
:attr:`Inboxes.messages` and :attr:`Inboxes.received` directly.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Inboxes"]


class Inboxes(Sequence[list[tuple[int, Any]]]):
    """Robot i's inbox at index i: the list of ``(sender_index, payload)`` pairs it received, in sending order.

    A read-only sequence of lists (``inboxes[i]``, ``len``, iteration, ``==`` with any sequence of lists). Each
    robot's list is built on first access and then kept, so ``inboxes[i] is inboxes[i]``.
    """

    __slots__ = ("_lists", "messages", "received")

    def __init__(self, messages: list[tuple[int, Any]], received: NDArray[np.bool_]) -> None:
        if received.ndim != 2 or received.shape[0] != len(messages):
            raise ValueError(f"received must have shape ({len(messages)}, n_robots), got {received.shape}")
        #: the step's messages, ``(sender_index, payload)``, in the order they were broadcast
        self.messages = messages
        #: ``(len(messages), n_robots)``: ``received[k, i]`` is True when robot i got message k
        self.received = received
        self._lists: list[list[tuple[int, Any]] | None] = [None] * received.shape[1]

    def __len__(self) -> int:
        return len(self._lists)

    def __getitem__(self, i: int) -> list[tuple[int, Any]]:  # type: ignore[override]
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]  # type: ignore[return-value]
        box = self._lists[i]
        if box is None:
            msgs = self.messages
            box = self._lists[i] = [msgs[k] for k in np.flatnonzero(self.received[:, i]).tolist()]
        return box

    def __iter__(self) -> Iterator[list[tuple[int, Any]]]:
        return (self[i] for i in range(len(self)))

    def __bool__(self) -> bool:
        """True when some robot received something (as ``any(inboxes)``)."""
        return bool(self.received.any())

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Sequence) or isinstance(other, (str, bytes)):
            return NotImplemented
        return len(self) == len(other) and all(a == b for a, b in zip(self, other))

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"Inboxes({list(self)!r})"
