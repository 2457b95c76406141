"""Figures of maps and episodes (PNG and GIF), apart from the dynamics.

Built on the simulator's maps and trajectories; used by the command line, the leaderboard and
the dataset sheets. Never imported by the simulator or the harness.
"""

from benchmark.render.figures import (
    first_seen_steps,
    frame_steps,
    robot_colour,
    save_episode_gif,
    save_episode_png,
    save_map_png,
    save_map_sheet,
)

__all__ = [
    "first_seen_steps",
    "frame_steps",
    "robot_colour",
    "save_episode_gif",
    "save_episode_png",
    "save_map_png",
    "save_map_sheet",
]
