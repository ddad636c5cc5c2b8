"""Run a benchmark's independent jobs in worker processes; results come back in job order.

Why: the robustness benchmark is a list of independent, single-threaded jobs (one forecast
setting, one agent at one miss rate: batch-1 policies and 1 torch thread), so on N cores N
processes finish it up to N times sooner, and one pool for the whole list pays the processes'
start-up (torch, numba, SB3 imports) once instead of once per evaluation.

A job computes what it would in the calling process (:mod:`agents.workers`: the same inputs,
the same torch thread count, the caller's float mode). The jobs' random draws all come from seeds
inside the job, so which process runs it does not matter. Processes used to differ in one way: a
numba kernel loaded from the cache could compute a pedestrian position 1 ulp away from the same
kernel compiled in the process, and the gap could grow over an episode.
``crowdnav_env.social_force`` now inlines its nested kernels, and a test checks that a compiling
and a cache-loading process give the same episode to the bit. The tests of this module's callers
still compare floats to 1e-12, a margin for what no run has shown.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Callable, Sequence


def usable_cores() -> int:
    """Cores this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - macOS, Windows
        return max(1, os.cpu_count() or 1)


def _set_torch_threads(threads: int) -> None:
    try:
        import torch
    except ImportError:  # pragma: no cover
        return
    torch.set_num_threads(threads)


def run_jobs(fn: Callable[[Any], Any], jobs: Sequence[Any], workers: int, threads: int | None = 1,
             desc: str = "jobs", cost: Callable[[Any], float] | None = None, unit: str = "job") -> list[Any]:
    """``[fn(job) for job in jobs]``, over ``workers`` spawned processes when ``workers`` > 1
    (:func:`agents.workers.spawn_map`: results in the jobs' order, this process's float mode).

    ``fn`` must be a module-level function and the jobs picklable. ``threads`` is each worker's
    torch thread count. ``cost`` (optional) estimates a job's run time: the dearest are sent
    first so that no long job is left for the end while the other processes idle. An exception
    in a job is raised here, and a worker that dies (killed for memory, say) raises
    ``BrokenProcessPool`` instead of hanging the run. With ``workers`` <= 1 (or a single job)
    everything runs here, in order, as a plain loop, and this process's thread count is left as it is.
    """
    from tqdm import tqdm

    from agents.workers import spawn_map

    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    jobs = list(jobs)
    if workers == 1 or len(jobs) <= 1:
        return [fn(job) for job in tqdm(jobs, desc=desc, unit=unit)]
    return spawn_map(fn, jobs, workers, None if threads is None else _set_torch_threads,
                     () if threads is None else (threads,), desc=desc, unit=unit, cost=cost)


@dataclass
class JobList:
    """One part of a benchmark for :func:`run_job_lists`: jobs of one module-level function, an
    estimate of each job's run time in core-seconds (comparable across parts: it orders them all),
    and what to do with the part's results (called with them in the jobs' order)."""

    fn: Callable[[Any], Any]
    jobs: list
    cost: Callable[[Any], float]
    finish: Callable[[list], Any]


def _run_tagged(item: tuple) -> Any:
    _part, fn, job = item
    return fn(job)


def run_job_lists(parts: Sequence[JobList], workers: int, threads: int | None = 1, desc: str = "jobs",
                  unit: str = "job") -> list[Any]:
    """Every part's jobs in one pool, dearest first, then each part's ``finish`` on its own results,
    part by part: ``[p.finish([p.fn(j) for j in p.jobs]) for p in parts]``.

    Why one pool: the processes start once, and one part's short jobs keep a core busy while the
    other part's long ones run, instead of a core idling at the end of each part."""
    items = [(k, part.fn, job) for k, part in enumerate(parts) for job in part.jobs]
    results = run_jobs(_run_tagged, items, workers, threads, desc=desc, unit=unit,
                       cost=lambda item: parts[item[0]].cost(item[2]))
    out, start = [], 0
    for part in parts:
        out.append(part.finish(results[start:start + len(part.jobs)]))
        start += len(part.jobs)
    return out
