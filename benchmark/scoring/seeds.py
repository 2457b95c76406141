"""Statistics over several independent training runs: pure functions over arrays of shape
(runs, maps, episodes per map), every bootstrap drawn from the generator passed in.

A learned method's result depends on its training seed as much as on the episodes it is tested
on (Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice"), so a method with
several runs is scored with both sources of variation in its interval. Every run plays the same
episodes, so runs and episodes are *crossed* factors, and the interval comes from a two-way
("pigeonhole", Owen 2007) bootstrap: each resample draws

1. within every map, as many episodes as that map has, with replacement (the stratified draw of
   :func:`benchmark.scoring.stats.bootstrap_means`, so a map's weight never changes), and
2. as many runs as there are, with replacement,

independently, and takes the statistic over every drawn run's scores on the drawn episodes. With
one run, step 2 draws nothing and every function here gives exactly the numbers of its one-run
counterpart in :mod:`benchmark.scoring.stats` (same generator, same draws), and flags that its
interval covers episodes only.

The interquartile mean (IQM) is rliable's: the mean of the middle 50 % of the pooled runs x
episodes scores, with ``floor(n / 4)`` scores cut from each end of the sorted ``n``
(``scipy.stats.trim_mean(x, 0.25)``). rliable itself is not used: its stratified bootstrap draws
runs within tasks and has no episode level, and it would add nine packages to the install.
"""

from __future__ import annotations

import numpy as np

from benchmark.scoring.stats import N_BOOTSTRAP, Estimate, Paired, bootstrap_means, mean_ci, paired


def _check(scores: np.ndarray, name: str = "scores") -> np.ndarray:
    a = np.asarray(scores, dtype=np.float64)
    if a.ndim != 3 or a.size == 0:
        raise ValueError(
            f"{name} must be a non-empty (runs, maps, episodes) array, got shape {a.shape}"
        )
    if np.isnan(a).any():
        raise ValueError(f"{name} holds NaN: a missing episode is never averaged away")
    return a


def iqm(values: np.ndarray, axis: int | None = None) -> np.ndarray | float:
    """The interquartile mean of every value (or along ``axis``): the mean of the sorted values
    left once ``floor(n / 4)`` are cut from each end."""
    a = np.asarray(values, dtype=np.float64)
    if axis is None:
        flat = np.sort(a, axis=None)
        cut = flat.size // 4
        return float(flat[cut : flat.size - cut].mean())
    ordered = np.sort(a, axis=axis)
    n = ordered.shape[axis]
    return np.take(ordered, np.arange(n // 4, n - n // 4), axis=axis).mean(axis=axis)


_CHUNK_VALUES = 1 << 22
"""Values gathered at once by the IQM's resamples: bounds its memory on large records."""


def _episode_picks(a: np.ndarray, rng: np.random.Generator, n_boot: int) -> np.ndarray:
    """int[n_boot, maps, per_map]: the episodes each resample draws within each map (the draw
    of ``stats.bootstrap_means``, in the same order)."""
    _, n_maps, per_map = a.shape
    return rng.integers(0, per_map, size=(n_boot, n_maps, per_map))


def _run_picks(n_runs: int, rng: np.random.Generator, n_boot: int) -> np.ndarray:
    """int[n_boot, runs]: the runs each resample draws (nothing drawn for one run)."""
    if n_runs == 1:
        return np.zeros((n_boot, 1), dtype=np.int64)
    return rng.integers(0, n_runs, size=(n_boot, n_runs))


def _run_means_at(a: np.ndarray, episodes: np.ndarray) -> np.ndarray:
    """float[n_boot, runs]: each run's mean over each resample's drawn episodes."""
    drawn = np.take_along_axis(a[None], episodes[:, None], axis=3)
    return drawn.mean(axis=(2, 3))


def _drawn_runs(run_means: np.ndarray, runs: np.ndarray) -> np.ndarray:
    return np.take_along_axis(run_means, runs, axis=1).mean(axis=1)


def bootstrap_run_means(
    scores: np.ndarray, rng: np.random.Generator, n_boot: int = N_BOOTSTRAP
) -> np.ndarray:
    """float[n_boot]: the mean of each two-way resample of ``scores`` (runs, maps, episodes)."""
    a = _check(scores)
    if a.shape[0] == 1:
        return bootstrap_means(a[0], rng, n_boot)
    episodes = _episode_picks(a, rng, n_boot)
    runs = _run_picks(a.shape[0], rng, n_boot)
    return _drawn_runs(_run_means_at(a, episodes), runs)


def _interval(point: float, boots: np.ndarray, alpha: float) -> Estimate:
    low, high = np.quantile(boots, [alpha / 2, 1 - alpha / 2])
    return Estimate(point, float(low), float(high))


def runs_mean_ci(
    scores: np.ndarray, rng: np.random.Generator, alpha: float = 0.05, n_boot: int = N_BOOTSTRAP
) -> Estimate:
    """The mean over every run's episodes and its two-way bootstrap interval; with one run,
    exactly :func:`benchmark.scoring.stats.mean_ci` of that run."""
    a = _check(scores)
    if a.shape[0] == 1:
        return mean_ci(a[0], rng, alpha, n_boot)
    return _interval(float(a.mean()), bootstrap_run_means(a, rng, n_boot), alpha)


def runs_iqm_ci(
    scores: np.ndarray, rng: np.random.Generator, alpha: float = 0.05, n_boot: int = N_BOOTSTRAP
) -> Estimate:
    """The IQM of the pooled runs x episodes scores and its two-way bootstrap interval (each
    resample's IQM over every drawn run's drawn episodes)."""
    a = _check(scores)
    episodes = _episode_picks(a, rng, n_boot)
    runs = _run_picks(a.shape[0], rng, n_boot)
    chunk = max(1, _CHUNK_VALUES // a.size)
    boots = np.empty(n_boot)
    for start in range(0, n_boot, chunk):
        stop = min(start + chunk, n_boot)
        drawn = np.take_along_axis(a[runs[start:stop]], episodes[start:stop, None], axis=3)
        boots[start:stop] = iqm(drawn.reshape(stop - start, -1), axis=1)
    return _interval(float(iqm(a)), boots, alpha)


def runs_paired(
    method: np.ndarray,
    reference: np.ndarray,
    rng: np.random.Generator,
    higher_is_better: bool,
    alpha: float = 0.05,
    n_boot: int = N_BOOTSTRAP,
) -> Paired:
    """Paired by episode: both arrays hold the same episodes in the same (maps, episodes) cells,
    each with its own runs. Each resample draws the episodes once for both methods (the pairing)
    and each method's runs apart; with one run each, exactly
    :func:`benchmark.scoring.stats.paired`. With several, ``won`` and ``tied`` are shares of
    (method run, reference run, episode) triples."""
    a, b = _check(method, "method"), _check(reference, "reference")
    if a.shape[1:] != b.shape[1:]:
        raise ValueError(f"paired scores need the same episodes, got {a.shape} and {b.shape}")
    if a.shape[0] == b.shape[0] == 1:
        return paired(a[0], b[0], rng, higher_is_better, alpha, n_boot)
    episodes = _episode_picks(a, rng, n_boot)
    runs_a = _run_picks(a.shape[0], rng, n_boot)
    runs_b = _run_picks(b.shape[0], rng, n_boot)
    boots = _drawn_runs(_run_means_at(a, episodes), runs_a) - _drawn_runs(
        _run_means_at(b, episodes), runs_b
    )
    d = a[:, None] - b[None, :]  # every method run against every reference run, per episode
    better = d > 0 if higher_is_better else d < 0
    ref_mean = float(b.mean())
    point = float(a.mean() - b.mean())
    return Paired(
        difference=_interval(point, boots, alpha),
        relative=point / ref_mean if ref_mean else float("nan"),
        won=float(better.mean()),
        tied=float((d == 0).mean()),
    )


def rank_runs(
    names: list[str],
    scores: dict[str, np.ndarray],
    rng: np.random.Generator,
    higher_is_better: bool,
    alpha: float = 0.05,
) -> list[tuple[int, str, bool]]:
    """:func:`benchmark.scoring.stats.rank_groups` over (runs, maps, episodes) arrays: a method
    shares the rank of the one above it when their run-aware paired difference cannot be told
    from zero. With one run each, exactly ``rank_groups``."""
    order = sorted(names, key=lambda n: float(np.mean(scores[n])), reverse=higher_is_better)
    ranked: list[tuple[int, str, bool]] = []
    for i, name in enumerate(order):
        if i == 0:
            ranked.append((1, name, False))
            continue
        above = order[i - 1]
        tied = not runs_paired(
            scores[name], scores[above], rng, higher_is_better, alpha
        ).distinguishable
        ranked.append((ranked[-1][0] if tied else i + 1, name, tied))
    return ranked
