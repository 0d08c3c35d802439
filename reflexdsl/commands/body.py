"""`reflexdsl body list | show NAME | build NAME`: the registered bodies, one description, building a body's MJCF."""

from __future__ import annotations

import argparse

from reflexdsl.errors import UserError

EXAMPLES = """examples:
  reflexdsl body list                          # the registered bodies and where their MJCF comes from
  reflexdsl body show myolegs22                # muscles, coordinates, feet, fall rule, initial state, observation
  reflexdsl body build myolegs22               # make its MJCF now (make install does; else the first use does)
  reflexdsl body show path/to/my_leg.body.toml # a body of your own (docs/MODEL.md, "Bring your own model")"""


def register(subparsers) -> None:
    p = subparsers.add_parser("body", help="the musculoskeletal bodies: list, show, build",
                              description="Bodies are data: one description per model (NAME.body.toml beside its "
                                          "MJCF, reflexdsl/bodyfile.py). A topology's `model NAME` or "
                                          "`model \"PATH\"` picks one.",
                              epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("action", choices=("list", "show", "build"))
    p.add_argument("body", nargs="?", help="a registered body name or a .body.toml path (show, build)")
    p.set_defaults(func=run)


def run(args) -> int:
    from reflexdsl.bodyfile import load_body_description, registered_bodies

    if args.action == "list":
        for name, path in registered_bodies().items():
            desc = load_body_description(path)
            source = desc.mjcf if desc.mjcf else f"built from {', '.join(f'{p} {v}' for p, v in desc.build.packages.items())}"
            print(f"{name:<12} {len(desc.muscles) * 2:>3} muscles  {source}")
            print(f"{'':<12} {desc.title}")
        return 0
    if args.body is None:
        raise UserError(f"`reflexdsl body {args.action}` needs a body (a name from `reflexdsl body list` or a path)")
    desc = load_body_description(args.body)
    if args.action == "build":
        return _build(desc)
    return _show(desc, args.body)


def _build(desc) -> int:
    from reflexdsl.envs.build import BuildError, build, built_path, install_hint

    if desc.build is None:
        print(f"{desc.name}: its MJCF ({desc.mjcf}) ships with reflexdsl; nothing to build")
        return 0
    try:
        path = build(desc)
    except BuildError as exc:
        raise UserError(str(exc), hint=install_hint(desc), exit_code=1) from None
    assert path == built_path(desc)
    print(f"built {desc.name}: {path}")
    return 0


def _show(desc, given: str) -> int:
    from reflexdsl.envs.build import BuildError
    from reflexdsl.envs.model import BodyError, load_body

    try:
        body = load_body(given)
    except (BuildError, BodyError) as exc:
        raise UserError(str(exc), exit_code=1) from None
    f = desc.fall
    print(f"body          {desc.title}")
    print(f"source        {desc.source}")
    print(f"mjcf          {body.mjcf_path}")
    print(f"muscles       {body.n_muscles}: {' '.join(desc.muscles)} × legs {' '.join(desc.legs)}")
    print(f"coordinates   {' '.join(body.coordinates)}  (trunk pitch {desc.root.pitch})")
    print(f"feet          {'; '.join(f'{leg}: ' + ' '.join(g) for leg, g in zip(desc.legs, desc.contacts.feet, strict=True))}")
    print(f"mass          {body.total_mass:.2f} kg, body weight {body.body_weight:.1f} N, leg length {desc.leg_length_m} m")
    print(f"fall          COM below {f.com_height_min} m or {desc.bodies.trunk} COM below {f.trunk_height_min} m")
    start = desc.initial_state.keyframe or desc.initial_state.figures_key
    print(f"start         {start}; muscle sensors {desc.muscle_sensors.kind}; limits {desc.limits.kind}")
    print(f"observation   {body.observation.dim} values: " + ", ".join(f"{n} {s}" for n, s in body.observation.blocks_and_sizes))
    if desc.defaults is not None:
        print(f"shipped       {desc.defaults.topology}" + (f", {desc.defaults.params}" if desc.defaults.params else ""))
    return 0
