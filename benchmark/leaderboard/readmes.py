"""A method's own documentation on the site: the ``README.md`` of its submission folder rendered
as ``readme-<name>.html``, with the images it shows (its learning curves, for a trained method)
copied into ``plots/``.

The README is the submission's text: it goes through :mod:`benchmark.leaderboard.markdown`,
which escapes every character; only raster images (PNG, JPEG, GIF) inside the submission's own
folder, of at most :data:`MAX_IMAGE_BYTES`, are copied, under names the site makes.
"""

from __future__ import annotations

import hashlib
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from pydantic import ValidationError

from benchmark.harness.records import RecordError, read_provenance
from benchmark.harness.verify import resolve_submission
from benchmark.leaderboard import markdown
from benchmark.leaderboard.text import PLOTS, slug
from benchmark.scoring.scores import Entry

README = "README.md"
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".gif")
MAX_IMAGE_BYTES = 2 << 20


def readme_page(name: str) -> str:
    return f"readme-{slug(name)}.html"


@dataclass
class ReadmeView:
    name: str
    page: str
    doc: markdown.Document
    images: dict[str, str] = field(default_factory=dict)
    """Source path as the README writes it -> the copy's path in the site."""

    def images_under(self, folder: str) -> list[tuple[str, str]]:
        """(source, site path) of the images the README shows from ``folder/``."""
        return [(s, p) for s, p in self.images.items() if s.startswith(f"{folder}/")]


def _folder(entry: Entry, records_root: Path) -> Path | None:
    try:
        return resolve_submission(read_provenance(records_root / entry.record), None)
    except (RecordError, OSError, ValidationError):
        return None


def method_readme(
    name: str, entries: list[Entry], records_root: Path, work: Path
) -> ReadmeView | None:
    """The README of ``name``'s submission folder, rendered, its images copied; None without."""
    folder = next((f for e in entries if (f := _folder(e, records_root)) is not None), None)
    if folder is None or not (folder / README).is_file():
        return None
    root = folder.resolve()
    images: dict[str, str] = {}

    def image(source: str) -> str | None:
        path = (root / source).resolve()
        if (root not in path.parents or path.suffix.lower() not in IMAGE_SUFFIXES
                or not path.is_file() or path.stat().st_size > MAX_IMAGE_BYTES):  # fmt: skip
            return None
        digest = hashlib.sha256(source.encode()).hexdigest()[:10]
        target = f"{PLOTS}/readme-{slug(name)}-{digest}{path.suffix.lower()}"
        shutil.copyfile(path, work / target)
        images[source] = target
        return target

    text = (folder / README).read_text(encoding="utf-8", errors="replace")
    doc = markdown.render(text, shift=1, drop_title=True, images=image)
    return ReadmeView(name, readme_page(name), doc, images)
