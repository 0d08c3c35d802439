"""The networkx view of a topology."""

import pytest

import reflexdsl
from reflexdsl.lang.tools.render import to_dot


@pytest.fixture(scope="module")
def g(rs2):
    return reflexdsl.topology_graph(rs2)


def test_nodes(g):
    assert g.graph["symmetric"] and g.graph["groups"]["st"] == ["EarlyStance", "LateStance"]
    muscles = [n for n, d in g.nodes(data=True) if d["kind"] == "muscle"]
    assert len(muscles) == 18 and g.nodes["trunk"]["kind"] == "trunk"


def test_edges_carry_group_term_gain_and_slots(g):
    edges = g.get_edge_data("soleus_r", "tib_ant_r")
    assert set(edges) == {"all:length", "all:force"}
    force = edges["all:force"]
    assert force["gain"] == -1.0 and force["gain_param"] == "all.tib_ant<-soleus.KF" and not force["clip"]
    assert force["delay_s"] == 0.035 and force["phases"] == ["EarlyStance", "LateStance", "Liftoff", "Swing", "Landing"]
    assert g.get_edge_data("soleus_l", "soleus_l")["all:force"]["slots"] == ["a3"]
    assert g.get_edge_data("iliopsoas_r", "iliopsoas_r")["st:length"]["slots"] == ["a2"]  # slot on the threshold
    pd = g.get_edge_data("trunk", "hamstrings_r")
    assert set(pd) == {"st:kp", "st:kd"} and pd["st:kp"]["gain"] == -1.3 and pd["st:kp"]["threshold"] == -0.105
    assert g.number_of_edges() == 2 * 32  # 32 terms per leg


def test_residual_override_and_windows(gh2010):
    topo = gh2010
    g = reflexdsl.topology_graph(topo, residual=["S00011.vasti.KF", "st.vasti.pos_max"])
    assert g.get_edge_data("vasti_r", "vasti_r")["st:force"]["slots"] == ["a1"]
    assert g.get_edge_data("vasti_r", "vasti_r")["st:force"]["window"] == "knee_angle_r"
    (w,) = g.nodes["vasti_l"]["windows"]
    assert w["max"] == (-0.175, "st.vasti.pos_max") and w["min"] is None
    assert {c["group"] for c in g.nodes["iliopsoas_r"]["constants"]} == {"st", "lo"}
    from reflexdsl.lang.tools.render import _prepare

    dot = to_dot(*_prepare(topo, ["S00011.vasti.KF"], None))
    assert '"vasti_r"' in dot and "a1" in dot
