"""A shipped policy is a bundle: one folder that holds everything the policy runs on (docs/NAMING.md).

    policies/NAME/
      bundle.json          the manifest below
      policy.ckpt          the checkpoint (`reflexdsl train`); other *.ckpt of the folder (a first training stage)
                           were trained on the same nominal
      nominal.params.json  the nominal parameter file a residual policy was trained on: a copy, never replaced
      config.json          the training recipe (`reflexdsl train --config`); its env.params names the copy
      summary.json, eval.csv  what was measured

bundle.json of a residual policy (the walker's reflex controller, modulated):

    {"format": "reflexdsl.policy-bundle/1", "mode": "residual", "checkpoint": "policy.ckpt",
     "nominal": "nominal.params.json", "nominal_sha256": HEX,
     "topology": "topologies/h0918_rs2.reflex", "topology_hash": HEX,
     "residual": {"slots": ["sw.hamstrings.KL", ...], "scale": 0.5}}

and of a policy on the muscles themselves (E2E-RL `direct`, DEP-RL `dep`): no reflex controller runs, so there is
no nominal and no residual; the topology still sets the walker's body (its muscles) and the gait thresholds its
state machine detects phases by, and those thresholds (not in the structure hash) are recorded and checked:

    {"format": "reflexdsl.policy-bundle/1", "mode": "dep", "checkpoint": "policy.ckpt",
     "topology": "topologies/h0918_rs2.reflex", "topology_hash": HEX,
     "gait": {"stance_load_threshold": 0.3, ...}}

A manifest without "mode" is a residual bundle (the format's first bundles).

The topology is named, not copied: every tunable value the policy's controller uses is in the nominal copy, and
what the values mean (pathways, parameter names, bounds, delays: the structure hash, lang/model/fingerprint.py)
and which parameters the actions move (the residual slots and their scale, which the structure hash leaves out)
are recorded and checked each time the bundle is loaded. A topology whose structure or slots differ is refused
(BundleError, exit 1) rather than run with a policy whose actions would mean something else; a nominal copy that
is missing, edited (its sha256) or written for another structure is refused the same way. So shipping a better
`topologies/*.params.json` changes nothing a bundle runs on, and a bundle never has to be renamed for it.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from reflexdsl.errors import UserError
from reflexdsl.fileio import read_input, sha256_file
from reflexdsl.limits import finite, shown

from .checkpoint import CheckpointError

FORMAT = "reflexdsl.policy-bundle/1"
MANIFEST = "bundle.json"
NOMINAL = "nominal.params.json"
CHECKPOINT = "policy.ckpt"
MAX_MANIFEST_BYTES = 1 << 16


class BundleError(CheckpointError):
    """A bundle whose manifest, nominal copy or topology does not match (a bad input file: exit 1)."""


MODES = ("residual", "direct", "dep")  # the walker modes a bundle holds a policy of
MUSCLE_MODES = ("direct", "dep")  # those without a reflex controller: no nominal, no residual


@dataclass(frozen=True)
class Bundle:
    folder: Path
    checkpoint: str
    topology: str
    topology_hash: str
    mode: str = "residual"
    nominal: str | None = None  # residual bundles only
    nominal_sha256: str | None = None
    residual_slots: tuple[str, ...] | None = None
    residual_scale: float | None = None
    gait: tuple[tuple[str, float], ...] | None = None  # muscle bundles only: the topology's gait thresholds

    @property
    def nominal_path(self) -> Path | None:
        """The nominal copy the policy runs on; None for a policy on the muscles (it runs on none)."""
        return self.folder / self.nominal if self.nominal is not None else None

    @property
    def checkpoint_path(self) -> Path:
        return self.folder / self.checkpoint

    def topology_path(self) -> Path:
        """The topology file: as named (from the working directory), else from the repository the bundle sits in
        (policies/NAME/ -> the folder above policies/), else the installed shipped topology of that name."""
        from reflexdsl.resources import TOPOLOGIES

        named = Path(self.topology)
        for candidate in (named, self.folder.resolve().parent.parent / named, TOPOLOGIES / named.name):
            if candidate.is_file():
                return candidate
        raise BundleError(f"{self.folder}: the policy's topology {self.topology} is not here",
                          hint="run from the repository the policy was shipped in")

    def check_topology(self, topology: str | Path | None = None) -> Path:
        """The topology file the policy runs on (`topology`, default the bundle's), after checking that its
        structure hash and residual slots are the ones the policy was trained on; BundleError otherwise."""
        import reflexdsl
        from reflexdsl.lang.api import structure_hash

        path = Path(topology) if topology is not None else self.topology_path()
        try:
            topo = reflexdsl.load(path)
        except reflexdsl.ReflexError as exc:  # no such file, or not a valid topology
            first = str(exc).strip().splitlines()
            raise BundleError(f"the topology {path} for the policy in {self.folder} does not load: "
                              f"{first[0][:300] if first else 'invalid'}") from None
        got = structure_hash(topo)
        if got != self.topology_hash:
            raise BundleError(
                f"{path} has structure hash {got[:12]}…, but the policy in {self.folder} was trained on "
                f"{self.topology_hash[:12]}… ({self.topology}): its pathways, parameter names, bounds or delays "
                f"changed since",
                hint=f"restore the topology the policy was trained on (`git log -- {self.topology}`), or retrain: "
                     f"reflexdsl train --config {self.folder / 'config.json'} --out RUN")
        kernel = reflexdsl.compile(topo)
        if self.mode in MUSCLE_MODES:
            gait, recorded = gait_of(kernel), dict(self.gait or ())
            if gait != self.gait:
                changed = ", ".join(f"{k} {recorded.get(k)} -> {v}" for k, v in gait if recorded.get(k) != v) \
                    or "its names"
                raise BundleError(
                    f"{path} sets other gait thresholds than the ones the policy in {self.folder} was trained "
                    f"with ({changed})", hint="restore the topology's gait block, or retrain")
            return path
        slots, scale = tuple(kernel.residual_params), float(kernel.residual_scale)
        if slots != self.residual_slots or scale != self.residual_scale:
            raise BundleError(
                f"{path} declares the residual slots {', '.join(slots)} (scale {scale:g}), but the policy in "
                f"{self.folder} was trained on {', '.join(self.residual_slots)} (scale {self.residual_scale:g})",
                hint="its actions would move other parameters; restore the topology's residual block, or retrain")
        return path


def find_bundle(path: str | Path) -> Bundle | None:
    """The bundle `path` belongs to (a bundle folder, or a checkpoint file inside one), read and checked; None
    for anything else (a run folder, a checkpoint elsewhere)."""
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    if not (folder / MANIFEST).exists():
        return None
    return read_bundle(folder)


def read_bundle(folder: str | Path) -> Bundle:
    """The manifest of a bundle folder, checked against the folder's files: the checkpoint is there and, for a
    residual policy, so is the nominal copy, the file the policy was trained on (sha256), written for the recorded
    structure; a policy on the muscles names no nominal and records the gait thresholds. BundleError otherwise."""
    folder = Path(folder)
    manifest = folder / MANIFEST

    def bad(problem: str, hint: str | None = None) -> BundleError:
        return BundleError(f"{manifest}: {problem}",
                           hint=hint or "a bundle folder is written by tools/ship_policy.py; do not edit its files")

    try:  # a FIFO or a device is refused unread (a read would wait forever), a large file by its size
        doc = json.loads(read_input(manifest, "bundle manifest", MAX_MANIFEST_BYTES).decode("utf-8"))
    except UserError as exc:
        raise bad(exc.message.removeprefix(f"bundle manifest {manifest}: ")) from None
    except (UnicodeDecodeError, ValueError) as exc:
        raise bad(f"is not JSON: {str(exc).splitlines()[0][:200]}") from None
    except RecursionError:
        raise bad("is nested too deeply to be a manifest") from None
    if not isinstance(doc, dict):
        raise bad("is not a JSON object")
    if doc.get("format") != FORMAT:
        raise bad(f"format must be {FORMAT!r}, got {doc.get('format')!r}")
    mode = doc.get("mode", "residual")
    if mode not in MODES:
        raise bad(f"mode must be one of {', '.join(MODES)}, got {shown(mode)}")
    muscles = mode in MUSCLE_MODES
    fields: dict[str, Any] = {"mode": mode}
    for key in ("checkpoint", "topology", "topology_hash") + (() if muscles else ("nominal", "nominal_sha256")):
        value = doc.get(key)
        if not isinstance(value, str) or not value:
            raise bad(f"{key} must be a non-empty string, got {shown(value)}")
        fields[key] = value
    for key in ("checkpoint", "nominal"):
        if key in fields and Path(fields[key]).name != fields[key]:
            raise bad(f"{key} must name a file of the bundle folder, got {fields[key]!r}")
    if muscles:
        extra = sorted(k for k in ("nominal", "nominal_sha256", "residual") if doc.get(k) is not None)
        if extra:
            raise bad(f"a {mode} policy runs on the muscles, without a reflex controller: {', '.join(extra)} "
                      f"must be absent")
        gait = doc.get("gait")
        if not isinstance(gait, dict) or not gait or not all(isinstance(k, str) and finite(v)
                                                              for k, v in gait.items()):
            raise bad("gait must be an object of the topology's gait thresholds (finite numbers)")
        bundle = Bundle(folder, gait=tuple(sorted((k, float(v)) for k, v in gait.items())), **fields)
    else:
        bundle = _residual_bundle(folder, doc, fields, bad)
    if not bundle.checkpoint_path.is_file():
        raise bad(f"its checkpoint {bundle.checkpoint} is not in {folder}")
    return bundle


def _residual_bundle(folder: Path, doc: dict, fields: dict[str, Any], bad) -> Bundle:
    """A residual bundle's slots and scale, and its nominal copy checked: there, the file the policy was trained
    on (sha256), written for the recorded structure."""
    residual = doc.get("residual")
    if not isinstance(residual, dict):
        raise bad("residual must be an object with slots and scale")
    slots, scale = residual.get("slots"), residual.get("scale")
    if not isinstance(slots, list) or not all(isinstance(s, str) for s in slots):
        raise bad("residual.slots must be a list of parameter names")
    if not finite(scale):
        raise bad(f"residual.scale must be a finite number, got {shown(scale)}")
    bundle = Bundle(folder, residual_slots=tuple(slots), residual_scale=float(scale), **fields)
    nominal = bundle.nominal_path
    if not nominal.is_file():
        raise bad(f"the nominal parameter file {bundle.nominal} the policy was trained on is not in {folder}",
                  hint="restore it from git (`git checkout -- FILE`); the policy runs on no other file")
    data = nominal.read_bytes()  # read once: its digest, then its recorded structure
    if hashlib.sha256(data).hexdigest() != bundle.nominal_sha256:
        raise bad(f"{nominal} is not the file the policy was trained on (its sha256 differs from the recorded "
                  f"{bundle.nominal_sha256[:12]}…)",
                  hint="restore it from git; to try the policy on other values, pass them with --params instead")
    try:
        recorded = json.loads(data.decode("utf-8")).get("topology_hash")
    except (ValueError, AttributeError):  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        recorded = None
    if recorded != bundle.topology_hash:
        raise bad(f"{nominal} was written for topology_hash {str(recorded)[:12]}…, the manifest records "
                  f"{bundle.topology_hash[:12]}…")
    return bundle


def gait_of(kernel) -> tuple[tuple[str, float], ...]:
    """A kernel's gait thresholds, sorted by name: what a muscle bundle records of its topology."""
    return tuple(sorted((str(k), float(v)) for k, v in dict(kernel.gait).items()))


def write_bundle(folder: str | Path, params: str | Path | None, topology: str | Path, *,
                 topology_name: str | None = None, checkpoint: str = CHECKPOINT, mode: str = "residual") -> Bundle:
    """Make `folder` (holding `checkpoint`) a bundle of a `mode` policy and write the manifest for `topology`
    (recorded as `topology_name`, default the path as given). A residual policy's `params` is copied in as
    nominal.params.json and must be valid for the topology (ReflexError otherwise); a policy on the muscles
    (direct, dep) runs on no parameter file, so `params` must be None. Returns the bundle, read back."""
    import reflexdsl
    from reflexdsl.fileio import write_json_atomic
    from reflexdsl.lang.api import structure_hash

    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    if (params is None) != (mode in MUSCLE_MODES):
        raise ValueError("a residual bundle needs its nominal parameter file; a direct or dep bundle has none")
    folder = Path(folder)
    topo = reflexdsl.load(topology)
    kernel = reflexdsl.compile(topo)
    manifest = {"format": FORMAT, "mode": mode, "checkpoint": checkpoint, "topology": str(topology_name or topology),
                "topology_hash": structure_hash(topo)}
    if mode in MUSCLE_MODES:
        manifest["gait"] = dict(gait_of(kernel))
    else:
        reflexdsl.read_params(params, topo)  # E701-E705 for a file of another topology or structure
        target = folder / NOMINAL
        if Path(params).resolve() != target.resolve():
            shutil.copyfile(params, target)
        manifest.update({"nominal": NOMINAL, "nominal_sha256": sha256_file(target),
                         "residual": {"slots": list(kernel.residual_params), "scale": float(kernel.residual_scale)}})
    write_json_atomic(folder / MANIFEST, manifest)
    return read_bundle(folder)


def policy_params(policy, path: str, topology: str | Path | None, params: str | None) -> str | None:
    """The parameter file a command runs `policy` (loaded from `path`) on: `params` if given, else the policy's
    own (a bundle's nominal copy, a run's training file; UserError, exit 1, when that file is not here). For a
    bundle, a given `topology` must have the structure and residual slots it was trained on (BundleError), and a
    `params` whose values differ from its nominal copy runs as asked, with a note on stderr: every recorded
    result of the bundle is on its nominal. A policy on the muscles ignores a given `params`, with a note."""
    import sys

    bundle = getattr(policy, "bundle", None)
    if bundle is not None and topology is not None:
        bundle.check_topology(topology)
    if params is None:
        params = policy.config.get("params")
        if params is not None and not Path(params).is_file():
            raise UserError(f"{params}: the policy's parameter file is not here",
                            hint="run from the directory it was trained in, or give --params", exit_code=1)
        return params
    if policy.mode in MUSCLE_MODES:  # a bundle of one or a run's checkpoint: no reflex controller to set
        print(f"note: {path} is a {policy.mode} policy on the muscles; it runs no reflex controller and ignores "
              f"--params {params}", file=sys.stderr)
        return None
    if bundle is not None and Path(params).is_file() and sha256_file(Path(params)) != bundle.nominal_sha256:
        print(f"note: {params} is not the nominal {path} was trained on ({bundle.nominal_path}); the policy runs "
              f"on {params} as asked", file=sys.stderr)
    return params
