"""Speed measurements: ``simulator`` (team-steps per second of the simulator and the runner's
overhead, ``mre-bench perf``), ``scaling`` (every classic baseline's cost against map size,
``mre-bench perf --scaling``), ``tracks`` (per track and map size, ``mre-bench dataset speed``),
``learned`` (DME-DRL on floorplan-v1, ``mre-bench perf``), ``sandboxed`` (a submission's cost
per episode sandboxed and in process, ``mre-bench perf --sandboxed``) and ``environment`` (the
PettingZoo environment against the simulator it wraps, ``mre-bench perf``), and
``forget_timing`` (planning's ``FORGET`` candidates on training episodes, ``python -m``).
Built on everything below the command line; imported only by it.
"""
