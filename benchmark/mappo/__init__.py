"""MAPPO (Yu et al. 2022) as bundled in ``baselines/mappo``, trained with the paper's recipe on
the batched environment, in plain PyTorch.

``config``: the training configuration (``training.toml``); ``features``: what the networks
read (the egocentric image and sector numbers), built from a protocol observation with the
public interface alone; ``model``: the networks (the shared actor is what ships);
``weights``: the shipped file; ``acting``: the benchmark policies (sampled, greedy, random
direction); ``rollout``: collecting a batch from the batched environment; ``value_norm`` and
``ppo``: the update; ``validation``: playing the frozen validation episodes; ``train``: the
run, checkpoints, resume, selection; ``curves``: its plot; ``compare``: the trained actor
against its untrained and random-direction controls. The benchmark and the shipped policy
need PyTorch and the public interface only. It uses ``benchmark.envs`` and
``benchmark.learning`` (what every method's training shares), never ``benchmark.dme_drl``;
only the command line and the bundled ``baselines/mappo`` submission import it.
"""
