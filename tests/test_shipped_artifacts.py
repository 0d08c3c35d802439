"""The shipped artifacts follow docs/NAMING.md: no file named after the history of its replacements, every policy a
bundle, every folder of recorded outputs with a one-line README; and the documentation's links resolve."""

from __future__ import annotations

import re
from itertools import product
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "docs" / "results"
LIVE = RESULTS / "campaign"  # a training run writes there while it runs: not ours to check
VERSIONED = re.compile(r"(^|[._-])(v[1-9]\d*|old|new|bak|copy)([._-]|$)", re.IGNORECASE)  # not v08_o, a run
TOPOLOGIES = {p.stem for p in (REPO / "topologies").glob("*.reflex")}


def _shipped_names():
    for root in (REPO / "topologies", REPO / "policies", RESULTS):
        for path in root.rglob("*"):
            if LIVE not in path.parents and path != LIVE:
                yield path


def test_no_shipped_file_is_named_after_its_history():
    named = [str(p.relative_to(REPO)) for p in _shipped_names() if VERSIONED.search(p.name)]
    assert not named, f"renamed-by-history artifacts (docs/NAMING.md): {named}"


def test_parameter_files_are_named_by_topology_and_speed_or_a_word():
    for path in sorted((REPO / "topologies").glob("*.params.json")):
        match = re.fullmatch(r"(?P<topology>\w+)\.(speed\d+(\.\d+)?|[a-z]+)\.params\.json", path.name)
        assert match and match["topology"] in TOPOLOGIES, path.name


def test_every_policy_folder_is_a_bundle_named_by_method_topology_and_speed(monkeypatch):
    from reflexdsl.agents.bundle import read_bundle

    monkeypatch.chdir(REPO)
    folders = sorted(p for p in (REPO / "policies").iterdir() if p.is_dir())
    assert folders
    for folder in folders:
        match = re.fullmatch(r"(residual|e2e|dep)_(?P<topology>\w+?)_speed(?P<speed>\d+\.\d+)(_[a-z]+)?", folder.name)
        assert match and match["topology"] in TOPOLOGIES, folder.name
        bundle = read_bundle(folder)
        assert Path(bundle.topology).stem == match["topology"]
        assert bundle.check_topology() == Path(bundle.topology)  # the shipped topology has the recorded structure


def test_every_folder_of_recorded_outputs_has_a_one_line_readme():
    folders = [RESULTS] + [p for p in RESULTS.rglob("*") if p.is_dir() and p != LIVE and LIVE not in p.parents]
    bad = []
    for folder in folders:
        readme = folder / "README.md"
        lines = readme.read_text(encoding="utf-8").splitlines() if readme.is_file() else []
        if len(lines) != 1 or not lines[0].strip():
            bad.append(str(folder.relative_to(REPO)))
    assert not bad, f"folders without a one-line README.md: {bad}"


# ---- links ------------------------------------------------------------------------------------------------------

def _pages() -> list[Path]:
    """README and the documentation (docs/*.md, docs/claims/); the recorded outputs under docs/results/ are
    the commands' own files."""
    return [REPO / "README.md", *sorted((REPO / "docs").glob("*.md")), *sorted((REPO / "docs" / "claims").glob("*.md"))]


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*_]|\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip().lower())
    return re.sub(r"[^\w\- ]", "", text, flags=re.ASCII).replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    text = re.sub(r"(?ms)^```.*?^```", "", page.read_text(encoding="utf-8"))
    return {_slug(m.group(1)) for m in re.finditer(r"(?m)^#{1,6}\s+(.*)$", text)}


LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


@pytest.mark.parametrize("page", _pages(), ids=lambda p: str(p.relative_to(REPO)))
def test_every_relative_link_resolves(page):
    text = re.sub(r"(?ms)^```.*?^```", "", page.read_text(encoding="utf-8"))
    broken = []
    for target in LINK.findall(text):
        if re.match(r"[a-z]+:", target):  # http:, https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        resolved = (page.parent / path).resolve() if path else page
        if not resolved.exists() or REPO not in (resolved, *resolved.parents):
            broken.append(target)
        elif anchor and resolved.suffix == ".md" and anchor not in _anchors(resolved):
            broken.append(target)
    assert not broken, f"{page.relative_to(REPO)}: links that do not resolve: {broken}"


# the results pages name recorded files in backticks too: each such path must exist (braces expanded)
RESULT_PAGES = [REPO / "README.md", REPO / "docs" / "RESULTS.md", REPO / "docs" / "RESULTS-appendix.md",
                REPO / "docs" / "NAMING.md", REPO / "docs" / "results" / "SOURCES.md", REPO / "policies" / "SOURCES.md",
                *sorted((REPO / "docs" / "claims").glob("*.md"))]
PATH = re.compile(r"(?:docs|policies|topologies|protocols|tools|examples)/[\w./{},+-]*")
PLACEHOLDER = re.compile(r"…|\*|\{v\}|speedV|[A-Z]{3,}")


def _expand(path: str) -> list[str]:
    parts = re.split(r"\{([^{}]*)\}", path)
    fixed, choices = parts[0::2], [c.split(",") for c in parts[1::2]]
    return ["".join(f + c for f, c in zip(fixed, (*combo, ""), strict=True)) for combo in product(*choices)]


@pytest.mark.parametrize("page", RESULT_PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_the_results_pages_name_files_that_exist(page):
    missing = []
    for span in re.findall(r"`([^`]+)`", page.read_text(encoding="utf-8")):
        for token in span.split():
            for found in PATH.findall(token):
                found = found.rstrip(".,;:)")
                if PLACEHOLDER.search(token) or "campaign" in found:
                    continue
                missing += [p for p in _expand(found) if not (REPO / p).exists()]
    assert not missing, f"{page.relative_to(REPO)} names files that are not there: {missing}"
