"""Write a small topology, check it, see what a mistake looks like, format it, and render it.

    .venv/bin/python examples/lang_write_topology.py [OUT_DIR]
"""

from __future__ import annotations

import sys
from pathlib import Path

import reflexdsl
from reflexdsl.lang.tools.fmt import format_text
from reflexdsl.lang.tools.render import render

ANKLE = """\
# an ankle-only controller: soleus force feedback in stance, tibialis length feedback all the time
topology ankle_demo
model H0918
muscles hamstrings bifemsh glut_max iliopsoas rect_fem vasti gastroc soleus tib_ant
legs r l symmetric
group all = EarlyStance LateStance Liftoff Swing Landing
group st = EarlyStance LateStance
let $ankle = 35 ms
during all { tib_ant length(gain 0.63 in [0, 10], rest 0.55 in [0.5, 2]) delay $ankle }
during st {
  soleus force(gain 1.2 in [0, 10]) delay $ankle
  tib_ant <- soleus force(gain -0.6 in [-2, 0]) delay $ankle
}
residual { a1 = S00011.soleus.KF }
"""


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else Path("out/lang_examples")
    out.mkdir(parents=True, exist_ok=True)
    topo = reflexdsl.loads(ANKLE, "ankle_demo.reflex")
    kernel = reflexdsl.compile(topo)
    print(f"{topo.name}: {len(kernel.param_names)} parameters {kernel.param_names}, slots {kernel.residual_params}")

    # a typo and a value outside its bounds: every problem is reported at once, with a caret and a hint
    broken = ANKLE.replace("soleus force(gain 1.2", "solues force(gain 12")
    try:
        reflexdsl.loads(broken, "ankle_demo.reflex")
    except reflexdsl.ReflexError as err:
        print(err)
        assert {d.code for d in err.diagnostics} == {"E301", "E402"}

    formatted = format_text(ANKLE, "ankle_demo.reflex")
    assert reflexdsl.loads(formatted).same_structure(topo)
    (out / "ankle_demo.reflex").write_text(formatted)
    png = render(topo, out / "ankle_demo.png")
    print(f"wrote {out / 'ankle_demo.reflex'} (formatted) and {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
