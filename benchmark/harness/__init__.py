"""Running and trusting submissions.

``submission`` (loading a folder, its manifest and code digest), ``runner`` (the full protocol,
resumable, in process or spread over workers), ``records`` (run records on disk), ``isolation``
(each robot's policy in a process of its own), ``conformance`` (the check a contributor runs),
``verify`` (replaying records) and ``pr_check`` (the pull-request check). Built on the simulator
and the datasets; imported by scoring, the leaderboard, the learned methods and the command line.
"""
