"""The documentation's relative links point to files that exist, and the README stays short.

Checks every markdown link ``[text](target)`` (images too) and reference definition
``[name]: target`` in README.md and docs/**/*.md. External links (http, https, mailto) and pure
``#anchors`` are skipped; a ``#fragment`` is stripped; the rest must name a file or a directory,
relative to the markdown file. Links inside fenced code blocks or inline code are not links.
"""

from __future__ import annotations

import re
from pathlib import Path
from urllib.parse import unquote

ROOT = Path(__file__).resolve().parents[1]
README_MAX_LINES = 160  # 150 lines of text, and room for the headline figure with its caption

FENCE = re.compile(r"^ {0,3}(```|~~~).*?^ {0,3}\1[^\n]*$", re.MULTILINE | re.DOTALL)
CODE_SPAN = re.compile(r"(`+)(?:(?!\1).)+?\1", re.DOTALL)
INLINE_LINK = re.compile(
    r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]"  # [text], one level of nested brackets allowed
    r"\(\s*(<[^>]*>|[^)\s]+)(?:\s+(?:\"[^\"]*\"|'[^']*'|\([^)]*\)))?\s*\)"  # (target "title")
)
REFERENCE_DEF = re.compile(r"^ {0,3}\[[^\]]+\]:\s*(<[^>]*>|\S+)", re.MULTILINE)
EXTERNAL = re.compile(r"^(https?:|mailto:)", re.IGNORECASE)


def _blank(match: re.Match[str]) -> str:
    """The match with every character but newlines replaced, so line numbers stay right."""
    return re.sub(r"[^\n]", " ", match.group(0))


def _code_word(match: re.Match[str]) -> str:
    """An inline code span as a plain word of the same line count (link text keeps working)."""
    return "code" + "\n" * match.group(0).count("\n")


def links(text: str) -> list[tuple[int, str]]:
    """(line, target) of every link in markdown ``text``, code excluded, in order."""
    text = CODE_SPAN.sub(_code_word, FENCE.sub(_blank, text))
    found = []
    for pattern in (INLINE_LINK, REFERENCE_DEF):
        for m in pattern.finditer(text):
            target = m.group(1)
            if target.startswith("<") and target.endswith(">"):
                target = target[1:-1]
            found.append((m.start(1), target.strip()))
    return [(text.count("\n", 0, at) + 1, target) for at, target in sorted(found)]


def local_target(target: str) -> str | None:
    """The path part of a link that should exist locally; None for external links and anchors."""
    if not target or target.startswith("#") or EXTERNAL.match(target):
        return None
    return unquote(target.split("#", 1)[0].split("?", 1)[0]) or None


def broken_links(files: list[Path]) -> list[str]:
    """``file:line: target`` for every relative link in ``files`` that names nothing."""
    broken = []
    for md in files:
        for line, target in links(md.read_text(encoding="utf-8")):
            path = local_target(target)
            if path is not None and not (md.parent / path).exists():
                name = md.relative_to(ROOT) if md.is_relative_to(ROOT) else md
                broken.append(f"{name}:{line}: {target}")
    return broken


def doc_files() -> list[Path]:
    """README.md and every markdown file under docs/."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


SAMPLE = """# A page

See [the design](docs/design.md) and ![a figure](figs/plot.png "Figure 1"), section
[two](other.md#section-2), [`code` in the text](<with space.md>), [nested [brackets]](n.md),
[a link over
two lines](two.md). Not local: [web](https://example.org/x.md), [mail](mailto:a@b.c),
[anchor](#top). In code: `[not](a-link.md)`.

```python
x = table[0](argument)  # [not](a-link-either.md)
```

[ref]: refs/target.md
"""


def test_the_extractor_finds_every_kind_of_link_and_only_links():
    found = links(SAMPLE)
    assert [t for _, t in found] == [
        "docs/design.md",
        "figs/plot.png",
        "other.md#section-2",
        "with space.md",
        "n.md",
        "two.md",
        "https://example.org/x.md",
        "mailto:a@b.c",
        "#top",
        "refs/target.md",
    ]
    lines = dict((t, n) for n, t in found)
    assert lines["docs/design.md"] == 3 and lines["two.md"] == 6 and lines["refs/target.md"] == 13
    local = [local_target(t) for _, t in found]
    assert [p for p in local if p is not None] == [
        "docs/design.md",
        "figs/plot.png",
        "other.md",
        "with space.md",
        "n.md",
        "two.md",
        "refs/target.md",
    ]


def test_broken_links_are_all_reported(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "exists.md").write_text("x")
    page = tmp_path / "sub" / "page.md"
    page.write_text(
        "[ok](../exists.md#frag) [dir](../sub/) [gone](missing.md)\n"
        "[also gone](../nowhere/x.png) [web](http://example.org)\n"
    )
    assert broken_links([page]) == [
        f"{page}:1: missing.md",
        f"{page}:2: ../nowhere/x.png",
    ]


def test_the_docs_are_found():
    files = doc_files()
    assert files[0].name == "README.md" and len(files) > 5
    assert all(f.is_file() for f in files)
    assert sum(len(links(f.read_text(encoding="utf-8"))) for f in files) > 20


def test_every_relative_link_in_the_docs_exists():
    broken = broken_links(doc_files())
    assert not broken, f"{len(broken)} broken link(s):\n" + "\n".join(broken)


def test_the_readme_is_short():
    lines = len((ROOT / "README.md").read_text(encoding="utf-8").splitlines())
    assert lines <= README_MAX_LINES, f"README.md has {lines} lines (at most {README_MAX_LINES})"
