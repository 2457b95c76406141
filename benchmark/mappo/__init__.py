"""MAPPO (Yu et al. 2022) trained with TorchRL on the PettingZoo environment, as bundled in
``baselines/mappo``: a second learned baseline, trained with a MARL library nobody here wrote.

``config``: the training configuration (``training.toml``); ``inputs``: what the actor sees,
built from a protocol observation by the environment's own encoders; ``model``: the shared actor
(plain PyTorch, what ships); ``weights``: the shipped file; ``acting``: the benchmark policies
(trained actor, random direction); ``torchrl_parts``: the environment wrapper, the actor and
critic as TorchRL modules, the PPO loss; ``train``: the training loop, checkpoints, resume;
``curves``: its plot; ``compare``: the trained actor against its untrained and random-direction
controls. TorchRL and TensorDict are imported only by ``torchrl_parts`` and ``train`` (the
``marl`` extra), so the benchmark and the shipped policy need plain PyTorch only. It uses
``benchmark.envs`` and ``benchmark.learning`` (what every method's training shares), never
``benchmark.dme_drl``; only the command line and the bundled ``baselines/mappo`` submission
import it.
"""
