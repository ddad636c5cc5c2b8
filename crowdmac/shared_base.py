"""One CrowdMAC model behind several forecasters, each base forecast computed once.

``crowdmac_refined`` and ``crowdmac_tracks`` are heads on top of the plain ``sim`` model: all three
first run the same transformer on the same past maps, and that pass is about 55 ms of a batch-1
forecast in fp32 (each head about 40 ms more). Where one process asks two or three of them about the same
maps -- the forecast part of ``benchmarks/robustness.py`` (every forecaster on every window), its
navigation part (agents on each variant replaying a seed, ``agents.shared_evaluation``) -- the
transformer's answer for an input is remembered and handed to the others.

Exact by construction: the key is a digest of the whole input batch (its shape and float32 bytes),
so an answer is reused only for the very batch it was computed on, and every variant takes the
plain future from the same ``forecast(x, observed=True)`` call. That equals the plain
``forecast(x)`` bit for bit (tested on a small model in fp32 and bf16 and on the shipped weights;
the decoder is the same, only its output layer also runs on the observed tokens), and the
published runs came out byte-identical with and without sharing (fp32, README).
While fewer than two live forecasters use the model (training, a single env), each takes its own
unshared path and nothing is remembered; remembered answers are dropped when the count falls.
"""

from __future__ import annotations

import weakref
from collections import OrderedDict
from pathlib import Path
from typing import Callable

import torch

from crowdmac.model import CrowdMAC
from crowdnav_env.forecasters import map_digest

_SHARED: "weakref.WeakValueDictionary[tuple[str, torch.dtype], SharedBase]" = weakref.WeakValueDictionary()


class SharedBase:
    """A CrowdMAC model in inference mode with the (future, decoded past) of its latest input batches.

    ``max_bytes`` bounds the remembered tensors; the least recently used go first. Sized for the
    navigation benchmark, where one agent plays a whole episode (up to ~75 batch-1 steps of 0.5 MB)
    before the next replays it."""

    def __init__(self, model: CrowdMAC, dtype: torch.dtype, max_bytes: int = 256 << 20):
        self.model = model.eval().to(dtype)
        self.dtype, self.max_bytes = dtype, int(max_bytes)
        self._users: "weakref.WeakSet[object]" = weakref.WeakSet()
        self._answers: OrderedDict[bytes, tuple[torch.Tensor, torch.Tensor]] = OrderedDict()
        self.bytes = self.hits = self.misses = 0

    def __getstate__(self) -> dict:  # a copy (pickle, deepcopy) starts unshared and remembers nothing
        kept = {k: v for k, v in self.__dict__.items() if k not in ("_users", "_answers")}
        return kept | {"bytes": 0, "hits": 0, "misses": 0}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._users, self._answers = weakref.WeakSet(), OrderedDict()

    def attach(self, user: object) -> None:
        """Count ``user`` (a forecaster) among those sharing the model; remembering starts at two."""
        self._users.add(user)

    @property
    def users(self) -> int:
        """Live forecasters on the model; below two the remembered answers are dropped."""
        n = len(self._users)
        if n < 2 and self._answers:
            self._answers.clear()
            self.bytes = 0
        return n

    @property
    def remembered(self) -> int:
        """How many input batches have their answer in memory."""
        return len(self._answers)

    def forecast(self, past: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """past (B, 8, H, W) float32 -> (future (B, 12, H, W), decoded past (B, 8, H, W)), float32;
        the caller's own tensors (a remembered answer is cloned)."""
        key = map_digest(past.detach().numpy())  # the whole batch: its shape and float32 bytes
        got = self._answers.get(key)
        if got is not None:
            self.hits += 1
            self._answers.move_to_end(key)
            return got[0].clone(), got[1].clone()
        self.misses += 1
        fut, dec = self.model.forecast(past.to(self.dtype), observed=True)
        size = fut.nbytes + dec.nbytes
        if size <= self.max_bytes:
            self._answers[key] = (fut.clone(), dec.clone())
            self.bytes += size
            while self.bytes > self.max_bytes:
                _, (f, d) = self._answers.popitem(last=False)
                self.bytes -= f.nbytes + d.nbytes
        return fut, dec


def shared_base(weights: str | Path, load: Callable[[Path], CrowdMAC], dtype: torch.dtype) -> SharedBase:
    """The process's :class:`SharedBase` for ``weights`` at ``dtype``, built with ``load(weights)``
    the first time. Held only while a forecaster uses it."""
    key = (str(Path(weights).resolve()), dtype)
    base = _SHARED.get(key)
    if base is None:
        base = SharedBase(load(Path(weights)), dtype)
        _SHARED[key] = base
    return base


__all__ = ["SharedBase", "shared_base"]
