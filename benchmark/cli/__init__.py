"""The ``mre-bench`` command line: one module per command group, each thin over the library.

``app`` holds the root command and registers the rest, each in a module of its own: ``run``,
``episode``, ``verify``, ``score``, ``check``, ``perf``, ``train``, and the groups ``dataset``,
``leaderboard`` and ``heldout``; ``console``, ``options`` and ``progress`` hold what they share.
Nothing imports the command line.
"""

from benchmark.cli.app import main

__all__ = ["main"]
