"""The repository's own assumptions document: every citation of it resolves, nothing cites a file outside.

Code, tests and output cite ``docs/assumptions.md §N`` (optionally ``§N item K`` or ``§N-K``, and chains
such as ``§2.2 and §10``). Each ``§N`` must be a heading of the document and each item an entry of
that section (a numbered list item ``K.`` or a table row ``| K |``), so a renumbering or a deleted
section cannot leave dangling references behind.
"""

from __future__ import annotations

import re
import subprocess
from functools import lru_cache
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "assumptions.md"
CITATION = "docs/assumptions.md"
# the old, external reference document; spelled in two parts so this file does not cite it itself
FORBIDDEN = "DOMAIN" + ".md"
SKIP_DIRS = {".git", "__pycache__", "_build", "results", "out", ".pytest_cache", "build", "dist"}

_NUM = r"§(\d+(?:\.\d+)?)(?:-(\d+)|\s+item\s+(\d+))?"
_FIRST = re.compile(r"\s+" + _NUM)
_NEXT = re.compile(r"\s*(?:,|and|or|/|&)\s*" + _NUM)
_HEADING = re.compile(r"^(#+)\s+§(\d+(?:\.\d+)?)\b")


def repository_files() -> list[Path]:
    """Tracked and untracked-but-not-ignored files (a plain walk outside a git checkout)."""
    try:
        out = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT, check=True,
                             capture_output=True).stdout.decode()
        files = [ROOT / p for p in out.split("\0") if p]
    except (OSError, subprocess.CalledProcessError):
        files = [p for p in ROOT.rglob("*") if p.is_file()]
    return [p for p in files if p.is_file() and not SKIP_DIRS.intersection(p.relative_to(ROOT).parts)
            and not any(part.endswith(".egg-info") for part in p.relative_to(ROOT).parts)]


def _text(path: Path) -> str | None:
    try:
        return path.read_text(encoding="utf-8")
    except (UnicodeDecodeError, OSError):
        return None


@lru_cache(maxsize=1)
def sections() -> dict[str, str]:
    """``{"1.5": body}``: every numbered heading of the document and its text up to the next heading."""
    out: dict[str, str] = {}
    current: str | None = None
    for line in DOC.read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            m = _HEADING.match(line)
            current = m.group(2) if m else None
            if current is not None:
                assert current not in out, f"section §{current} appears twice in {DOC.name}"
                out[current] = ""
            continue
        if current is not None:
            out[current] += line + "\n"
    return out


def has_item(section: str, item: str) -> bool:
    body = sections()[section]
    return bool(re.search(rf"^\s*{item}\.\s", body, re.M) or re.search(rf"^\|\s*{item}\s*\|", body, re.M))


def citations(text: str, start_pattern: str = CITATION) -> list[tuple[int, str, str | None]]:
    """(offset, section, item) of every citation in ``text``, chains included."""
    found = []
    for m in re.finditer(re.escape(start_pattern), text):
        pos = m.end()
        first = _FIRST.match(text, pos)
        if not first:
            continue
        found.append((m.start(), first.group(1), first.group(2) or first.group(3)))
        pos = first.end()
        while (nxt := _NEXT.match(text, pos)):
            found.append((m.start(), nxt.group(1), nxt.group(2) or nxt.group(3)))
            pos = nxt.end()
    return found


def _problems(path: Path, text: str, cites: list[tuple[int, str, str | None]]) -> list[str]:
    bad = []
    for offset, section, item in cites:
        line = text.count("\n", 0, offset) + 1
        where = f"{path.relative_to(ROOT)}:{line}"
        if section not in sections():
            bad.append(f"{where}: §{section} is not a heading of {DOC.name}")
        elif item is not None and not has_item(section, item):
            bad.append(f"{where}: §{section} has no item {item}")
    return bad


def test_the_document_has_the_cited_numbering():
    expected = {"0", "1.1", "1.2", "1.3", "1.4", "1.5", "2.1", "2.2", "2.3", "2.4", "2.5", "3.1", "3.2", "3.3",
                "3.4", "3.5", "4.1", "4.2", "4.3", "4.4", "5", "6", "7", "8", "10"}
    assert expected <= set(sections()), sorted(expected - set(sections()))
    # the corrections are a numbered list (cited as "§1.5 item N"), the claims a table numbered 1-11
    assert all(has_item("1.5", str(k)) for k in range(1, 13))
    assert all(has_item("7", str(k)) for k in range(1, 12))


def test_every_citation_resolves():
    bad, count = [], 0
    for path in repository_files():
        text = _text(path)
        if text is None or CITATION not in text:
            continue
        cites = citations(text)
        count += len(cites)
        bad += _problems(path, text, cites)
    assert count > 150, f"only {count} citations found: is the scan broken?"
    assert not bad, "\n".join(bad)


def test_the_document_cross_references_resolve():
    text = DOC.read_text(encoding="utf-8")
    # internal references read "(§7)", "§1.5 item 4": every numbered § of the text
    cites = [(m.start(), m.group(1), m.group(2) or m.group(3)) for m in re.finditer(_NUM, text)]
    assert not _problems(DOC, text, cites)


def test_nothing_cites_the_external_reference_document():
    hits = [str(p.relative_to(ROOT)) for p in repository_files() if FORBIDDEN in (_text(p) or "")]
    assert not hits, f"{FORBIDDEN} is not part of this repository; cite {CITATION} instead: {hits}"


def test_citation_parser():
    c = CITATION   # (built at run time, so the deliberately wrong ones below are not citations of this file)
    text = f"see {c} §2.2 and §10, {c} §1.5-5 and {c} §7 item 6."
    assert [(s, i) for _, s, i in citations(text)] == [("2.2", None), ("10", None), ("1.5", "5"), ("7", "6")]
    assert _problems(DOC, f"{c} §9", citations(f"{c} §9"))
    assert _problems(DOC, "x", citations(f"{c} §1.5 item 40"))
