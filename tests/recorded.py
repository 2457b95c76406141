"""Observations robots received in a real episode: the maps kernels are checked on."""

from __future__ import annotations

from benchmark.api.policy import Action, Observation, PolicyFactory, RobotContext
from benchmark.sim.episode import EpisodeSpec, run_episode


def observations(factory: PolicyFactory, spec: EpisodeSpec) -> list[Observation]:
    """Every observation of the episode ``spec`` played by ``factory``'s policies, in order."""
    seen: list[Observation] = []

    def recording(ctx: RobotContext):
        policy = factory(ctx)

        class Recording:
            def act(self, obs: Observation) -> Action:
                seen.append(obs)
                return policy.act(obs)

        return Recording()

    result = run_episode(recording, spec)
    assert result.error is None, result.error
    return seen
