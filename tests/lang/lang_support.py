from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TOPOLOGIES = ROOT / "topologies"
SHIPPED = ("h0918_rs2", "h0918_gh2010")


@pytest.fixture(scope="session")
def rs2():
    import reflexdsl

    return reflexdsl.load(TOPOLOGIES / "h0918_rs2.reflex")


@pytest.fixture(scope="session")
def gh2010():
    import reflexdsl

    return reflexdsl.load(TOPOLOGIES / "h0918_gh2010.reflex")


def shipped_text(name: str) -> str:
    return (TOPOLOGIES / f"{name}.reflex").read_text()
