"""Forecasters: past density maps in, future density maps out (DESIGN §5).

The env knows forecasters only through the :class:`Forecaster` protocol, so it imports without
torch; ``"crowdmac"`` is resolved by a lazy import of the ``crowdmac`` package. ``"oracle"`` is
special: it needs the simulator's true future, so the env (or the batched vector wrapper) fills it
from ``true_future`` instead of calling it on maps.
"""

from __future__ import annotations

import hashlib
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

T_OBS = 8
T_PRED = 12
MAX_DENSITY = 100.0  # observation-space bound, people per pixel (one person peaks at 0.018)


@runtime_checkable
class Forecaster(Protocol):
    t_obs: int
    t_pred: int

    def __call__(self, past: np.ndarray) -> np.ndarray:
        """``(B, t_obs, H, W)`` -> ``(B, t_pred, H, W)``, float32, density units."""
        ...


def check_past(past: np.ndarray, t_obs: int = T_OBS) -> np.ndarray:
    """Validate a batch of past maps; return it as float32 ``(B, t_obs, H, W)``."""
    arr = np.asarray(past)
    if arr.ndim != 4 or arr.shape[1] != t_obs:
        raise ValueError(f"past maps must have shape (B, {t_obs}, H, W); got {arr.shape}")
    if not np.issubdtype(arr.dtype, np.floating):
        raise ValueError(f"past maps must be floating point; got dtype {arr.dtype}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("past maps contain NaN or infinite values")
    return arr.astype(np.float32, copy=False)


def check_forecast_every(k: Any) -> int:
    """``k`` as a valid ``forecast_every`` (env steps between forecaster runs), else ValueError: an
    answer moved on past its 12 frames would show nothing but its last one."""
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= T_PRED:
        raise ValueError(f"forecast_every={k!r} is out of range; valid: an integer in [1, {T_PRED}] env steps "
                         f"(the forecast's {T_PRED} frames)")
    return int(k)


def forecast_every_arg(text: str) -> int:
    """``--forecast-every`` as an argparse ``type``: :func:`check_forecast_every`'s range, reported
    by argparse as a usage error that names the option."""
    import argparse

    try:
        return check_forecast_every(int(text))
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"{text!r}: {e}" if text.strip().lstrip("-").isdigit()
                                         else f"{text!r} is not an integer") from None


def shift_forecast(forecast: np.ndarray, age: int, fresh: np.ndarray | None = None) -> np.ndarray:
    """A forecast ``(..., T, H, W)`` made ``age`` steps ago, as of now: frame j is its frame
    j + age, and the frames past its horizon repeat its last one (``CrowdNavEnv(forecast_every=k)``).
    With ``fresh`` (a cheaper forecaster's answer of now, same shape), the cell-wise larger of the
    two (``CrowdNavEnv(forecast_between=...)``)."""
    if age < 0:
        raise ValueError(f"age must be >= 0 steps, got {age}")
    t = forecast.shape[-3]
    moved = forecast[..., np.minimum(np.arange(t) + age, t - 1), :, :]
    return moved if fresh is None else np.maximum(moved, fresh, out=moved)


class _StaticForecaster:
    """One map made from the past, repeated for every future frame."""

    name = ""
    t_obs = T_OBS
    t_pred = T_PRED

    def _map(self, past: np.ndarray) -> np.ndarray:  # (B, t_obs, H, W) -> (B, 1, H, W)
        raise NotImplementedError

    def __call__(self, past: np.ndarray) -> np.ndarray:
        return np.repeat(self._map(check_past(past, self.t_obs)), self.t_pred, axis=1)


class PersistenceForecaster(_StaticForecaster):
    """Copy the last observed frame into every future frame."""

    name = "persistence"

    def _map(self, past):
        return past[:, -1:]


class MeanForecaster(_StaticForecaster):
    """The mean of the observed frames, for every future frame."""

    name = "mean"

    def _map(self, past):
        return past.mean(axis=1, keepdims=True)


class OracleForecaster:
    """The true future of everyone, by simulating ahead. Filled by the env, never called on maps."""

    name = "oracle"
    t_obs = T_OBS
    t_pred = T_PRED
    needs_true_future = True

    def __call__(self, past: np.ndarray) -> np.ndarray:
        raise RuntimeError("the oracle forecaster needs the simulator: use env.true_future(t_pred)")


class MemoForecaster:
    """A forecaster that remembers its answers, keyed by a digest of each sample's past maps.

    Why: with the robot invisible (the default) and ``iid``/``track`` misses, a seed's maps do not
    depend on what the robot does. So validation (the same seeds at every check) and training on a
    crowd pool (``agents.train --crowd-pool``) ask for the same forecasts again and again. A learned
    forecaster costs 10-20 ms per sample on a 2-core CPU; a digest of the 200 kB input costs
    about 0.1 ms. It is exact whatever the robot does: a map sequence seen before gets
    the answer computed for it then. Once ``max_bytes`` are stored, new answers are computed but
    not kept: sweeps and validation revisit the same seeds in the same order, and dropping the
    oldest answers would drop exactly the ones asked for next.

    A forecaster that reads the detector's points (``constant_velocity``, ``crowdmac_tracks``) is
    remembered too: the maps are rasterised from those points, so the maps' digest names them. It
    must then be asked with the points (:meth:`forecast_with_points`; ``run_forecast`` does so,
    since the memo says ``needs_points``), and ``fetch`` returns ``(maps, points)``: an answer from
    the maps alone would be a different forecast under the same key.
    """

    def __init__(self, inner: Forecaster, max_bytes: int = 4 << 30):
        if is_oracle(inner):
            raise ValueError(f"MemoForecaster cannot remember {getattr(inner, 'name', inner)!r}: it needs the simulator")
        if max_bytes <= 0:
            raise ValueError(f"max_bytes must be > 0, got {max_bytes}")
        self.inner, self.max_bytes = inner, int(max_bytes)
        self.name = getattr(inner, "name", type(inner).__name__)
        self.t_obs, self.t_pred = inner.t_obs, inner.t_pred
        self.needs_points = uses_points(inner)
        self._memo: dict[bytes, np.ndarray] = {}
        self.bytes = self.hits = self.misses = 0

    def forget(self) -> None:
        """Drop every remembered answer (the counts stay): a caller that knows no sample will come
        back, e.g. ``agents.shared_evaluation`` after each seed, keeps memory to one episode's."""
        self._memo.clear()
        self.bytes = 0

    def __call__(self, past: np.ndarray) -> np.ndarray:
        if self.needs_points:
            raise ValueError(f"{self.name!r} forecasts from the detector's points: call forecast_with_points(past, points)")
        return self._remember(past, None)

    def forecast_with_points(self, past: np.ndarray, points: list) -> np.ndarray:
        """:meth:`__call__` with each sample's detections (``run_forecast``'s ``points``)."""
        if len(points) != len(past):
            raise ValueError(f"got points for {len(points)} samples and maps for {len(past)}")
        return self._remember(past, points if self.needs_points else None)

    def _remember(self, past: np.ndarray, points: list | None) -> np.ndarray:
        past = check_past(past, self.t_obs)
        keys = [map_digest(p) for p in past]
        first = {k: i for i, k in reversed(list(enumerate(keys)))}  # key -> its first row

        def fetch(missing: list[bytes]):
            rows = [first[k] for k in missing]
            return past[rows] if points is None else (past[rows], [points[i] for i in rows])

        return self.forecast_keys(keys, fetch)

    def forecast_keys(self, keys: list[bytes], fetch: Callable[[list[bytes]], object]) -> np.ndarray:
        """Answers ``(B, t_pred, H, W)`` for samples known by their :func:`map_digest` alone.

        ``fetch(missing)`` must return the past maps ``(M, t_obs, H, W)`` of the keys not in
        memory, in that order, or ``(maps, points)`` when the memo ``needs_points``; it is called
        at most once, and not at all when every key is known.
        Why: the crowd-pool vector env digests the maps inside its subprocesses and sends the
        200 kB of maps only when they are asked for (``agents.vec``)."""
        new = list(dict.fromkeys(k for k in keys if k not in self._memo))  # unseen, first-seen order
        self.hits += len(keys) - len(new)
        self.misses += len(new)
        fresh: dict[bytes, np.ndarray] = {}
        if new:
            got = fetch(new)
            past, points = got if self.needs_points else (got, None)
            past = check_past(past, self.t_obs)
            if past.shape[0] != len(new) or (points is not None and len(points) != len(new)):
                got_n = past.shape[0] if past.shape[0] != len(new) else len(points)
                raise ValueError(f"fetch returned {got_n} samples for {len(new)} keys")
            answers = run_forecast(self.inner, past, points)
            for k, answer in zip(new, answers):
                fresh[k] = answer
                if self.bytes + answer.nbytes <= self.max_bytes:
                    self._memo[k] = answer.copy()  # its own buffer, not a view that keeps the batch alive
                    self.bytes += answer.nbytes
        return np.stack([fresh[k] if k in fresh else self._memo[k] for k in keys])


def map_digest(sample: np.ndarray) -> bytes:
    """16-byte digest of one sample's past maps (float32 ``(t_obs, H, W)``): the memo's key. The
    shape is hashed with the bytes, so a whole batch has its own key (``crowdmac.shared_base``).

    md5 of the shape and of each frame's md5 (frames along the first axis), over the array's own
    buffer (no bytes copy). A memo key needs no collision resistance against an adversary, only
    128 bits against chance, and a digest is taken at every step: on the 2-core fp32 machine (no
    SHA extensions) one (8, 80, 80) sample took 0.47 ms with md5, 0.68 ms with blake2b and 1.21 ms
    with sha256. Digests of the frames, not of the whole stack, so that :class:`RollingDigest`
    can hash only the frame that is new at each step."""
    sample = np.asarray(sample)
    return _chain(sample.shape, [_md5(f) for f in _frames_of(sample)])


def _frames_of(sample: np.ndarray) -> np.ndarray:
    """The float32 sample's frames as rows of its raw 32-bit words: bit-exact, so -0.0 is not 0.0."""
    sample = np.ascontiguousarray(sample, dtype=np.float32)
    rows = sample.shape[0] if sample.ndim else 1
    return sample.reshape(rows, int(np.prod(sample.shape[1:], dtype=np.int64))).view(np.uint32)


def _md5(buf: np.ndarray) -> bytes:
    return hashlib.md5(buf, usedforsecurity=False).digest()


def _chain(shape: tuple[int, ...], frame_digests: list[bytes]) -> bytes:
    h = hashlib.md5(str(tuple(shape)).encode(), usedforsecurity=False)
    for d in frame_digests:
        h.update(d)
    return h.digest()


class RollingDigest:
    """:func:`map_digest` of the successive past-map stacks of one env, hashing each frame once.

    Why: an env's stack at step t + 1 is its stack at t moved on by one frame, so 7 of its 8
    frames were hashed a step ago. A frame equal, bit for bit, to the next frame of the last
    stack takes that frame's digest; any other (the new frame, every frame after a reset) is
    hashed. The digest is :func:`map_digest`'s whatever the stacks are (a test checks it).
    Measured on the 2-core AMD machine: 0.09-0.15 ms per (8, 80, 80) stack against 0.43-0.45 ms.
    """

    def __init__(self) -> None:
        self._last: np.ndarray | None = None  # the last stack's frames (a copy: callers may reuse buffers)
        self._last_digests: list[bytes] = []
        self._last_shape: tuple[int, ...] = ()

    def __call__(self, sample: np.ndarray) -> bytes:
        frames = _frames_of(sample)
        last = self._last if self._last_shape == np.shape(sample) else None
        digests = []
        for i, frame in enumerate(frames):
            if last is not None and i + 1 < len(last) and np.array_equal(frame, last[i + 1]):
                digests.append(self._last_digests[i + 1])
            else:
                digests.append(_md5(frame))
        self._last, self._last_digests, self._last_shape = frames.copy(), digests, np.shape(sample)
        return _chain(np.shape(sample), digests)


def remembered(f: Forecaster, max_gb: float) -> Forecaster:
    """``f`` behind a :class:`MemoForecaster` of ``max_gb`` GiB; the oracle, and any ``f`` when
    ``max_gb`` <= 0, as it is."""
    if max_gb <= 0 or is_oracle(f):
        return f
    return MemoForecaster(f, max_bytes=int(max_gb * 2**30))


class MaxForecaster:
    """The cell-wise larger of two forecasts: anyone either forecaster expects somewhere is there.

    Why: a planner that avoids the union of two beliefs fails only where both miss a person. On the
    500 test seeds at miss 0 the planners on CrowdMAC's dropouts-trained tracks head and on the
    coasting tracker collide on mostly different seeds (23 and 37 collisions that the other avoids),
    so their errors are in large part complementary. The price is caution: more cells look occupied.
    (Measured: it did not raise the planner's success; docs/navigation.md.) Both parts must forecast
    from what the robot observes (not the oracle).
    """

    t_obs = T_OBS
    t_pred = T_PRED

    def __init__(self, first: str | Forecaster, second: str | Forecaster, name: str = "max"):
        self.parts = (resolve_forecaster(first), resolve_forecaster(second))
        if any(f is None or is_oracle(f) for f in self.parts):
            raise ValueError(f"MaxForecaster needs two forecasters of the observations, got {first!r} and {second!r}")
        self.name = name
        self.needs_points = any(uses_points(f) for f in self.parts)

    def __call__(self, past: np.ndarray, points: list | None = None) -> np.ndarray:
        """Each part routed by ``run_forecast``: given the detections if it reads them and they are here."""
        past = check_past(past, self.t_obs)
        if points is not None and len(points) != past.shape[0]:
            raise ValueError(f"points for {len(points)} samples, maps for {past.shape[0]}")
        return np.maximum(*(run_forecast(f, past, points) for f in self.parts))  # (B, 12, H, W)

    forecast_with_points = __call__  # the name run_forecast calls when ``needs_points``


def _crowdmac(name: str = "crowdmac") -> Forecaster:
    """CrowdMAC on the ``sim`` weights, plain or with the head ``crowdmac.HEADS[name]`` names."""
    try:
        import crowdmac
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ValueError(f"forecaster={name!r} needs torch and the crowdmac package "
                         "(pip install -e '.[forecast]')") from exc
    # one model behind the three variants of a process (crowdmac.shared_base: the same numbers)
    return crowdmac.load_pretrained("sim", share_base=True, **crowdmac.HEADS[name])


def _lazy(module: str, attr: str) -> Callable[[], Forecaster]:
    def build() -> Forecaster:
        import importlib

        return getattr(importlib.import_module(module), attr)()

    return build


FORECASTERS: dict[str, Callable[[], Forecaster]] = {
    "persistence": PersistenceForecaster,
    "mean": MeanForecaster,
    "oracle": OracleForecaster,
    "crowdmac": _crowdmac,
    "crowdmac_refined": lambda: _crowdmac("crowdmac_refined"),  # + the conv refinement head (crowdmac.refine)
    # + a refinement head that also reads a coasting constant-velocity forecast of the detections
    "crowdmac_tracks": lambda: _crowdmac("crowdmac_tracks"),
    # the same head given the online tracker's forecast (constant_velocity_online) instead of the coasting one
    "crowdmac_tracks_given_online": lambda: _crowdmac("crowdmac_tracks_given_online"),
    # that head fine-tuned beside the online tracker (crowdmac.refine --tracker constant_velocity_online)
    "crowdmac_tracks_online": lambda: _crowdmac("crowdmac_tracks_online"),
    # the larger of the tracks head's and the online tracker's forecast, cell by cell
    "crowdmac_tracks_max_online": lambda: MaxForecaster("crowdmac_tracks", "constant_velocity_online",
                                                        name="crowdmac_tracks_max_online"),
    # the same head fine-tuned on persistent dropouts as well as iid misses (crowdmac.refine --miss-mode mixed)
    "crowdmac_tracks_dropouts": lambda: _crowdmac("crowdmac_tracks_dropouts"),
    # the larger of that head's and the coasting tracker's forecast, cell by cell (MaxForecaster)
    "crowdmac_tracks_dropouts_max_coast": lambda: MaxForecaster("crowdmac_tracks_dropouts", "constant_velocity_coast",
                                                                name="crowdmac_tracks_dropouts_max_coast"),
    # the tracks head's and the coasting tracker's forecast, the larger in each cell, at every step: what
    # forecast_every=3 with forecast_between="constant_velocity_coast" fuses, without the forecast's age
    "crowdmac_tracks_max_coast": lambda: MaxForecaster("crowdmac_tracks", "constant_velocity_coast",
                                                       name="crowdmac_tracks_max_coast"),
    "flow": _lazy("crowdnav_env.baselines", "FlowForecaster"),
    "constant_velocity": _lazy("crowdnav_env.baselines", "ConstantVelocityForecaster"),
    "constant_velocity_coast": _lazy("crowdnav_env.baselines", "CoastingCVForecaster"),
    # the same straight lines from tracks kept frame to frame through the window (predict, gate, assign, coast)
    "constant_velocity_online": _lazy("crowdnav_env.online_tracker", "OnlineTrackerForecaster"),
    # the coasting tracks moved by the simulator's own crowd model (social force), not in a straight line
    "social_force": _lazy("crowdnav_env.social_force_forecast", "SocialForceForecaster"),
    # the same, each person's desired velocity solved from the update instead of their mean velocity
    "social_force_fit": _lazy("crowdnav_env.social_force_fit", "SocialForceFitForecaster"),
    # the online tracker's tracks (constant_velocity_online) moved by that fitted social force
    "social_force_fit_online": _lazy("crowdnav_env.social_force_fit", "SocialForceFitOnlineForecaster"),
}


def resolve_forecaster(spec: str | Forecaster | None) -> Forecaster | None:
    """A name from :data:`FORECASTERS`, any object with the protocol, or None."""
    if spec is None:
        return None
    if isinstance(spec, str):
        if spec not in FORECASTERS:
            raise ValueError(f"unknown forecaster {spec!r}; valid choices: {sorted(FORECASTERS)} "
                             "or an object with t_obs, t_pred and __call__(past)")
        return FORECASTERS[spec]()
    if not isinstance(spec, Forecaster):
        raise ValueError(f"forecaster {spec!r} does not follow the Forecaster protocol "
                         "(needs t_obs, t_pred and __call__(past))")
    if spec.t_obs != T_OBS or spec.t_pred != T_PRED:
        raise ValueError(f"forecaster must map {T_OBS} past maps to {T_PRED} future maps; "
                         f"got t_obs={spec.t_obs}, t_pred={spec.t_pred}")
    return spec


def is_oracle(f: Forecaster | None) -> bool:
    return bool(getattr(f, "needs_true_future", False))


def uses_points(f: Forecaster | None) -> bool:
    """Whether ``f`` forecasts from the detector's points (``from_points``, or maps and points when
    it says ``needs_points``), not only from maps."""
    return hasattr(f, "from_points") or bool(getattr(f, "needs_points", False))


def run_forecast(f: Forecaster, past: np.ndarray, points: list | None = None) -> np.ndarray:
    """One batched forecast ``(B, t_pred, H, W)`` float32: the single place that decides the route.

    A forecaster with ``from_points`` (the trajectory route) gets ``points`` -- per batch item, the
    detections of each observed frame as ``(M_t, 2)`` map-pixel arrays -- when the caller has them;
    one that says ``needs_points`` (``crowdmac_tracks``) gets the maps and the points; everything
    else gets the maps. The env, the vector wrapper and the benchmark all call this.
    """
    if points is not None and getattr(f, "needs_points", False):
        return np.asarray(f.forecast_with_points(past, points), dtype=np.float32)
    if points is not None and uses_points(f):
        h, w = past.shape[2:]
        return np.stack([f.from_points(p, h, w) for p in points]).astype(np.float32, copy=False)
    return np.asarray(f(past), dtype=np.float32)
