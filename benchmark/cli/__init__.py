"""The ``mre-bench`` command line: one module per command group, each thin over the library.

``app`` holds the root command and the run/episode/verify/score commands; ``check``, ``dataset``,
``leaderboard`` and ``train`` their groups; ``progress`` the shared progress bar. Nothing imports
the command line.
"""

from benchmark.cli.app import main

__all__ = ["main"]
