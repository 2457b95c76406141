"""Scores from run records: ``stats`` (pure statistics over declared array shapes, every bootstrap
with an explicit generator), ``seeds`` (the same over a method's several training runs: the
episodes' bootstrap and a t component over runs), ``student_t`` (its quantiles), ``coverage``
(the simulation that checks those intervals' coverage), ``draws`` (every resampling's generator,
from the episodes resampled), ``run_groups`` (which records are one method's runs),
``score_models`` (the schema of ``scores.json``), ``scores`` (validating records and scoring
each condition into it), ``coverage_curves`` (coverage by team distance), ``compare`` (two
records, paired), ``heldout``, ``letters`` and ``trust``. docs/statistics.md says what every
interval is. Built on the harness's records; imported by the leaderboard, the learned methods'
comparisons and the command line.
"""
