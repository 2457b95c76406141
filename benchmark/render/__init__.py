"""Figures of maps and episodes (PNG and GIF), apart from the dynamics.

Built on the simulator's maps, trajectories and figure extras (goals, messages, each robot's map
per step); used by the command line, the leaderboard and the dataset sheets. Drawing primitives
(``draw``, ``marks``) are kept apart from the layouts (``png``; ``gif`` with ``replay_parts`` and
``gif_file``; ``maps``). ``style`` is how every chart looks (the leaderboard's figures, the
learning curves, perf's plots), here so that each uses it by its public names. Never imported by
the simulator or the harness.
"""

from benchmark.render.draw import robot_colour
from benchmark.render.gif import frame_steps, save_episode_gif
from benchmark.render.maps import save_map_png, save_map_sheet
from benchmark.render.png import save_episode_png
from benchmark.render.sight import first_seen_steps
from benchmark.render.titles import EpisodeLabel

__all__ = [
    "EpisodeLabel",
    "first_seen_steps",
    "frame_steps",
    "robot_colour",
    "save_episode_gif",
    "save_episode_png",
    "save_map_png",
    "save_map_sheet",
]
