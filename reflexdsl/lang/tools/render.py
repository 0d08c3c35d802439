"""Draw a topology like the paper's Fig. 1(b1): muscles of one leg, self-feedback parameters beside each
muscle, inter-muscle and trunk pathways as arrows, phase groups in distinct colours (and superscripts),
residual slots in magenta.

Two engines: graphviz (`dot`, when the binary is on PATH) and matplotlib (always available; the default
when no `dot` exists).  The output format follows the file suffix: .png or .svg.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path

import networkx as nx

from reflexdsl.errors import UserError
from reflexdsl.lang.model.bodies import known_body
from reflexdsl.lang.model.names import parameter_table
from reflexdsl.lang.model.topology import TRUNK, Topology
from reflexdsl.lang.passes.pipeline import resolve
from reflexdsl.lang.tools.graph import topology_graph

MAGENTA = "#e6007e"
GROUP_COLORS = ("#1f4e9c", "#1a8a3a", "#d9730d", "#7b4fa0", "#0f8b8d", "#8a6d1d", "#555555")
TRUNK_POS = (0.50, 0.97)
SYMBOL = {"length": ("K_L", r"\tilde{l}_0"), "velocity": ("K_V", r"\tilde{v}_0"), "force": ("K_F", r"\tilde{f}_0"),
          "kp": ("K_P", r"\theta_0"), "kd": ("K_D", None)}
FORMATS = (".png", ".svg")


def _group_colors(groups) -> dict[str, str]:
    return {name: GROUP_COLORS[i % len(GROUP_COLORS)] for i, name in enumerate(groups)}


def _entries(g: nx.MultiDiGraph, node: str, self_only: bool):
    """(symbol, group, slot) for each tunable parameter on edges into `node` (self-feedback or not)."""
    out = []
    for src, _dst, data in g.in_edges(node, data=True):
        beside = src == node or src == TRUNK  # drawn beside the muscle: self-feedback and trunk PD
        if beside != self_only:
            continue
        gain_sym, thr_sym = SYMBOL[data["term"]]
        slot_of = g.graph.get("slot_of", {})
        if data["gain_param"]:
            out.append((gain_sym, data["group"], slot_of.get(data["gain_param"]), src))
        if thr_sym and data["threshold_param"]:
            out.append((thr_sym, data["group"], slot_of.get(data["threshold_param"]), src))
    if self_only:
        slot_of = g.graph.get("slot_of", {})
        for c in g.nodes[node]["constants"]:
            if c["param"]:
                out.append(("u_C", c["group"], slot_of.get(c["param"]), c["source"]))
        for w in g.nodes[node]["windows"]:
            for bound in ("min", "max"):
                if w[bound] is not None and w[bound][1] is not None:
                    out.append((f"q_{{\\mathrm{{{bound}}}}}", w["group"], slot_of.get(w[bound][1]), node))
    return out


def _prepare(topo: Topology, residual: list[str] | None, leg: str | None) -> tuple[nx.MultiDiGraph, str]:
    g = topology_graph(topo, residual)
    legs = g.graph["legs"]
    leg = leg or legs[0]
    if leg not in legs:
        raise UserError(f"no leg {leg!r} in this topology", hint="legs: " + ", ".join(legs))
    # each slotted parameter → its slot name
    r = resolve(topo)
    table = parameter_table(r)
    if residual is not None:
        g.graph["slot_of"] = {table.canonical(n): f"a{i + 1}" for i, n in enumerate(residual)}
    elif r.residual is not None:
        g.graph["slot_of"] = {s.param: s.name for s in r.residual.slots}
    else:
        g.graph["slot_of"] = {}
    # the body's diagram (its description's [diagram]: labels and places per muscle stem), when it names one
    body = known_body(topo)
    g.graph["labels"] = dict(body.labels) if body else {}
    g.graph["places"] = dict(body.positions) if body else {}
    return g, leg


def _label(g: nx.MultiDiGraph, muscle: str) -> str:
    return g.graph.get("labels", {}).get(muscle, muscle)


def render(topo: Topology, out: str | Path, residual: list[str] | None = None, leg: str | None = None,
           engine: str = "auto") -> Path:
    """Draw `topo` into `out` (.png or .svg).  engine: auto | graphviz | matplotlib."""
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise UserError(f"cannot draw to {out.name!r}: the format follows the suffix",
                        hint="use a .png or .svg file name")
    if engine not in ("auto", "graphviz", "matplotlib"):
        raise UserError(f"unknown engine {engine!r}", hint="auto, graphviz or matplotlib")
    dot = shutil.which("dot")
    if engine == "graphviz" and dot is None:
        raise UserError("graphviz's `dot` is not on PATH", hint="install graphviz, or use --engine matplotlib")
    g, leg = _prepare(topo, residual, leg)
    out.parent.mkdir(parents=True, exist_ok=True)
    if engine == "graphviz" or (engine == "auto" and dot is not None):
        return _render_graphviz(g, leg, out, dot)
    return _render_matplotlib(g, leg, out)


# ---- graphviz -------------------------------------------------------------------------------------------

def to_dot(g: nx.MultiDiGraph, leg: str) -> str:
    colors = _group_colors(g.graph["groups"])
    slot_of = g.graph.get("slot_of", {})
    lines = [f'digraph "{g.graph["name"]}" {{', '  rankdir=TB; node [shape=box, style="rounded,filled", '
             'fillcolor="#f4f4f4", fontname="Helvetica"]; edge [fontname="Helvetica", fontsize=10];']
    nodes = [n for n, d in g.nodes(data=True) if d["leg"] == leg] + [TRUNK]
    for n in nodes:
        d = g.nodes[n]
        name = _label(g, d["muscle"]) if d["kind"] == "muscle" else "trunk"
        rows = []
        for sym, group, slot, _src in _entries(g, n, self_only=True):
            color = MAGENTA if slot else colors[group]
            label = _plain(sym) + f"<SUP>({group})</SUP>" + (f" {slot}" if slot else "")
            rows.append(f'<FONT COLOR="{color}">{label}</FONT>')
        label = f"<<B>{name}</B>" + ("<BR/>" + " ".join(rows) if rows else "") + ">"
        lines.append(f'  "{n}" [label={label}];')
    for src, dst, data in g.edges(data=True):
        if src == dst or dst not in nodes or src not in nodes:
            continue
        slot = slot_of.get(data["gain_param"]) or slot_of.get(data["threshold_param"])
        color = MAGENTA if slot else colors[data["group"]]
        label = _plain(SYMBOL[data["term"]][0]) + f"({data['group']})" + (f" {slot}" if slot else "")
        lines.append(f'  "{src}" -> "{dst}" [color="{color}", fontcolor="{color}", label="{label}"];')
    lines.append("}")
    return "\n".join(lines) + "\n"


def _plain(sym: str) -> str:
    return (sym.replace(r"\tilde{l}_0", "l0").replace(r"\tilde{v}_0", "v0").replace(r"\tilde{f}_0", "f0")
            .replace(r"\theta_0", "θ0").replace("_", ""))


def _render_graphviz(g: nx.MultiDiGraph, leg: str, out: Path, dot: str) -> Path:
    fmt = out.suffix.lower().lstrip(".")
    result = subprocess.run([dot, f"-T{fmt}", "-o", str(out)], input=to_dot(g, leg), text=True,
                            capture_output=True, check=False)
    if result.returncode != 0:
        raise UserError(f"graphviz failed: {result.stderr.strip()[:300]}", hint="try --engine matplotlib", exit_code=1)
    return out


# ---- matplotlib ---------------------------------------------------------------------------------------

def _positions(g: nx.MultiDiGraph, leg: str) -> dict[str, tuple[float, float]]:
    muscles = [d["muscle"] for _n, d in g.nodes(data=True) if d["leg"] == leg]
    pos = {}
    places = g.graph.get("places", {})
    if muscles and all(m in places for m in muscles):
        for m in muscles:
            pos[f"{m}_{leg}"] = places[m]
    else:  # a body whose description places not every muscle: a circle
        for i, m in enumerate(muscles):
            a = math.pi / 2 - 2 * math.pi * i / max(1, len(muscles))
            pos[f"{m}_{leg}"] = (0.5 + 0.32 * math.cos(a), 0.5 + 0.36 * math.sin(a))
    pos[TRUNK] = TRUNK_POS
    return pos


def _render_matplotlib(g: nx.MultiDiGraph, leg: str, out: Path) -> Path:
    # imported here: matplotlib takes a second to load, and graphviz renders without it
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyArrowPatch, FancyBboxPatch, Patch

    colors = _group_colors(g.graph["groups"])
    slot_of = g.graph.get("slot_of", {})
    pos = _positions(g, leg)
    fig, ax = plt.subplots(figsize=(11, 8.5))
    ax.set_xlim(-0.14, 1.14)
    ax.set_ylim(0.0, 1.04)
    ax.axis("off")
    renderer = fig.canvas.get_renderer()
    to_data = ax.transData.inverted()

    def write_row(x: float, y: float, entries, align_right: bool) -> None:
        """Draw entries left to right starting at x (or ending at x), each in its group's colour."""
        texts = []
        for sym, group, slot, _src in entries:
            label = f"${sym}^{{{_sup(group)}}}$"
            if slot:
                label += f" {slot}"
            texts.append((label, MAGENTA if slot else colors[group], bool(slot)))
        cursor = x
        drawn = []
        for label, color, bold in texts:
            t = ax.text(cursor, y, label, color=color, fontsize=11, va="center", ha="left",
                        fontweight="bold" if bold else "normal")
            bb = t.get_window_extent(renderer=renderer)
            (x0, _), (x1, _) = to_data.transform([(bb.x0, bb.y0), (bb.x1, bb.y1)])
            cursor += (x1 - x0) + 0.012
            drawn.append((t, x1 - x0))
        if align_right and drawn:
            width = cursor - x
            for t, _w in drawn:
                t.set_x(t.get_position()[0] - width)

    # nodes and their self-feedback parameters
    for n, (x, y) in pos.items():
        d = g.nodes[n]
        name = "trunk pitch" if n == TRUNK else _label(g, d["muscle"])
        half = 0.075 if n == TRUNK else 0.055
        box = FancyBboxPatch((x - half, y - 0.028), 2 * half, 0.056, boxstyle="round,pad=0.006",
                             facecolor="#f1f1f1" if n != TRUNK else "#fff7d6", edgecolor="#333333", lw=1.2, zorder=3)
        ax.add_patch(box)
        ax.text(x, y, name, ha="center", va="center", fontsize=13, fontweight="bold", zorder=4)
        if n == TRUNK:
            continue
        entries = _entries(g, n, self_only=True)
        by_group: dict[str, list] = {}
        for e in entries:
            by_group.setdefault(e[1], []).append(e)
        left_side = x < 0.5
        rows = [row[i:i + 4] for row in by_group.values() for i in range(0, len(row), 4)]
        for i, row in enumerate(rows):
            yy = y + 0.018 * (len(rows) - 1) - 0.036 * i
            if left_side:
                write_row(x - 0.07, yy, row, align_right=True)
            else:
                write_row(x + 0.07, yy, row, align_right=False)

    # pathways between different nodes: one arrow per (source, target, group)
    merged: dict[tuple[str, str, str], list] = {}
    for src, dst, data in g.edges(data=True):
        if src == dst or src not in pos or dst not in pos:
            continue
        merged.setdefault((src, dst, data["group"]), []).append(data)
    pair_count: dict[tuple[str, str], int] = {}
    for (src, dst, group), items in merged.items():
        k = pair_count.get((src, dst), 0)
        pair_count[(src, dst)] = k + 1
        slots = sorted({slot_of[p] for d in items for p in (d["gain_param"], d["threshold_param"]) if p in slot_of})
        color = MAGENTA if slots else colors[group]
        (x0, y0), (x1, y1) = _edge_point(pos[src], pos[dst], src == TRUNK), _edge_point(pos[dst], pos[src], False)
        if src == TRUNK:
            rad = (-0.12 if x1 < 0.5 else 0.12) * (1 + 0.8 * k)
        else:
            rad = 0.22 + 0.16 * k
        arrow = FancyArrowPatch((x0, y0), (x1, y1), connectionstyle=f"arc3,rad={rad}", arrowstyle="-|>",
                                mutation_scale=15, lw=2.6 if slots else (1.1 if src == TRUNK else 1.7),
                                color=color, shrinkA=1, shrinkB=1, zorder=2,
                                alpha=0.6 if src == TRUNK and not slots else 0.95,
                                linestyle="--" if src == TRUNK else "-")
        ax.add_patch(arrow)
        if src == TRUNK:
            continue  # the PD gains are listed beside the target muscle
        symbols = r"\,".join(SYMBOL[d["term"]][0] for d in items)
        label = f"${symbols}^{{{_sup(group)}}}$" + (" " + " ".join(slots) if slots else "")
        # the label sits on the arc's midpoint (a quadratic Bézier whose control point is offset by rad)
        mx, my = (x0 + x1) / 2, (y0 + y1) / 2
        dx, dy = x1 - x0, y1 - y0
        cx, cy = mx + rad * dy, my - rad * dx
        lx, ly = 0.25 * x0 + 0.5 * cx + 0.25 * x1, 0.25 * y0 + 0.5 * cy + 0.25 * y1
        ax.text(lx, ly, label, color=color, fontsize=10, ha="center", va="center", zorder=5,
                fontweight="bold" if slots else "normal",
                bbox={"boxstyle": "round,pad=0.15", "facecolor": "white", "edgecolor": "none", "alpha": 0.9})

    handles = [Patch(facecolor=colors[name], label=f"({name}): " + " ".join(_abbrev(p) for p in phases))
               for name, phases in g.graph["groups"].items()]
    if slot_of:
        lam = g.graph["residual_scale"]
        slots = ", ".join(sorted(set(slot_of.values())))
        handles.append(Patch(facecolor=MAGENTA, label=f"residual slots {slots}: p = p0·(1 + {lam:g}·a)"))
    ax.legend(handles=handles, loc="lower center", ncol=min(4, len(handles)), frameon=False, fontsize=10,
              bbox_to_anchor=(0.5, -0.02))
    sides = "both legs share these parameters" if g.graph["symmetric"] else f"leg {leg}"
    ax.set_title(f"{g.graph['name']} — reflex topology, leg {leg} ({sides})\n"
                 "arrows j → i: feedback from j onto i; beside each muscle: self-feedback and trunk PD "
                 "(dashed from the trunk)", fontsize=11)
    fig.tight_layout()
    fig.savefig(out, dpi=150 if out.suffix.lower() == ".png" else None)
    plt.close(fig)
    return out


def _sup(group: str) -> str:
    """A group name as a mathtext superscript, `(sw_la)` without the underscore turning into a subscript."""
    return r"(\mathrm{" + group.replace("_", r"\_") + "})"


def _edge_point(center, toward, trunk: bool) -> tuple[float, float]:
    """Where the chord from `center` to `toward` leaves the node's box (boxes are drawn above arrows)."""
    cx, cy = center
    dx, dy = toward[0] - cx, toward[1] - cy
    half_w, half_h = (0.085 if trunk else 0.064), 0.036
    scale = min(half_w / abs(dx) if dx else float("inf"), half_h / abs(dy) if dy else float("inf"))
    return cx + dx * scale, cy + dy * scale


def _abbrev(phase: str) -> str:
    return {"EarlyStance": "ES", "LateStance": "LS", "Liftoff": "LO", "Swing": "SW", "Landing": "LA"}.get(phase, phase)
