"""DME-DRL (He et al. 2020): MADDPG over frontier directions, as bundled in ``baselines/dme_drl``.

``sectors``: the action (a direction) and the frontier target it selects; ``features``: what the
actor sees; ``model``: the actor and critic networks; ``inference``: the actor's test-time forward
pass, frame by frame; ``controller``: a robot's decision loop, shared by training and evaluation;
``team``: that loop for K episodes at once, as arrays; ``goal_env``: the batched environment
with goal cells as actions; ``replay`` and ``maddpg``: the learning algorithm; ``config``: the
training configuration; ``collect``: the training's experience, K episodes at once; ``train``:
the training loop; ``validation``: checkpoint selection's episodes, many at once; ``curves``: its
plots; ``compare``: the learned actor against its
untrained and random-direction controls. It trains on ``benchmark.envs`` and builds on
``benchmark.learning`` (what every method's training shares), never on ``benchmark.mappo``;
only the command line and the bundled ``baselines/dme_drl`` submission import it.
"""
