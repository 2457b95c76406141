"""The simulator of protocol v1: the world and everything needed to play one episode.

``maps`` (grids, checks, the clutter generator), ``kernels`` (compiled dynamics: moves with
action failure, scans, exchanges), ``schedule`` (seeded failure draws), ``world`` (the only
holder of the ground truth), ``watchdog`` (the decision time limit), ``episode`` (plays policies
in a world), ``trajectory`` (what an episode records), ``extras`` (goals, messages and every
robot's map per step, recorded for figures only) and ``metrics`` (what is measured from it).
It imports only :mod:`benchmark.api`; it never imports the harness, scoring, the leaderboard or
the command line. Policies never see it: they get observations built from it.
"""
