"""Fixtures of the language tests: the shipped topologies (as paths, text and loaded models) and the SCONE
fixtures.  A test that takes `shipped` runs once per shipped topology name."""

from __future__ import annotations

from pathlib import Path

import pytest

import reflexdsl

SHIPPED = ("h0918_rs2", "h0918_gh2010")


def pytest_generate_tests(metafunc):
    if "shipped" in metafunc.fixturenames:
        metafunc.parametrize("shipped", SHIPPED)


@pytest.fixture(scope="session")
def topologies(repo_root) -> Path:
    """The folder of the shipped `.reflex` files."""
    return repo_root / "topologies"


@pytest.fixture(scope="session")
def shipped_text(topologies):
    """`shipped_text(name)`: the source of a shipped topology."""
    def read(name: str) -> str:
        return (topologies / f"{name}.reflex").read_text()

    return read


@pytest.fixture(scope="session")
def shipped_sources(shipped_text) -> dict[str, str]:
    return {name: shipped_text(name) for name in SHIPPED}


@pytest.fixture(scope="session")
def scone_sources() -> dict[str, str]:
    """The SCONE controllers under fixtures/, by file name."""
    return {p.name: p.read_text() for p in sorted((Path(__file__).parent / "fixtures").glob("*.scone"))}


@pytest.fixture(scope="session")
def rs2(topologies):
    return reflexdsl.load(topologies / "h0918_rs2.reflex")


@pytest.fixture(scope="session")
def gh2010(topologies):
    return reflexdsl.load(topologies / "h0918_gh2010.reflex")
