"""The project's text speaks of the product: a README a newcomer can read (at most 12 kB),
docs pages that open with today's figures, history by version in CHANGELOG.md, one version
everywhere, and no wording that dates a figure or a change by how the work was organised
(numbered rounds of work and the words for them) instead of by a version or a date."""

from __future__ import annotations

import io
import re
import subprocess
import sys
import tokenize
import tomllib
from pathlib import Path

import pytest

import mldenv

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
CHANGELOG = ROOT / "CHANGELOG.md"
PAGES = [ROOT / "BENCHMARKS.md", *sorted((ROOT / "docs").glob("*.md"))]
README_LIMIT = 12_000

#: Words that date work by the way it was organised. Fractions ("a tenth of the time") and
#: Ray's own objects (``ray_session``, Python's ``start_new_session``) are not history.
ORDINALS = (
    "sixth|seventh|eighth|ninth|tenth|eleventh|twelfth|thirteenth|fourteenth|fifteenth|"
    "sixteenth|seventeenth|eighteenth|nineteenth|twentieth"
)
HISTORY = re.compile(
    r"(?<!\w)sessions?(?!\w)"
    rf"|(?<!\ba )(?<!\ban )\b(?:{ORDINALS})\b"
    r"|\b(?:first|second|third|fourth|fifth|last|previous|next|earlier|later)\s+"
    r"(?:rounds?|sittings?|sprints?|iterations?)\s+of\s+work"
    r"|\brounds?\s+of\s+work\b|\bsprints?\b|\bsittings?\b",
    re.IGNORECASE,
)


def prose_of_python(path: Path) -> str:
    """A Python file's comments and string literals (docstrings, CLI help, report
    templates): its prose, without the identifiers."""
    tokens = tokenize.generate_tokens(io.StringIO(path.read_text()).readline)
    kinds = (tokenize.COMMENT, tokenize.STRING, getattr(tokenize, "FSTRING_MIDDLE", -1))
    return "\n".join(t.string for t in tokens if t.type in kinds)


def texts() -> list[tuple[str, str]]:
    """(name, prose) of every file of the project's text: Markdown, Python prose, Rust,
    the build files."""
    out: list[tuple[str, str]] = []
    skip = {Path(__file__).resolve()}
    for pattern in ("*.md", "python/**/*.md", "docs/**/*.md", "benches/**/*.md"):
        out += [(str(p.relative_to(ROOT)), p.read_text()) for p in sorted(ROOT.glob(pattern))]
    for folder in ("python", "tests", "benches"):
        for p in sorted((ROOT / folder).rglob("*.py")):
            if p.resolve() not in skip:
                out.append((str(p.relative_to(ROOT)), prose_of_python(p)))
    for folder in ("rust", "benches"):
        out += [
            (str(p.relative_to(ROOT)), p.read_text())
            for p in sorted(ROOT.glob(f"{folder}/**/*.rs"))
        ]
    for name in ("Makefile", "pyproject.toml", "Cargo.toml", ".ci/run"):
        out.append((name, (ROOT / name).read_text()))
    return out


def history_wording(text: str) -> list[str]:
    # ``ray_session`` and the like are identifiers of Ray and Python, not history.
    cleaned = re.sub(r"\w+_session\b|\bsession_\w+|\bRay session\w*", "", text)
    return [m.group(0) for m in HISTORY.finditer(cleaned)]


def test_the_wording_check_catches_what_it_must() -> None:
    caught = [
        "the twelfth session's arms",
        "measured in the ninth",
        "from an earlier session",
        "before the session-8 DBSCAN",
        "a later round of work",
    ]
    for text in caught:
        assert history_wording(text), text
    passed = [
        "about a tenth of the time",
        "with ray_session() as session_ray:",
        "start_new_session=True",
        "the first 2,000 steps",
        "a third of the script's",
        "version 0.14.0 (2026-12-18)",
    ]
    for text in passed:
        assert not history_wording(text), text


def test_no_text_dates_work_by_how_it_was_organised() -> None:
    found = [
        f"{name}: {', '.join(sorted(set(words)))}"
        for name, text in texts()
        if (words := history_wording(text))
    ]
    assert not found, "wording that dates by rounds of work, not versions:\n" + "\n".join(found)


def test_the_readme_is_a_newcomers_page() -> None:
    text = README.read_text()
    size = len(text.encode())
    assert size <= README_LIMIT, f"README.md is {size} bytes, over {README_LIMIT}"
    for heading in ("## Install", "## Quick start", "## Results"):
        assert heading in text, f"README.md has no {heading!r} section"
    assert "make main" in text and "make test" in text
    results = text[text.index("## Results") :]
    results = results[: results.index("\n## ", 1)]
    header = next(line for line in results.splitlines() if line.startswith("|"))
    for column in ("command", "host"):
        assert column in header.lower(), f"the results table has no {column!r} column"


def versions() -> dict[str, str]:
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    cargo = tomllib.loads((ROOT / "Cargo.toml").read_text())["package"]["version"]
    cli = subprocess.run(
        [sys.executable, "-m", "mldenv", "--version"], capture_output=True, text=True, check=True
    ).stdout.split()[-1]
    top = re.search(r"^## \[(\d+\.\d+\.\d+)\]", CHANGELOG.read_text(), re.M)
    citation = re.search(r"^version: (\S+)$", (ROOT / "CITATION.cff").read_text(), re.M)
    return {
        "pyproject.toml": pyproject,
        "Cargo.toml": cargo,
        "mldenv.__version__": mldenv.__version__,
        "mldenv --version": cli,
        "CHANGELOG.md": top.group(1) if top else "none",
        "CITATION.cff": citation.group(1) if citation else "none",
    }


def test_one_version_everywhere() -> None:
    found = versions()
    assert len(set(found.values())) == 1, found


def test_the_changelog_keeps_versions_newest_first() -> None:
    text = CHANGELOG.read_text()
    heads = re.findall(r"^## \[(\d+)\.(\d+)\.(\d+)\] - (\d{4}-\d{2}-\d{2}|unreleased)$", text, re.M)
    assert len(heads) >= 2, "CHANGELOG.md has no versions"
    numbers = [tuple(int(x) for x in h[:3]) for h in heads]
    assert numbers == sorted(numbers, reverse=True), "versions are not newest first"
    assert len(set(numbers)) == len(numbers), "a version stands twice"
    dated = [h[3] for h in heads if h[3] != "unreleased"]
    assert dated == sorted(dated, reverse=True), "dates do not fall with the versions"
    for section in re.split(r"^## ", text, flags=re.M)[2:]:
        assert re.search(r"^### (Added|Changed|Fixed|Removed|Measured)", section, re.M), (
            f"version {section.splitlines()[0]} says nothing under Added / Changed / Fixed"
        )


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_each_page_opens_with_todays_figures(page: Path) -> None:
    text = page.read_text()
    headings = re.findall(r"^## (.+)$", text, re.M)
    assert headings and headings[0] == "Today's figures", (
        f"{page.name} must open with '## Today's figures', opens with {headings[:1]}"
    )
    section = text[text.index("## Today's figures") :]
    section = section[: section.find("\n## ", 1) % (len(section) + 1)]
    header = next((line for line in section.splitlines() if line.startswith("|")), "")
    for column in ("command", "host", "measured"):
        assert column in header.lower(), f"{page.name}: today's table has no {column!r} column"
    if "## History" in text:
        history = text[text.index("## History") :]
        subheads = re.findall(r"^### (.+)$", history, re.M)
        assert all(re.search(r"\d+\.\d+\.\d+|\d{4}-\d{2}-\d{2}", h) for h in subheads), (
            f"{page.name}: History's headings must name versions or dates: {subheads}"
        )


def anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    slug = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return slug.replace(" ", "-")


def test_anchor_slugs_as_github_makes_them() -> None:
    assert anchor("Today's figures") == "todays-figures"
    assert anchor("The previous PointNet (0.4.0 to 0.12.0)") == "the-previous-pointnet-040-to-0120"
    assert anchor("Two ways to step the cell (`dynamics=physics | kinematic`)") == (
        "two-ways-to-step-the-cell-dynamicsphysics--kinematic"
    )


@pytest.mark.parametrize(
    "page",
    [README, CHANGELOG, *PAGES, *sorted(ROOT.glob("python/mldenv/assets/**/*.md"))],
    ids=lambda p: str(p.relative_to(ROOT)),
)
def test_every_relative_link_resolves(page: Path) -> None:
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
    broken = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+:", target):
            continue
        path, _, fragment = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        if not file.exists():
            broken.append(target)
        elif fragment and file.suffix == ".md":
            headings = re.findall(r"^#+ (.+)$", file.read_text(), re.M)
            if fragment not in {anchor(h) for h in headings}:
                broken.append(target)
    assert not broken, f"{page.name} links to what does not exist: {broken}"
