"""The README's and the docs' Python examples run as written, each page's blocks in order in
one namespace, as a reader pasting them would run them."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def blocks(page: Path) -> list[str]:
    return BLOCK.findall(page.read_text())


def test_the_readme_has_examples() -> None:
    assert len(blocks(ROOT / "README.md")) >= 3


@pytest.mark.parametrize("page", [p for p in PAGES if blocks(p)], ids=lambda p: p.name)
def test_examples_run_as_written(page: Path) -> None:
    namespace: dict[str, object] = {"__name__": "__example__"}
    for i, code in enumerate(blocks(page)):
        if "mldenv.cluster" in code and importlib.util.find_spec("ray") is None:
            pytest.skip('the Ray examples need the extra: pip install "mldenv[ray]"')
        exec(compile(code, f"{page.name} block {i + 1}", "exec"), namespace)
