"""ArgTable: a kernel's fixed arrays as addresses and shapes, checked against their declared kinds."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_relay_env._table import ArgTable, b_2, f8_2, i8_1


def test_table_views_share_memory_and_scalars_are_in_order():
    a = np.arange(6, dtype=np.float64).reshape(2, 3)
    idx = np.array([4, 5, 6], dtype=np.int64)
    m = np.zeros((3, 2), dtype=np.bool_)
    t = ArgTable((1.5, a, 3, True, idx, m, 2.5), ("f", "f8_2", "i", "b", "i8_1", "b_2", "f"))
    addr, shp, ints, floats = t.args
    assert ints.tolist() == [3, 1] and floats.tolist() == [1.5, 2.5]
    assert shp.tolist() == [[2, 3, 0], [3, 0, 0], [3, 2, 0]]
    view = f8_2(addr, shp, 0)
    assert np.array_equal(view, a)
    view[1, 2] = -7.0  # the kernel writes into the env's own buffer
    assert a[1, 2] == -7.0
    assert i8_1(addr, shp, 1).tolist() == [4, 5, 6]
    b_2(addr, shp, 2)[2, 1] = True
    assert m[2, 1]
    assert t.arrays[0] is a  # kept alive by the table


@pytest.mark.parametrize(
    "value,kind,message",
    [
        (np.zeros((2, 2), dtype=np.float32), "f8_2", "float64 array with 2 dimensions, got ndarray float32"),
        (np.zeros(3), "f8_2", "with 2 dimensions, got ndarray float64 (3,)"),
        (np.zeros((4, 4))[:, ::2], "f8_2", "C-contiguous"),
        (True, "i", "must be an int, got True"),
        (1, "b", "must be a bool, got 1"),
        ("x", "f", "must be a float, got str"),
    ],
)
def test_table_refuses_values_of_another_kind(value, kind, message):
    with pytest.raises(TypeError, match=message.replace("(", r"\(").replace(")", r"\)")):
        ArgTable((value,), (kind,))
    with pytest.raises(ValueError, match="2 values for 1 kinds"):
        ArgTable((1.0, 2.0), ("f",))


def test_copies_of_a_table_point_at_the_copied_arrays():
    import copy
    import pickle

    a = np.zeros((2, 2))
    holder = {"a": a, "table": ArgTable((a,), ("f8_2",))}
    for twin in (copy.deepcopy(holder), pickle.loads(pickle.dumps(holder))):
        addr, shp, _, _ = twin["table"].args
        f8_2(addr, shp, 0)[0, 0] = 5.0
        assert twin["a"][0, 0] == 5.0 and a[0, 0] == 0.0
