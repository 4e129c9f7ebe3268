"""The documentation site's own facts: CI runs what the README says, and the gallery is whole."""

from __future__ import annotations

import re
from pathlib import Path

from dfswarm.mission.load import bundled_scenarios

ROOT = Path(__file__).resolve().parents[1]


def test_ci_runs_exactly_the_readme_test_command():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    (command,) = re.findall(r"^\$ (pip install -e \"\.\[test.*)$", readme, flags=re.M)
    assert command in ci.splitlines()
    assert "mkdocs build --strict" in command  # the site is built by CI


def test_the_gallery_shows_every_bundled_scenario():
    page = (ROOT / "docs" / "gallery.md").read_text(encoding="utf-8")
    shown = re.findall(r"^## (\S+)$", page, flags=re.M)
    assert shown == bundled_scenarios(), "rerun `python scripts/make_gallery.py`"
    for name in shown:
        png = ROOT / "docs" / "gallery" / f"{name}.png"
        assert f"](gallery/{name}.png)" in page
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert png.stat().st_size < 200_000  # small pictures


def test_every_page_of_the_docs_is_in_the_navigation():
    nav = (ROOT / "docs" / ".nav.yml").read_text(encoding="utf-8")
    listed = set(re.findall(r"([\w/.-]+\.md)", nav))
    pages = {p.relative_to(ROOT / "docs").as_posix() for p in (ROOT / "docs").rglob("*.md")}
    unlisted = {
        p for p in pages - listed
        if not p.startswith("guide/") and not p.startswith("compare/")  # globbed / run outputs
    }  # fmt: skip
    assert not unlisted, f"add to docs/.nav.yml: {sorted(unlisted)}"
