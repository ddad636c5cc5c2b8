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


def test_workers_end_when_the_process_that_spawned_them_is_killed(tmp_path):
    """A parent killed with SIGKILL (no clean-up runs) leaves no worker behind on Linux."""
    import os
    import signal
    import subprocess
    import sys
    import time

    if not sys.platform.startswith("linux"):
        pytest.skip("PR_SET_PDEATHSIG is Linux-only")
    pids = tmp_path / "pids"
    script = ("import sys; sys.path[:0] = %r\n"
              "from agents.workers import spawn_map\n"
              "from tests.agents.test_workers import sleep_after_writing_pid\n"
              "spawn_map(sleep_after_writing_pid, [%r, %r], 2, progress=False)\n") % (sys.path, str(pids), str(pids))
    parent = subprocess.Popen([sys.executable, "-c", script], cwd=os.getcwd())
    deadline = time.monotonic() + 120
    while (not pids.exists() or len(pids.read_text().split()) < 2) and time.monotonic() < deadline:
        time.sleep(0.2)
    workers = [int(p) for p in pids.read_text().split()]
    assert len(workers) == 2
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    deadline = time.monotonic() + 60

    def alive(pid: int) -> bool:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                return fh.read().split(")")[-1].split()[0] != "Z"  # a zombie has ended
        except FileNotFoundError:
            return False

    try:
        while any(alive(p) for p in workers) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not any(alive(p) for p in workers)
    finally:
        for p in workers:  # on failure, leave no sleeping worker behind
            if alive(p):
                os.kill(p, signal.SIGKILL)


def sleep_after_writing_pid(path: str) -> None:
    import os
    import time

    with open(path, "a") as fh:
        fh.write(f"{os.getpid()}\n")
    time.sleep(600)  # far longer than the test waits: only the parent's death can end it in time
