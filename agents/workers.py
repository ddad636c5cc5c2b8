"""Spawned worker processes that compute what this process would, with results in order.

Why one module: the evaluator (one agent over seed chunks), the shared-forecast evaluator
(several agents over seed chunks) and the robustness benchmark (a list of independent jobs) all
hand work to processes. Each needs the same three things: spawned processes (torch's thread pools
do not survive a fork), this process's float mode in them (a spawned process does not inherit
flushed denormals, and a flushed denormal can change an episode), and results joined in the
order the work was given, with a worker that dies (killed for memory, say) raising
``BrokenProcessPool`` instead of hanging the run, as ``multiprocessing.Pool`` would. On Linux the
workers also end when the process that spawned them is killed.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
from typing import Any, Callable, Sequence

import numpy as np


def flushes_denormals() -> bool:
    """Whether this thread's floating point flushes denormal results to zero (``torch.set_flush_denormal``
    sets the CPU's FTZ/DAZ flags, which numpy and numba share)."""
    return bool((np.array([2.2250738585072014e-308]) / 4)[0] == 0.0)  # the smallest normal double / 4


def _die_with_parent(parent_pid: int) -> None:
    """Ask Linux to end this worker when the process that spawned it dies.

    Why: a worker that outlives a killed evaluator (``kill PID`` of a background run) keeps both
    cores busy on an episode nobody will read, until it finishes and finds the pipe gone. Ctrl-C
    reaches the whole process group anyway; this covers the rest. Elsewhere it does nothing."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # pragma: no cover - a libc without prctl
        return
    if os.getppid() != parent_pid:  # the parent died before the request was made
        os._exit(1)


def _init_spawned(parent_pid: int, flush_denormal: bool, initializer: Callable[..., None] | None,
                  initargs: tuple) -> None:
    _die_with_parent(parent_pid)
    if flush_denormal:
        import torch

        torch.set_flush_denormal(True)
    if initializer is not None:
        initializer(*initargs)


def spawn_map(fn: Callable[[Any], Any], items: Sequence[Any], workers: int,
              initializer: Callable[..., None] | None = None, initargs: tuple = (), *,
              desc: str = "jobs", unit: str = "job", total: int | None = None,
              count: Callable[[Any], int] | None = None,
              cost: Callable[[Any], float] | None = None, progress: bool = True) -> list[Any]:
    """``[fn(item) for item in items]``, computed in ``min(workers, len(items))`` spawned processes.

    ``fn`` and ``initializer`` must be module-level functions and the items and ``initargs``
    picklable; ``initializer(*initargs)`` runs once per process, after the float mode is set (load
    an agent there, not per item). The progress bar counts ``count(result)`` per finished item
    (default 1) out of ``total`` (default ``len(items)``). ``cost`` (optional) estimates an item's
    run time: the dearest are sent first so that no long one is left for the end while the other
    processes idle. An exception in an item is raised here.
    """
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from tqdm import tqdm

    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    items = list(items)
    if not items:
        return []
    order = sorted(range(len(items)), key=lambda i: -cost(items[i])) if cost else list(range(len(items)))
    results: list[Any] = [None] * len(items)
    n = min(workers, len(items))
    with ProcessPoolExecutor(n, mp_context=mp.get_context("spawn"), initializer=_init_spawned,
                             initargs=(os.getpid(), flushes_denormals(), initializer, initargs)) as pool, \
            tqdm(total=len(items) if total is None else total, desc=f"{desc} ({n} processes)", unit=unit,
                 leave=False, file=sys.stderr, disable=not progress) as bar:
        futures = {pool.submit(fn, items[i]): i for i in order}  # the executor starts them in this order
        for future in as_completed(futures):
            result = results[futures[future]] = future.result()
            bar.update(1 if count is None else count(result))
    return results
