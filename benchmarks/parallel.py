"""Run a benchmark's independent jobs in worker processes; results come back in job order.

Why: the robustness benchmark is a list of independent, single-threaded jobs (one forecast
setting, one agent at one miss rate: batch-1 policies and 1 torch thread), so on N cores N
processes finish it up to N times sooner, and one pool for the whole list pays the processes'
start-up (torch, numba, SB3 imports) once instead of once per evaluation.

A job computes what it would in the calling process: the same inputs, the same torch thread
count, and the caller's float mode (a spawned process does not inherit flushed denormals). The
jobs' random draws all come from seeds inside the job, so which process runs it does not matter.
The one known difference: the env's numba kernels (``fastmath``, cached) once gave a float 1 ulp
apart between a process that compiled them and one that loaded them from a cold cache, so
compare floats from different processes to ~1e-12, not bit for bit.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
from typing import Any, Callable, Sequence


def usable_cores() -> int:
    """Cores this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - macOS, Windows
        return max(1, os.cpu_count() or 1)


def _init_worker(threads: int | None, flush_denormal: bool, path: list[str]) -> None:
    sys.path[:] = path  # benchmarks/ scripts put the repository root on sys.path themselves
    try:
        import torch
    except ImportError:  # pragma: no cover
        return
    if threads is not None:
        torch.set_num_threads(threads)
    if flush_denormal:
        torch.set_flush_denormal(True)


def run_jobs(fn: Callable[[Any], Any], jobs: Sequence[Any], workers: int, threads: int | None = 1,
             desc: str = "jobs", cost: Callable[[Any], float] | None = None, unit: str = "job") -> list[Any]:
    """``[fn(job) for job in jobs]``, over ``workers`` spawned processes when ``workers`` > 1.

    ``fn`` must be a module-level function and the jobs picklable. ``cost`` (optional) estimates
    a job's run time: the dearest are sent first so that no long job is left for the end while
    the other processes idle; the results are still returned in the jobs' order. With
    ``workers`` <= 1 (or a single job) everything runs here, in order, as a plain loop.
    """
    from tqdm import tqdm

    from agents.evaluate import flushes_denormals  # a numpy-only helper; agents needs no SB3 for it

    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    jobs = list(jobs)
    if workers == 1 or len(jobs) <= 1:
        return [fn(job) for job in tqdm(jobs, desc=desc, unit=unit)]
    order = sorted(range(len(jobs)), key=lambda i: -cost(jobs[i])) if cost else list(range(len(jobs)))
    results: list[Any] = [None] * len(jobs)
    ctx = mp.get_context("spawn")  # torch's thread pools do not survive a fork
    init = (threads, flushes_denormals(), list(sys.path))
    with ctx.Pool(min(workers, len(jobs)), _init_worker, init) as pool:
        bar = tqdm(total=len(jobs), desc=f"{desc} ({min(workers, len(jobs))} processes)", unit=unit)
        for i, res in pool.imap_unordered(_indexed, [(fn, i, jobs[i]) for i in order]):
            results[i] = res
            bar.update(1)
        bar.close()
    return results


def _indexed(task: tuple[Callable[[Any], Any], int, Any]) -> tuple[int, Any]:
    fn, i, job = task
    return i, fn(job)
