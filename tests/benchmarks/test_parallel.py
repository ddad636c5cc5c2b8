import pytest

from benchmarks.parallel import run_jobs, usable_cores


def square_and_mode(x: int) -> tuple[int, int, bool]:
    import torch

    from agents.workers import flushes_denormals

    return x * x, torch.get_num_threads(), flushes_denormals()


def test_results_in_job_order_with_the_callers_settings():
    pytest.importorskip("torch")
    import torch

    jobs = [3, 1, 4, 1, 5]
    was = torch.get_num_threads()
    torch.set_flush_denormal(True)
    try:
        here = run_jobs(square_and_mode, jobs, workers=1, threads=None)
        there = run_jobs(square_and_mode, jobs, workers=2, threads=1, cost=lambda x: x)  # dearest sent first
    finally:
        torch.set_flush_denormal(False)
    assert [r[0] for r in here] == [r[0] for r in there] == [9, 1, 16, 1, 25]
    assert {r[1] for r in there} == {1}  # the thread count asked for
    assert all(r[2] for r in there)  # the caller's float mode travelled to the spawned workers
    assert torch.get_num_threads() == was  # workers=1 with threads=None leaves this process alone


def test_bad_workers():
    with pytest.raises(ValueError, match="workers"):
        run_jobs(square_and_mode, [1], workers=0)
    assert usable_cores() >= 1


def fail_on_two(x: int) -> int:
    if x == 2:
        raise ValueError("job 2 is bad")
    return x


def die_on_two(x: int) -> int:
    import os

    if x == 2:
        os._exit(3)  # a worker killed mid-job (out of memory, say)
    return x


def test_a_failing_job_raises_and_a_dead_worker_does_not_hang():
    from concurrent.futures.process import BrokenProcessPool

    with pytest.raises(ValueError, match="job 2 is bad"):
        run_jobs(fail_on_two, [1, 2, 3], workers=2)
    with pytest.raises(BrokenProcessPool):
        run_jobs(die_on_two, [1, 2, 3], workers=2)


def test_job_lists_share_one_pool_and_finish_in_order():
    pytest.importorskip("torch")
    from benchmarks.parallel import JobList, run_job_lists

    squares = JobList(square_and_mode, [3, 1, 2], cost=lambda x: x, finish=lambda res: [r[0] for r in res])
    labels = JobList(square_and_mode, [5], cost=lambda x: 100.0, finish=lambda res: ("last", res[0][0]))
    for workers in (1, 2):
        assert run_job_lists([squares, labels], workers=workers) == [[9, 1, 4], ("last", 25)]
    assert run_job_lists([], workers=2) == []
