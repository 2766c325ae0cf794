"""Runs every Python block of the user guide in docs/, page by page, so the guide stays true."""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

DOCS = Path(__file__).resolve().parent.parent / "docs"
PAGES = sorted(p.name for p in DOCS.glob("*.md"))


def blocks(page: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", (DOCS / page).read_text(encoding="utf-8"), flags=re.S)


def test_every_page_of_the_index_exists():
    index = (DOCS / "index.md").read_text(encoding="utf-8")
    for link in re.findall(r"\]\(([\w-]+\.md)\)", index):
        assert (DOCS / link).is_file(), link


@pytest.mark.parametrize("page", [p for p in PAGES if blocks(p)])
def test_guide_page_runs(page, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": f"docs_{page}"}
    for i, code in enumerate(blocks(page)):
        try:
            exec(compile(code, f"{page} block {i + 1}", "exec"), namespace)
        except Exception as exc:  # say which block of which page failed
            raise AssertionError(f"{page}, Python block {i + 1} failed: {exc!r}") from exc
