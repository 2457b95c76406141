"""What every learned method's training shares, whatever its algorithm: checkpoint folders
(``checkpoints``), checkpoint selection on the validation split (``selection``), the check
against untrained and random-direction controls (``compare``), learning curves (``curves``),
where a submission keeps each track's weights (``tracks``) and how a run ships into it
(``shipping``).

Kept apart so that the methods' packages (``benchmark.dme_drl``, ``benchmark.mappo``) stand side
by side above it and never import each other; it imports neither. It builds on the simulator,
datasets, harness, scoring and the chart style; the methods' packages and the command line
import it, and the sandbox of a bundled method's policy holds ``tracks`` (its only import there).
"""
