"""Experiment: how much of the planner's gap at 30% misses could a better tracker close?

    python benchmarks/experiments/tracking_ceiling.py --seeds 0-199 --miss-rate 0.3 --json runs/ceiling.json
    python benchmarks/experiments/tracking_ceiling.py --plot docs/records/tracking_ceiling.json   # the figure

The planner `forecast_mpc_constant_velocity_online_tuned` collides 17.2% at 30% per-frame misses on
the test seeds and 4.0% at miss 0, where the true future gives 1.0%. This runs the same planner (same
caution, same straight-line forecast drawn from tracks; ``--mover`` below changes the forecast) on
tracks given more and more ground truth, on the same seeds, so each step's effect is paired:

* ``online``: the online tracker on the detections (`crowdnav_env/online_tracker.py`), the baseline;
* ``ids``: tracks built from each detection's true identity (`CrowdNavEnv.detection_ids`), i.e. with
  perfect data association, and otherwise the online tracker's rules: velocity from the last two
  detections, a missed track coasting 3 frames, a track seen once kept only while it is seen;
* ``ids+position_now``: those tracks, with every tracked person placed where they truly are now
  (`CrowdNavEnv.true_positions`), velocities still from the detections;
* ``ids+frame_now``: the latest frame without misses (everyone in it detected, older frames as
  detected), so the velocity of a person missed just now also runs up to where they are now.

The last two read what no detector reports (where the people missed in the latest frame are): they
bound what a tracker of these detections could give this planner, not something an agent could use.

The ``mend_*`` variants are partial oracles: the online tracker's tracks with one kind of its
failures mended from the identity tracks (a track within ``MATCH_PX`` of an identity track is the
same person), to show which failures cost collisions:

* ``mend_standing``: a track without velocity (just opened: its person's track broke) gets the
  identity track's velocity;
* ``mend_velocity``: a moving track whose velocity is off by more than ``VELOCITY_OK_PX_PER_FRAME`` gets it;
* ``mend_missing``: an identity track with no online track near it is added;
* ``mend_spurious``: an online track with no identity track near it is removed;
* ``mend_all``: all four.
A pedestrian's index is reused when they respawn on the far side, so an identity's history is cut at
any jump faster than ``TELEPORT_PX_PER_FRAME`` per frame.

``--mover social_force_fit`` moves every variant's tracks on by the fitted social force instead of a
straight line (``social_force_fit_online``), with that planner's own caution
(``forecast_mpc_social_force_fit_online_tuned``): the same ceiling for the better forecast. The
desired velocities are still solved from histories re-linked from the detections
(``SocialForceForecaster.follow_back``), not from the identities: the identities fix the tracks now.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from agents.evaluate import mcnemar_exact, parse_seeds, run_episode, seed_chunks, wilson
from agents.planners import make_planner
from agents.workers import spawn_map
from crowdnav_env.env import CrowdNavEnv
from crowdnav_env.forecasters import resolve_forecaster
from crowdnav_env.online_tracker import OnlineTrackerForecaster

PLANNER = "forecast_mpc_constant_velocity_online_tuned"
# how the tracks are moved on -> (the planner with its own caution, its forecaster: an online tracker that draws)
MOVERS = {"straight": (PLANNER, "constant_velocity_online"),
          "social_force_fit": ("forecast_mpc_social_force_fit_online_tuned", "social_force_fit_online")}
VARIANTS = ("online", "ids", "ids+position_now", "ids+frame_now")
MENDS = ("mend_standing", "mend_velocity", "mend_missing", "mend_spurious", "mend_all")
MATCH_PX = 1.0  # an online track this close to an identity track is taken to be that person
MEND_KINDS = {"standing", "velocity", "missing", "spurious"}
VELOCITY_OK_PX_PER_FRAME = 0.5  # (0.25 m/s): a velocity further off than this is wrong
COAST_FRAMES = OnlineTrackerForecaster().coast_frames  # the identity tracks coast as the online tracker's
TELEPORT_PX_PER_FRAME = 6.0  # faster than anyone walks (2.2 m/s is 4.4 px a frame), so a respawn


def identity_tracks(frames: list[np.ndarray], ids: list[np.ndarray], now: tuple[np.ndarray, np.ndarray] | None = None,
                    position_now: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Positions now and velocities (px, px/frame) of the tracks given each detection's identity.

    ``frames`` / ``ids``: per observed frame the detections (M_t, 2) px and who each is (-1: false
    positive, dropped). ``now``: (positions (N, 2) px, ids (N,)) of everyone present now; with
    ``position_now`` only the position now is taken from it, else it replaces the latest frame."""
    if now is not None and not position_now:
        frames, ids = frames[:-1] + [now[0]], ids[:-1] + [now[1]]
    last = len(frames) - 1
    hist: dict[int, list[tuple[int, np.ndarray]]] = {}
    for t, (pts, who) in enumerate(zip(frames, ids, strict=True)):
        for p, i in zip(np.asarray(pts, dtype=np.float64).reshape(-1, 2), who, strict=True):
            if i < 0:
                continue
            h = hist.setdefault(int(i), [])
            if h and np.hypot(*(p - h[-1][1])) > TELEPORT_PX_PER_FRAME * (t - h[-1][0]):
                h.clear()  # respawned: a new person under the same index
            h.append((t, p))
    where_now = {} if now is None or not position_now else dict(zip(now[1].tolist(), now[0]))
    pos, vel = [], []
    for i, h in hist.items():
        t1, p1 = h[-1]
        gap = last - t1
        if len(h) == 1:
            if gap:  # seen once, not in the latest frame: dropped, as the online tracker's one-offs
                continue
            v = np.zeros(2)
        else:
            if gap > COAST_FRAMES:
                continue
            t0, p0 = h[-2]
            v = (p1 - p0) / (t1 - t0)
        now_i = where_now.get(i)
        if now_i is not None and np.hypot(*(now_i - p1)) <= TELEPORT_PX_PER_FRAME * max(gap, 1):  # not respawned since
            pos.append(now_i)
        else:
            pos.append(p1 + gap * v)
        vel.append(v)
    return np.array(pos).reshape(-1, 2), np.array(vel).reshape(-1, 2)


def mend(pos: np.ndarray, vel: np.ndarray, ref_pos: np.ndarray, ref_vel: np.ndarray, kinds: set[str],
         match_px: float = MATCH_PX) -> tuple[np.ndarray, np.ndarray]:
    """The online tracks ``pos``, ``vel`` (px, px/frame) with the failures ``kinds`` (``standing``,
    ``velocity``, ``missing``, ``spurious``) mended from the identity tracks ``ref_pos``, ``ref_vel``;
    an online track within ``match_px`` of an identity track is taken to be that person.

    Why one kind at a time: mending one and leaving the rest shows what that failure alone costs the
    planner, which is what a tracker developer needs to know before choosing what to improve."""
    unknown = set(kinds) - MEND_KINDS
    if unknown:
        raise ValueError(f"unknown failure kinds {sorted(unknown)}; valid: {sorted(MEND_KINDS)}")
    pos, vel = pos.copy(), vel.copy()
    d = np.hypot(ref_pos[:, None, 0] - pos[None, :, 0], ref_pos[:, None, 1] - pos[None, :, 1])  # (R, O)
    has_near = (d < match_px).any(1)  # (R,); all False when there are no online tracks
    for i in np.flatnonzero(has_near):  # the nearest online track of each identity track near one
        j = int(np.argmin(d[i]))
        standing = not vel[j].any()
        wrong = np.hypot(*(vel[j] - ref_vel[i])) > VELOCITY_OK_PX_PER_FRAME
        if (standing and "standing" in kinds) or (not standing and wrong and "velocity" in kinds):
            vel[j] = ref_vel[i]
    keep = (d < match_px).any(0) if "spurious" in kinds else np.ones(len(pos), bool)  # (O,)
    pos, vel = pos[keep], vel[keep]
    if "missing" in kinds:
        pos, vel = np.concatenate([pos, ref_pos[~has_near]]), np.concatenate([vel, ref_vel[~has_near]])
    return pos, vel


class CeilingEnv(CrowdNavEnv):
    """CrowdNav-v0 whose ``obs["forecast"]`` is the forecast of :func:`identity_tracks` (or, for a
    ``mend_*`` variant, of the online tracker's tracks mended from them), moved on as ``mover`` says
    (:data:`MOVERS`: a straight line, or the fitted social force)."""

    def __init__(self, variant: str, match_px: float = MATCH_PX, mover: str = "straight", **kwargs) -> None:
        valid = VARIANTS[1:] + MENDS
        if variant not in valid:
            raise ValueError(f"variant {variant!r}; valid: {valid}")
        if not match_px > 0:
            raise ValueError(f"match_px={match_px!r}: must be > 0")
        if mover not in MOVERS:
            raise ValueError(f"mover {mover!r}; valid: {sorted(MOVERS)}")
        super().__init__(**kwargs)
        self.variant, self.match_px = variant, float(match_px)
        self.tracker = resolve_forecaster(MOVERS[mover][1])
        assert isinstance(self.tracker, OnlineTrackerForecaster)  # identity_tracks copies its coasting rules

    def _observation(self) -> dict[str, np.ndarray]:
        obs = super()._observation()
        if self.variant.startswith("mend_"):
            frames = self.detections_px()
            pos, vel, _ = self.tracker.tracks(frames)
            kinds = MEND_KINDS if self.variant == "mend_all" else {self.variant[5:]}
            pos, vel = mend(pos, vel, *identity_tracks(frames, self.detection_ids()), kinds, self.match_px)
            return {**obs, "forecast": self._draw(frames, pos, vel)}
        now = None
        if self.variant != "ids":
            pos_m, active = self.true_positions()
            present = np.flatnonzero(active)
            now = (self.grid.world_to_px(pos_m[present]), present)
        frames = self.detections_px()
        pos, vel = identity_tracks(frames, self.detection_ids(), now, position_now=self.variant == "ids+position_now")
        return {**obs, "forecast": self._draw(frames, pos, vel)}

    def _draw(self, frames: list[np.ndarray], pos: np.ndarray, vel: np.ndarray) -> np.ndarray:
        """Tracks (px, px/frame) as forecast maps, drawn (and moved on) by ``self.tracker``."""
        return self.tracker.draw(frames, pos, vel, None, self.grid.size_px, self.grid.size_px)


_JOB: dict = {}


def _init(variant: str, miss_rate: float, miss_mode: str, match_px: float, mover: str = "straight") -> None:
    planner, forecaster = MOVERS[mover]
    _JOB["planner"] = make_planner(planner)
    kw = {"miss_rate": miss_rate, "miss_mode": miss_mode}
    _JOB["env"] = (CrowdNavEnv(forecaster=forecaster, **kw) if variant == "online"
                   else CeilingEnv(variant, match_px=match_px, mover=mover, **kw))


def _run(seeds: list[int]) -> list[dict]:
    return [run_episode(_JOB["env"], _JOB["planner"], s) for s in seeds]


LABELS = {"online": "online tracker (links detections itself)", "ids": "perfect association",
          "ids+position_now": "+ where the tracked are now", "ids+frame_now": "+ the latest frame complete"}


def read_runs(path: Path) -> list[dict]:
    """The runs of a records file (a list of runs, as ``--json`` writes them; one run alone is taken
    too); ValueError naming the file if it is not one."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable JSON file ({exc})") from None
    runs = [data] if isinstance(data, dict) else data
    need = {"seeds", "miss_mode", "miss_rate", "variants"}
    if not isinstance(runs, list) or not all(isinstance(r, dict) and need <= set(r) for r in runs):
        raise ValueError(f"{path}: not a tracking_ceiling records file (each run needs the keys {sorted(need)})")
    return runs


def plot(records_path: Path, out: Path, seeds: str = "1000-1499") -> Path:
    """Collision rate against iid miss rate, one line per variant, from a records file (:func:`read_runs`),
    with 95% Wilson intervals; the oracle planner's level is not drawn (1.0%)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [r for r in read_runs(records_path)
            if r["seeds"] == seeds and r["miss_mode"] == "iid" and r.get("planner", PLANNER) == PLANNER]
    if not runs:
        raise ValueError(f"{records_path}: no iid runs on seeds {seeds}")
    runs.sort(key=lambda r: r["miss_rate"])
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for v in VARIANTS:
        pts = [(r["miss_rate"], r["variants"][v]["rates"]["collision"], r["variants"][v]["collision_ci"])
               for r in runs if v in r["variants"]]
        x, y, ci = [p[0] for p in pts], [100 * p[1] for p in pts], [p[2] for p in pts]
        err = [[yy - 100 * c[0] for yy, c in zip(y, ci)], [100 * c[1] - yy for yy, c in zip(y, ci)]]
        ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label=LABELS[v])
    ax.set_xlabel("miss rate (each person, each frame)")
    ax.set_ylabel("collisions (%)")
    ax.set_title(f"{PLANNER}, seeds {seeds}", fontsize=9)
    ax.set_xticks([r["miss_rate"] for r in runs])
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="0-199", help="episode seeds, e.g. 0-199 (validation) or 1000-1499 (test)")
    ap.add_argument("--miss-rate", type=float, default=0.3)
    ap.add_argument("--miss-mode", default="iid", choices=("iid", "track"),
                    help="per-frame misses, or persistent dropouts (CrowdNavEnv's miss_mode)")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS + MENDS,
                    help="which tracks (the first is paired with the others if it is 'online')")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--match-px", type=float, default=MATCH_PX,
                    help="mend_* variants: an online track this close (px) to an identity track is that person")
    ap.add_argument("--mover", default="straight", choices=sorted(MOVERS),
                    help="how the tracks are moved on: a straight line, or the fitted social force "
                         "(social_force_fit_online, with its planner's own caution)")
    ap.add_argument("--json", type=Path, help="write this run (every variant's rates and per-seed outcomes) here, "
                    "as a list of one run: the format of docs/records/tracking_ceiling.json")
    ap.add_argument("--plot", type=Path, metavar="RECORDS",
                    help="only draw RECORDS (a list of runs) as collisions against miss rate, next to it as .png")
    args = ap.parse_args(argv)
    if args.plot:
        print(f"wrote {plot(args.plot, args.plot.with_suffix('.png'))}")
        return {}
    seeds = parse_seeds(args.seeds)
    command = (f"python benchmarks/experiments/tracking_ceiling.py --seeds {args.seeds} --miss-rate {args.miss_rate:g}"
               + (f" --miss-mode {args.miss_mode}" if args.miss_mode != "iid" else "")
               + (f" --variants {' '.join(args.variants)}" if list(args.variants) != list(VARIANTS) else "")
               + (f" --match-px {args.match_px:g}" if args.match_px != MATCH_PX else "")
               + (f" --mover {args.mover}" if args.mover != "straight" else "") + " --json OUT")
    planner = MOVERS[args.mover][0]
    out = {"planner": planner, "mover": args.mover, "miss_mode": args.miss_mode, "miss_rate": args.miss_rate,
           "seeds": args.seeds, "match_px": args.match_px, "command": command, "variants": {}}
    job = (args.miss_rate, args.miss_mode, args.match_px, args.mover)
    for v in args.variants:
        parts = spawn_map(_run, seed_chunks(seeds, args.workers), args.workers, _init, (v, *job),
                          desc=v, unit="episode", total=len(seeds), count=len)
        eps = [e for p in parts for e in p]
        n = len(eps)
        rates = {k: sum(e["outcome"] == k for e in eps) / n for k in ("collision", "success", "timeout")}
        out["variants"][v] = {"rates": rates, "collision_ci": wilson(round(rates["collision"] * n), n),
                              "outcomes": "".join(e["outcome"][0] for e in eps)}  # c / s / t per seed, in order
    base = out["variants"].get("online")
    print(f"{planner} at {args.miss_mode} miss {args.miss_rate}, seeds {args.seeds}")
    print("| tracks | collision | success | timeout | collisions only here / only online (p) |")
    print("|---|---|---|---|---|")
    for v, r in out["variants"].items():
        rt, ci = r["rates"], r["collision_ci"]
        pair = ""
        if base is not None and v != "online":
            test = mcnemar_exact([o == "c" for o in r["outcomes"]], [o == "c" for o in base["outcomes"]])
            r["vs_online"] = test
            pair = f"{test['a_only']} / {test['b_only']} (p = {test['p_value']:.2g})"
        rates_text = f"{rt['collision']:.1%} [{ci[0]:.1%}, {ci[1]:.1%}] | {rt['success']:.1%} | {rt['timeout']:.1%}"
        print(f"| {v} | {rates_text} | {pair} |")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps([out], indent=1))
    return out


if __name__ == "__main__":
    main()
