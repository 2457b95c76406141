"""The leaderboard: a static site built from a scores file and its run records.

:func:`build` writes it; ``mre-bench leaderboard build`` is the command; ``docs/leaderboard.md``
says what each page and figure shows. Built on scoring, the harness's records and the renderer;
imported by the learned methods' plots and the command line.
"""

from benchmark.leaderboard.builder import LeaderboardError, build, build_from_scores

__all__ = ["LeaderboardError", "build", "build_from_scores"]
