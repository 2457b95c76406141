"""A minimal Markdown renderer for the project's own documents (``docs/protocol.md``).

It knows what those documents use and nothing more: ATX headings, paragraphs, ``-`` lists
(items continued on indented lines), one-line HTML comments (left out), pipe tables (a ``|``
inside a code span stays in its cell),
fenced code blocks, and inline code, bold, italics, links and images. Every character of the
source is HTML-escaped first, so the output is safe whatever the text holds; links are made only
for http(s) addresses and in-page anchors, anything else is kept as its text; an image only where
the caller's ``image`` function gives it a path of the site (else its alt text is kept).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from html import unescape

from markupsafe import Markup, escape

_HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
_ITEM = re.compile(r"^-\s+(.*)$")
_RULE = re.compile(r"^\s*\|?\s*:?-{3,}:?\s*(\|\s*:?-{3,}:?\s*)*\|?\s*$")
_BOLD = re.compile(r"\*\*(.+?)\*\*")
_EM = re.compile(r"(?<![\w*])\*(?!\s)(.+?)(?<!\s)\*(?![\w*])")
_LINK = re.compile(r"\[([^\]]+)\]\(([^)\s]+)\)")
_IMAGE = re.compile(r"!\[([^\]]*)\]\(([^)\s]+)\)")
_COMMENT = re.compile(r"^\s*<!--.*-->\s*$")
"""A line that is one HTML comment (the generated claims' markers): not shown."""

Images = Callable[[str], str | None]
"""An image's source as written -> the site path it was copied to (None: not shown)."""


@dataclass
class Heading:
    level: int
    text: str
    anchor: str
    html: Markup


@dataclass
class Document:
    html: Markup
    headings: list[Heading] = field(default_factory=list)
    title: str = ""
    """The text of the first level-1 heading, when :func:`render` was asked to drop it."""


def anchor(text: str) -> str:
    """A heading's id: lowercase words joined by ``-``."""
    words = re.findall(r"[a-z0-9]+", text.lower())
    return "-".join(words) or "section"


def _plain(text: str, images: Images | None = None) -> str:
    """Escaped text with images, bold, italics and links applied (no code spans in it)."""
    out = str(escape(text))

    def image(m: re.Match[str]) -> str:
        src = images(unescape(m.group(2))) if images else None
        if src is None or not re.fullmatch(r"[a-z0-9_./-]+", src):
            return m.group(1)
        return f'<img class="doc-image" src="{src}" alt="{m.group(1)}">'

    out = _IMAGE.sub(image, out)
    out = _BOLD.sub(r"<strong>\1</strong>", out)
    out = _EM.sub(r"<em>\1</em>", out)

    def link(m: re.Match[str]) -> str:
        text, url = m.group(1), m.group(2)
        if re.match(r"^(https?://|#)", url):
            return f'<a href="{url}">{text}</a>'
        return text

    return _LINK.sub(link, out)


def inline(text: str, images: Images | None = None) -> Markup:
    """One line or paragraph of Markdown as HTML: code spans first, the rest around them."""
    parts = re.split(r"(`[^`]*`)", text)
    out = []
    for part in parts:
        if len(part) >= 2 and part.startswith("`") and part.endswith("`"):
            out.append(f"<code>{escape(part[1:-1])}</code>")
        else:
            out.append(_plain(part, images))
    return Markup("".join(out))


def _cells(row: str) -> list[str]:
    """The cells of a pipe-table row; pipes inside code spans do not split."""
    text = row.strip()
    text = text.removeprefix("|")
    if text.endswith("|") and not text.endswith("\\|"):
        text = text[:-1]
    cells: list[str] = []
    current: list[str] = []
    in_code = False
    for ch in text:
        if ch == "`":
            in_code = not in_code
        if ch == "|" and not in_code:
            cells.append("".join(current).strip())
            current = []
        else:
            current.append(ch)
    cells.append("".join(current).strip())
    return cells


def render(
    source: str, shift: int = 0, drop_title: bool = False, images: Images | None = None
) -> Document:
    """``source`` as HTML; headings are moved ``shift`` levels down (at most h6).

    With ``drop_title``, a first level-1 heading is left out of the HTML and returned as the
    document's title, for a page that gives the document a heading of its own. ``images`` places
    images (paragraphs only; none without it).
    """
    lines = source.splitlines()
    out: list[str] = []
    headings: list[Heading] = []
    used: set[str] = set()
    title, i = _title(lines) if drop_title else ("", 0)
    while i < len(lines):
        line = lines[i]
        if not line.strip() or _COMMENT.match(line):
            i += 1
            continue
        m = _HEADING.match(line)
        if line.startswith("```"):
            html, i = _fence(lines, i)
        elif m:
            h = _heading(m, shift, used)
            headings.append(h)
            html, i = f'<h{h.level} id="{h.anchor}">{h.html}</h{h.level}>', i + 1
        elif line.lstrip().startswith("|") and i + 1 < len(lines) and _RULE.match(lines[i + 1]):
            html, i = _table(lines, i)
        elif _ITEM.match(line):
            html, i = _list(lines, i)
        else:
            html, i = _paragraph(lines, i, images)
        out.append(html)
    return Document(Markup("\n".join(out)), headings, title)


# Each block below reads its lines from ``lines[i]`` on: returns its HTML and the next line's i.


def _title(lines: list[str]) -> tuple[str, int]:
    """The text of a first level-1 heading ("" if there is none), and the line after it."""
    i = 0
    while i < len(lines) and not lines[i].strip():
        i += 1
    first = _HEADING.match(lines[i]) if i < len(lines) else None
    if first and len(first.group(1)) == 1:
        return first.group(2), i + 1
    return "", i


def _fence(lines: list[str], i: int) -> tuple[str, int]:
    body = []
    i += 1
    while i < len(lines) and not lines[i].startswith("```"):
        body.append(lines[i])
        i += 1
    return f"<pre><code>{escape(chr(10).join(body))}</code></pre>", i + 1


def _heading(m: re.Match[str], shift: int, used: set[str]) -> Heading:
    """The heading ``m`` matched, with an id none of ``used`` has (added to it)."""
    level = min(len(m.group(1)) + shift, 6)
    text = m.group(2)
    base = anchor(text)
    ident, k = base, 2
    while ident in used:
        ident, k = f"{base}-{k}", k + 1
    used.add(ident)
    return Heading(level, text, ident, inline(text))


def _table(lines: list[str], i: int) -> tuple[str, int]:
    head = _cells(lines[i])
    i += 2
    rows = []
    while i < len(lines) and lines[i].lstrip().startswith("|"):
        rows.append(_cells(lines[i]))
        i += 1
    table = ["<table>", "<thead><tr>"]
    table += [f"<th>{inline(c)}</th>" for c in head]
    table.append("</tr></thead><tbody>")
    for row in rows:
        table.append("<tr>" + "".join(f"<td>{inline(c)}</td>" for c in row) + "</tr>")
    table.append("</tbody></table>")
    return "\n".join(table), i


def _list(lines: list[str], i: int) -> tuple[str, int]:
    items: list[list[str]] = []
    while i < len(lines):
        current = lines[i]
        item = _ITEM.match(current)
        if item:
            items.append([item.group(1)])
        elif current.startswith("  ") and current.strip() and items:
            items[-1].append(current.strip())
        else:
            break
        i += 1
    html = "<ul>\n" + "\n".join(f"<li>{inline(' '.join(it))}</li>" for it in items) + "\n</ul>"
    return html, i


def _paragraph(lines: list[str], i: int, images: Images | None = None) -> tuple[str, int]:
    para: list[str] = []
    while i < len(lines) and lines[i].strip():
        starts_block = (
            _HEADING.match(lines[i]) or _ITEM.match(lines[i]) or lines[i].startswith("```")
        )
        if para and (starts_block or lines[i].lstrip().startswith("|")):
            break
        if _COMMENT.match(lines[i]):
            break
        para.append(lines[i].strip())
        i += 1
    return f"<p>{inline(' '.join(para), images)}</p>", i
