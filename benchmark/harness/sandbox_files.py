"""What a sandbox is given besides the system and the package: its robot's copy of the
submission's files and the seed of numba's cache (this package's public kernels, and a
submission's own once a warm-up episode in the sandbox has compiled them)."""

from __future__ import annotations

import hashlib
import os
import re
import shutil
from collections.abc import Iterable
from pathlib import Path

from benchmark.harness.sandbox import PACKAGE, SandboxUnavailable


def stage_submission(folder: Path, files: Iterable[Path], stage: Path) -> Path:
    """Copy exactly ``files`` of the submission folder into ``stage``, readable by the
    sandbox's uid: a copy of its own per robot, so no two robots' sandboxes share an inode."""
    root = folder.resolve()
    stage.mkdir(parents=True, exist_ok=True)
    stage.chmod(0o755)
    for path in sorted(files):
        full = (root / path).resolve()
        if root not in full.parents:
            raise SandboxUnavailable(f"{root / path}: leaves the submission folder")
        target = stage / path
        for parent in reversed(target.relative_to(stage).parents):
            (stage / parent).mkdir(exist_ok=True)
            (stage / parent).chmod(0o755)
        shutil.copyfile(full, target)
        target.chmod(0o444)
        # the source's times too: numba's cache index is stamped with its file's mtime
        stat = full.stat()
        os.utime(target, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    return stage


def numba_seed(folder: Path, stage: Path, parts: tuple[str, ...] = ("api",)) -> Path:
    """Copy the compiled-code caches of this package's kernels (of its ``parts``: the public
    ones by default) into ``stage``, laid out as numba's cache directory, so a sandbox loads
    instead of compiling them. A submission's own caches are never copied: they lie outside its
    code digest (a cache is a pickle, and could make the same code behave otherwise); the
    runner seeds them from a warm-up episode played in the sandbox instead
    (:func:`seed_caches`). ``folder`` is unused, kept for callers."""
    del folder
    stage.mkdir(parents=True, exist_ok=True)
    stage.chmod(0o755)
    for part in parts:
        source_dir = PACKAGE / part
        cache = source_dir / "__pycache__"
        if not cache.is_dir():
            continue
        # numba's user-provided locator: CACHE_DIR / "<parent>_<sha1(absolute source dir)>".
        sub = stage / f"{source_dir.name}_{hashlib.sha1(str(source_dir).encode()).hexdigest()}"
        for entry in cache.iterdir():
            if entry.suffix in (".nbi", ".nbc") and entry.is_file():
                sub.mkdir(mode=0o755, exist_ok=True)
                shutil.copyfile(entry, sub / entry.name)
                (sub / entry.name).chmod(0o444)
    return stage


_CACHE_NAME = re.compile(r"[\w.-]+_[0-9a-f]{40}/[\w.-]+\.(nbi|nbc)")


def seed_caches(stage: Path, caches: dict[str, bytes]) -> int:
    """Add to the seed ``stage`` the caches a sandbox compiled (``<folder>_<sha1>/<file>``,
    nothing else, never over one already there); the number added. Sandboxes already running
    see them from their next episode on (the seed is bound, not copied)."""
    added = 0
    for name, data in sorted(caches.items()):
        if not _CACHE_NAME.fullmatch(name) or ".." in name:
            continue
        target = stage / name
        if target.exists():
            continue
        target.parent.mkdir(mode=0o755, exist_ok=True)
        target.parent.chmod(0o755)
        target.write_bytes(data)
        target.chmod(0o444)
        added += 1
    return added
