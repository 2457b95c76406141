"""Scores from run records: ``stats`` (pure statistics over declared array shapes, every bootstrap
with an explicit generator) and ``scores`` (validating records and scoring each condition into
``scores.json``). Built on the harness's records; imported by the leaderboard, the learned methods'
comparisons and the command line.
"""
