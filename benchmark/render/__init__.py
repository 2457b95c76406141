"""Figures of maps and episodes (PNG and GIF), apart from the dynamics.

Built on the simulator's maps and trajectories; used by the command line, the leaderboard and
the dataset sheets. Never imported by the simulator or the harness.
"""
