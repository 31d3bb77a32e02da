"""The README is a front door and the docs site stands alone: the README's length and first
commands, a strict mkdocs build, no reference to files outside the repository, every
relative link resolves, and every recorded benchmark result is in the manifest and cited
by the docs."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
RESULTS = ROOT / "benchmarks" / "results"
MANIFEST = RESULTS / "MANIFEST.md"

SERVE = "python3 -m venv .venv && .venv/bin/pip install -e '.[view3d]' && .venv/bin/ipwec serve"
TEST = ("python3 -m venv .venv && .venv/bin/pip install -c constraints.txt -e '.[test]' "
        "&& .venv/bin/python -m pytest")

_FENCE = re.compile(r"^```[^\n]*\n(.*?)^```", re.S | re.M)
_INLINE_CODE = re.compile(r"`[^`\n]*`")
_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
#: a pointer outside the repository: the contract files beside it
_OUTSIDE = re.compile(r"\bSPEC\b|shared/")


def _doc_pages() -> list[Path]:
    return sorted(DOCS.rglob("*.md"))


def _code_blocks(text: str) -> list[str]:
    return [m.group(1).strip() for m in _FENCE.finditer(text)]


def test_readme_is_short_and_starts_with_the_two_commands():
    text = README.read_text()
    assert len(text.splitlines()) <= 150, "the README is a front door: 150 lines at most"
    blocks = _code_blocks(text)
    assert blocks[:2] == [SERVE, TEST], blocks[:2]
    assert '.venv/bin/python -m pytest -m "not slow"' in text


def test_the_docs_site_builds_strictly(tmp_path):
    exe = shutil.which("mkdocs", path=str(Path(sys.executable).parent)) or \
        shutil.which("mkdocs")
    if exe is None:
        pytest.fail("mkdocs is not installed: pip install -e '.[docs]'")
    res = subprocess.run([exe, "build", "--strict", "--site-dir", str(tmp_path / "site")],
                         cwd=ROOT, capture_output=True, text=True,
                         env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert res.returncode == 0, res.stdout[-5000:] + res.stderr[-5000:]
    site = tmp_path / "site"
    assert (site / "index.html").is_file()
    assert (site / "reference" / "sim" / "index.html").is_file()
    # the equations are MathML (no TeX left for a script to typeset), and no page asks
    # for a font, a style or a script from off the machine
    model_page = (site / "model" / "index.html").read_text()
    assert model_page.count("<math") > 20 and "\\begin{" not in model_page
    assert "arithmatex" not in model_page
    off = re.compile(r'<(?:link|script|img)[^>]+(?:href|src)="(?:https?:)?//', re.I)
    for page in site.rglob("*.html"):
        assert not off.search(page.read_text()), f"{page}: loads a file from off the machine"


def _text_files() -> list[Path]:
    files = [README, *DOCS.rglob("*")]
    for package in ("model", "server"):
        files += (ROOT / package).rglob("*")
    return [f for f in files if f.is_file() and "__pycache__" not in f.parts
            and f.suffix in {".py", ".md", ".txt", ".yml", ".yaml", ".json", ".js", ".html"}]


def test_nothing_points_outside_the_repository():
    hits = []
    for f in _text_files():
        for i, line in enumerate(f.read_text(errors="replace").splitlines(), 1):
            if _OUTSIDE.search(line):
                hits.append(f"{f.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not hits, "\n".join(hits)


def _links(page: Path) -> list[str]:
    text = _FENCE.sub("", page.read_text())
    text = _INLINE_CODE.sub("", text)
    return [m.group(1) for m in _LINK.finditer(text)]


@pytest.mark.parametrize("page", [README, *_doc_pages()],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page):
    broken = []
    for target in _links(page):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue  # a URL, or an anchor on the same page (mkdocs --strict checks those)
        path = target.split("#", 1)[0]
        if not (page.parent / path).exists():
            broken.append(target)
    assert not broken, f"{page.relative_to(ROOT)}: links to missing files: {broken}"


def _manifest_files() -> list[str]:
    rows = re.findall(r"^\|\s*`([^`]+)`\s*\|", MANIFEST.read_text(), re.M)
    assert rows, "benchmarks/results/MANIFEST.md has no table rows"
    return rows


def test_every_result_is_in_the_manifest_and_cited_by_the_docs():
    listed = _manifest_files()
    assert len(listed) == len(set(listed)), "a file listed twice in the manifest"
    present = sorted(f.name for f in RESULTS.iterdir() if f.is_file() and f != MANIFEST)
    missing = sorted(set(listed) - set(present))
    assert not missing, f"the manifest lists files that do not exist: {missing}"
    unlisted = sorted(set(present) - set(listed))
    assert not unlisted, f"results not in benchmarks/results/MANIFEST.md: {unlisted}"
    docs = "\n".join(p.read_text() for p in _doc_pages())
    uncited = [name for name in present if name not in docs]
    assert not uncited, f"results no page of docs/ cites: {uncited}"
