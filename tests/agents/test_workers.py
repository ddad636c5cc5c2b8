from concurrent.futures.process import BrokenProcessPool

import pytest

from agents.workers import flushes_denormals, spawn_map

_STATE: dict = {}


def remember(offset: int) -> None:
    _STATE["offset"] = offset


def add_offset(chunk: list[int]) -> list[int]:
    return [x + _STATE["offset"] for x in chunk]


def die_on_empty(chunk: list[int]) -> list[int]:
    import os

    if not chunk:
        os._exit(3)  # a worker killed mid-item (out of memory, say)
    return chunk


def mode_of_worker(_: int) -> bool:
    return flushes_denormals()


def test_results_in_item_order_with_each_process_initialised_once():
    chunks = [[1, 2], [3], [4, 5, 6], [7]]
    got = spawn_map(add_offset, chunks, 2, remember, (100,), cost=len, progress=False, count=len, total=7)
    assert got == [[101, 102], [103], [104, 105, 106], [107]]  # dearest sent first, returned in order
    assert spawn_map(add_offset, [], 2, remember, (1,)) == []


def test_a_worker_gets_the_callers_float_mode():
    torch = pytest.importorskip("torch")
    assert not flushes_denormals()
    torch.set_flush_denormal(True)
    try:
        assert flushes_denormals()
        assert spawn_map(mode_of_worker, [0, 1], 2, progress=False) == [True, True]
    finally:
        torch.set_flush_denormal(False)
    assert spawn_map(mode_of_worker, [0], 1, progress=False) == [False]


def test_a_dead_worker_raises_instead_of_hanging_and_bad_workers_is_named():
    with pytest.raises(BrokenProcessPool):
        spawn_map(die_on_empty, [[1], [], [2]], 2, progress=False)
    with pytest.raises(ValueError, match="workers must be >= 1"):
        spawn_map(add_offset, [[1]], 0)
