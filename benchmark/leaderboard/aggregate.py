"""Every method across conditions and tracks at once, with its uncertainty: performance
profiles and the probability of improvement, as rliable defines them (Agarwal et al. 2021, "Deep
reinforcement learning at the edge of the statistical precipice", NeurIPS, section 4).

A *task* is one (track, condition). An episode's normalised score is its steps over the
reference's mean steps on that task (1 = as many steps as the reference on average; fewer is
better), so tasks whose step counts differ tenfold can be pooled.

- The **performance profile** of a method is rliable's score distribution,
  ``F(tau) = (1 / M) sum_m P(X_m <= tau)``: over the M tasks, each weighted equally, the share of
  its scores at most ``tau``. rliable's scores are runs' scores; here every episode of every
  training run is one (most methods have one run, and an episode is what the protocol measures).
- The **probability of improvement** of X over Y is rliable's ``P(X > Y) = (1 / M) sum_m
  P(X_m > Y_m)``, with ``P(X_m > Y_m)`` the Mann-Whitney statistic: the chance that a score drawn
  from X's on task m is better (fewer steps) than one drawn from Y's, ties counting one half.

Intervals are rliable's stratified bootstrap, here stratified by task and map: each resample
draws, within every map of every task, as many episodes as it has (the same episodes for every
method, so the pairing is kept), and each method's training runs with replacement; the 95 %
interval is the resamples' percentile interval. Every draw comes from the generator passed in;
:func:`data_rng` seeds one from the steps themselves, so the same records give the same figure.

Only tracks where every method has a record are pooled (a method missing from a task would be
scored on other tasks than the rest); the others are named (:attr:`Aggregate.left_out`).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from benchmark.leaderboard.letters_view import Arrays
from benchmark.scoring.scores import Ranking

N_RESAMPLES = 1000
"""Bootstrap resamples of the aggregate figures (their Monte Carlo error is well under 1 %)."""
TAUS = 121
"""Points of each performance profile."""


@dataclass
class Aggregate:
    methods: list[str]
    tasks: list[tuple[str, str]]
    reference: str
    taus: np.ndarray
    profiles: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]
    """method -> (F(tau), low, high) over :attr:`taus`."""
    leader: str
    """The method with the fewest normalised steps on average over the tasks."""
    mean_normalised: dict[str, float]
    improvement: dict[tuple[str, str], tuple[float, float, float]]
    """(X, Y) -> P(X better than Y), with its interval: every method against the reference, and
    the leader against every other method."""
    left_out: list[str] = field(default_factory=list)
    """Tracks not pooled, each with why."""


def data_rng(steps: dict[tuple[str, str, str], np.ndarray]) -> np.random.Generator:
    """A generator seeded from the data it resamples: every (track, condition, method) and its
    steps, in sorted order."""
    digest = hashlib.sha256()
    for key in sorted(steps):
        digest.update("\0".join(key).encode())
        a = np.ascontiguousarray(steps[key], dtype=np.float64)
        digest.update(repr(a.shape).encode() + a.tobytes())
    return np.random.default_rng(int.from_bytes(digest.digest()[:16], "big"))


def tasks_of(
    rankings: list[Ranking], arrays: dict[tuple[str, str], Arrays | None]
) -> tuple[list[str], list[tuple[str, str]], list[str]]:
    """(methods, tasks, tracks left out with why): the tracks on which every method of the
    best-covered track has readable steps."""
    by_track: dict[str, list[Ranking]] = {}
    for r in rankings:
        by_track.setdefault(r.dataset, []).append(r)

    def readable(track: str) -> set[str]:
        """The track's methods with the steps of every condition it ranks, of one shape."""
        names = {row.name for r in by_track[track] for row in r.rows}
        out = set()
        for n in names:
            steps = arrays.get((n, track)) or {}
            shapes = {steps[r.condition].shape[1:] for r in by_track[track] if r.condition in steps}
            if all(r.condition in steps for r in by_track[track]) and len(shapes) <= 1:
                out.add(n)
        return out

    if not by_track:
        return [], [], []
    widest = max(by_track, key=lambda t: (len(readable(t)), t))
    methods = readable(widest)
    kept = [t for t in by_track if readable(t) >= methods]
    left = [f"{t} (records of {len(readable(t))} of the {len(methods)} methods)"
            for t in by_track if t not in kept]  # fmt: skip
    tasks = [(t, r.condition) for t in kept for r in by_track[t]]
    return sorted(methods), tasks, left


def _picks(a: np.ndarray, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The episodes (n, maps, per_map) and runs (n, runs) of ``n`` resamples of ``a``."""
    runs, maps, per_map = a.shape
    episodes = rng.integers(0, per_map, size=(n, maps, per_map))
    drawn_runs = rng.integers(0, runs, size=(n, runs)) if runs > 1 else np.zeros((n, 1), int)
    return episodes, drawn_runs


def _histograms(a: np.ndarray, episodes: np.ndarray, runs: np.ndarray, top: int) -> np.ndarray:
    """float[n, top + 1]: each resample's share of scores at each whole number of steps."""
    n = episodes.shape[0]
    maps = np.arange(a.shape[1])[None, None, :, None]
    drawn = a[runs[:, :, None, None], maps, episodes[:, None, :, :]]  # n, runs, maps, per_map
    flat = np.rint(drawn).astype(np.int64).reshape(n, -1)
    offsets = (np.arange(n) * (top + 1))[:, None]
    counts = np.bincount((flat + offsets).ravel(), minlength=n * (top + 1))
    return counts.reshape(n, top + 1) / flat.shape[1]


def _better(hx: np.ndarray, hy: np.ndarray) -> np.ndarray:
    """P(X < Y) + P(X = Y) / 2 per row, from the two histograms over whole steps."""
    above_y = 1.0 - np.cumsum(hy, axis=1)  # P(Y > s)
    return (hx * above_y).sum(axis=1) + 0.5 * (hx * hy).sum(axis=1)


def aggregate(
    rankings: list[Ranking], arrays: dict[tuple[str, str], Arrays | None], reference: str,
    rng: np.random.Generator | None = None, n_resamples: int = N_RESAMPLES,
) -> Aggregate | None:  # fmt: skip
    """The aggregate view of every pooled task (None with fewer than two methods or no
    reference); ``rng`` defaults to :func:`data_rng` of the pooled steps."""
    methods, tasks, left = tasks_of(rankings, arrays)
    if len(methods) < 2 or reference not in methods:
        return None
    steps = {(t, c, m): arrays[m, t][c] for t, c in tasks for m in methods}  # type: ignore[index]
    if any(steps[t, c, m].shape[1:] != steps[t, c, reference].shape[1:] for t, c, m in steps):
        return None  # records of other episodes than the reference's: nothing to pair
    rng = rng or data_rng(steps)
    bases = {(t, c): float(steps[t, c, reference].mean()) for t, c in tasks}
    norm = {m: float(np.mean([steps[t, c, m].mean() / bases[t, c] for t, c in tasks]))
            for m in methods}  # fmt: skip
    leader = min(methods, key=lambda m: (norm[m], m))
    top_tau = max(float(steps[k].max()) / bases[k[:2]] for k in steps)
    taus = np.linspace(0.0, top_tau, TAUS)
    pairs = [(m, reference) for m in methods if m != reference]
    pairs += [(leader, m) for m in methods if m != leader and (leader, m) not in pairs]
    prof = {m: (np.zeros(TAUS), np.zeros((n_resamples, TAUS))) for m in methods}
    poi: dict[tuple[str, str], tuple[float, np.ndarray]] = {
        p: (0.0, np.zeros(n_resamples)) for p in pairs
    }
    for t, c in tasks:
        shape = steps[t, c, reference].shape[1:]
        top = int(max(steps[t, c, m].max() for m in methods))
        episodes, _ = _picks(steps[t, c, reference], rng, n_resamples)
        full = np.broadcast_to(np.arange(shape[1]), (1, *shape))
        hist, point = {}, {}
        for m in methods:
            a = steps[t, c, m]
            _, runs = _picks(a, rng, n_resamples)
            hist[m] = _histograms(a, episodes, runs, top)
            point[m] = _histograms(a, full, np.arange(a.shape[0])[None], top)
            at = np.minimum(np.floor(taus * bases[t, c] + 1e-9).astype(int), top)
            prof[m][0][:] += np.cumsum(point[m], axis=1)[0, at] / len(tasks)
            prof[m][1][:] += np.cumsum(hist[m], axis=1)[:, at] / len(tasks)
        for x, y in pairs:
            value, boots = poi[x, y]
            poi[x, y] = (value + float(_better(point[x], point[y])[0]) / len(tasks),
                         boots + _better(hist[x], hist[y]) / len(tasks))  # fmt: skip
    profiles = {}
    for m, (f, b) in prof.items():
        low, high = np.quantile(b, [0.025, 0.975], axis=0)
        profiles[m] = (f, low, high)
    improvement = {}
    for p, (v, b) in poi.items():
        low, high = np.quantile(np.clip(b, 0.0, 1.0), [0.025, 0.975])
        improvement[p] = (min(max(float(v), 0.0), 1.0), float(low), float(high))
    return Aggregate(methods, tasks, reference, taus, profiles, leader, norm, improvement, left)
