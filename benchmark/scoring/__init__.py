"""Scores from run records: ``stats`` (pure statistics over declared array shapes, every bootstrap
with an explicit generator), ``seeds`` (the same over a method's several training runs),
``run_groups`` (which records are one method's runs), ``score_models`` (the schema of
``scores.json``) and ``scores`` (validating records and scoring each condition into it). Built
on the harness's records; imported by the leaderboard, the learned methods' comparisons and the
command line.
"""
