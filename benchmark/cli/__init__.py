"""The ``mre-bench`` command line: one module per command group, each thin over the library.

``app`` holds the root command and registers the rest, each in a module of its own: ``run``,
``episode``, ``verify``, ``score``, ``check``, ``perf``, ``train``, and the groups ``dataset``,
``leaderboard`` and ``heldout``; ``console``, ``options`` and ``progress`` hold what they share.
Nothing imports the command line.

Modules here import only typer, rich, the standard library and ``benchmark.api.protocol`` at their
top; a command imports the library it runs inside its function, so ``--help`` and an argument
error load no numba, pydantic model, torch or matplotlib (``tests/test_startup.py`` checks it).
"""

from benchmark.cli.app import main

__all__ = ["main"]
