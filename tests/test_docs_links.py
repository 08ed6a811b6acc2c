"""The user's guide holds together: every relative link and every docs/ path named in README.md
and docs/*.md resolves to a file of the repository, and no user document sends the reader into the
development notes (notes/) or outside the repository; the README's printed summary is what
command 1 prints."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
USER_DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
DOC_PATH = re.compile(r"(?<![\w/.])((?:docs|notes|examples|benchmarks|tests)/[\w./-]*\w)")


def _targets(path: Path) -> list[tuple[int, str, str]]:
    """(line, kind, target) of every markdown link and every repository path named in a file,
    outside fenced code blocks for links."""
    out, fenced = [], False
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        if not fenced:  # a link outside code; "[v](a)" in a formula has no path in it
            prose = re.sub(r"`[^`]*`", "", line)
            out += [(n, "link", m.group(1)) for m in LINK.finditer(prose) if re.search(r"[./#:]", m.group(1))]
        out += [(n, "path", m.group(1)) for m in DOC_PATH.finditer(line)]
    return out


def _resolve(path: Path, kind: str, target: str, root: Path) -> Path | None:
    """The file a link (relative to its document) or a named path (relative to the root or to
    the document) points at; None for a web address or a pure anchor."""
    if kind == "link":
        if re.match(r"^[a-z]+:", target) or target.startswith("#"):
            return None
        return (path.parent / target.split("#", 1)[0]).resolve()
    for base in (root, path.parent):
        if (base / target).exists():
            return (base / target).resolve()
    return (root / target).resolve()


def broken_links(paths, root: Path = ROOT) -> list[str]:
    """'file:line: target (why)' for every link or path that does not resolve, leads into
    notes/, or leaves the repository (../shared and the like)."""
    bad = []
    for path in paths:
        for n, kind, target in _targets(path):
            where = f"{path.relative_to(root)}:{n}: {target}"
            if kind == "path" and any(c in target for c in "*<>"):
                continue
            dest = _resolve(path, kind, target, root)
            if dest is None:
                continue
            if root not in dest.parents and dest != root:
                bad.append(f"{where} (outside the repository)")
            elif (root / "notes") in dest.parents or dest == root / "notes":
                bad.append(f"{where} (a development note: not for users)")
            elif not dest.exists():
                bad.append(f"{where} (no such file)")
    return bad


def test_every_user_link_resolves():
    assert USER_DOCS and (ROOT / "docs" / "limits.md") in USER_DOCS
    assert broken_links(USER_DOCS) == []


def test_the_checker_finds_broken_links(tmp_path):
    """The checker itself, on a small repository: a missing file, a link into notes/ and one out
    of the repository are each reported; a valid link or path, a web address and an anchor are not."""
    root = tmp_path / "repo"
    (root / "docs").mkdir(parents=True)
    (root / "notes").mkdir()
    (root / "docs" / "model.md").write_text("x", encoding="utf-8")
    (root / "notes" / "issue-2.md").write_text("x", encoding="utf-8")
    doc = root / "docs" / "probe.md"
    doc.write_text(
        "[ok](model.md) [web](https://example.org) [anchor](#x) docs/model.md\n"
        "[gone](no_such_page.md)\nsee notes/issue-2.md\n[shared](../../shared/MODEL.md)\n",
        encoding="utf-8",
    )
    bad = broken_links([doc], root)
    assert len(bad) == 3, bad
    assert any("no_such_page.md (no such file)" in b for b in bad)
    assert any("notes/issue-2.md (a development note" in b for b in bad)
    assert any("(outside the repository)" in b for b in bad)


def test_docs_hold_no_development_history():
    """No user document cites an issue number or compares with the 'main' branch."""
    pattern = re.compile(r"\bissue[s]? \d+|\bissue-\d+|\bagainst main\b|\bon main\b|\bmain's\b", re.I)
    hits = [
        f"{p.relative_to(ROOT)}:{n}: {line.strip()[:80]}"
        for p in USER_DOCS
        for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
        if pattern.search(line)
    ]
    assert hits == []


def _readme_summary() -> dict[str, str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text.split("Command 1 computes", 1)[1].split("```", 2)[1]
    return dict(re.findall(r"^(safety factor|bounds)\s*: (.+)$", block, re.M))


@pytest.mark.parametrize("key", ["safety factor", "bounds"])
def test_readme_summary_is_what_command_1_prints(key):
    """The numbers of the README's printed summary are those of `onset report
    examples/uniform_sheet.toml` (the default bracket), recomputed here."""
    import onset

    shown = _readme_summary()[key]
    r = onset.safety_factor(onset.load_problem(ROOT / "examples" / "uniform_sheet.toml"), "bracket")
    if key == "safety factor":
        assert shown == f"{r.safety_factor:.6g}"
    else:
        assert shown == f"{r.lower:.6g} <= lambda <= {r.upper:.6g}"
