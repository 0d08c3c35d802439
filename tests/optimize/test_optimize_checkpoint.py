"""The optimizer checkpoint (`NAME.ckpt.npz`): data only, replayed exactly, and forged files refused unread."""

import io
import json
import pickle
import zipfile

import numpy as np
import pytest

from reflexdsl.cli import main

TOPOLOGY = "topologies/h0918_rs2.reflex"
TINY = ["--popsize", "4", "--workers", "1", "--episode", "1.5", "--initial-states", "1", "--no-progress"]


def optimize(out, generations, *extra):
    return main(["optimize", TOPOLOGY, "--speed", "1.2", "--out", str(out), "--generations", str(generations),
                 *TINY, *extra])


def test_a_resumed_run_equals_an_uninterrupted_one(tmp_path, capsys):
    whole, parts = tmp_path / "whole.params.json", tmp_path / "parts.params.json"
    assert optimize(whole, 3) == 0
    assert optimize(parts, 1) == 0
    assert optimize(parts, 3, "--resume") == 0
    capsys.readouterr()
    a, b = json.loads(whole.read_text()), json.loads(parts.read_text())
    assert a["params"] == b["params"] and a["extra"]["init_offsets"] == b["extra"]["init_offsets"]
    for key in ("best_cost", "cost_terms", "validated", "generations"):
        assert a["extra"]["optimization"][key] == b["extra"]["optimization"][key], key
    with np.load(tmp_path / "whole.ckpt.npz") as za, np.load(tmp_path / "parts.ckpt.npz") as zb:
        for name in ("asks", "costs", "best_x"):
            assert np.array_equal(za[name], zb[name]), name
    rows = [[line.split(",")[:6] for line in (tmp_path / f"{n}.log.csv").read_text().splitlines()]
            for n in ("whole", "parts")]
    assert rows[0] == rows[1]


class Plant:
    """Pickling this makes unpickling create `marker` (what a forged checkpoint would do)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def forged_npz(marker) -> bytes:
    """An .npz whose 'meta' member is an object array, i.e. a pickle that creates `marker` when loaded."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        header = io.BytesIO()
        np.lib.format.write_array_header_1_0(header, {"descr": "|O", "fortran_order": False, "shape": (1,)})
        archive.writestr("meta.npy", header.getvalue() + pickle.dumps(np.array([Plant(marker)], dtype=object)))
        for name in ("asks", "costs", "best_x", "space_x0", "space_std"):
            member = io.BytesIO()
            np.save(member, np.zeros(1))
            archive.writestr(f"{name}.npy", member.getvalue())
    return buffer.getvalue()


@pytest.mark.parametrize("name, content", [
    ("x.ckpt.pkl", "pickle"),  # the old format: refused by name, never opened
    ("x.ckpt.npz", "pickle"),  # a pickle under the new name
    ("x.ckpt.npz", "npz"),  # a zip whose member is an object array
])
def test_a_crafted_checkpoint_runs_no_code(tmp_path, fails, name, content):
    marker = tmp_path / "pwned"
    data = pickle.dumps({"x": Plant(marker)}) if content == "pickle" else forged_npz(marker)
    (tmp_path / name).write_bytes(data)
    err = fails(["optimize", TOPOLOGY, "--speed", "1.2", "--out", str(tmp_path / "x.params.json"),
                 "--generations", "2", *TINY, "--resume"], 1)
    assert not marker.exists()
    assert ("old pickle format" in err) if name.endswith(".pkl") else ("not a readable optimizer checkpoint" in err)
    assert (tmp_path / name).read_bytes() == data  # untouched
    assert not (tmp_path / "x.params.json").exists()


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ckpt")
    assert optimize(folder / "s.params.json", 1) == 0
    return (folder / "s.ckpt.npz").read_bytes()


def rewrite(data: bytes, **changes) -> bytes:
    """The checkpoint with members replaced (the checksum is left as it was unless `meta` is given)."""
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        members = {k: z[k] for k in z.files}
    members.update(changes)
    buffer = io.BytesIO()
    np.savez(buffer, **members)
    return buffer.getvalue()


def meta_of(data: bytes) -> dict:
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        return json.loads(z["meta"].tobytes())


def as_meta(obj) -> np.ndarray:
    return np.frombuffer(json.dumps(obj).encode(), dtype=np.uint8)


@pytest.mark.parametrize("forge, message", [
    (lambda d: d[: len(d) // 2], "not a readable"),
    (lambda d: d[:200] + bytes([d[200] ^ 0xFF]) + d[201:], "not a readable"),
    (lambda d: b"", "not a readable"),
    (lambda d: rewrite(d, costs=np.zeros((1, 4)) + 1.0), "checksum mismatch"),
    (lambda d: rewrite(d, meta=as_meta([1, 2])), "not format"),
    (lambda d: rewrite(d, meta=as_meta({**meta_of(d), "generation": "1"})), "generation"),
    (lambda d: rewrite(d, meta=as_meta({**meta_of(d), "generation": -1})), "generation"),
    (lambda d: rewrite(d, meta=as_meta({**meta_of(d), "best": {"cost": "x"}})), "best"),
    (lambda d: rewrite(d, meta=as_meta({**meta_of(d), "history": {}})), "history"),
    (lambda d: rewrite(d, meta=np.frombuffer(b"[" * 100000, dtype=np.uint8)), "not JSON"),
    (lambda d: rewrite(d, meta=np.zeros(3)), "meta is not text"),
    (lambda d: rewrite(d, extra=np.zeros(1)), "unexpected members"),
])
def test_a_damaged_or_forged_checkpoint_is_refused(saved, tmp_path, fails, forge, message):
    path = tmp_path / "s.ckpt.npz"
    path.write_bytes(forge(saved))
    before = path.read_bytes()
    fails(["optimize", TOPOLOGY, "--speed", "1.2", "--out", str(tmp_path / "s.params.json"), "--generations", "2",
           *TINY, "--resume"], 1, message)
    assert path.read_bytes() == before


def test_resume_with_another_seed_is_refused(saved, tmp_path, fails):
    (tmp_path / "s.ckpt.npz").write_bytes(saved)
    fails(["optimize", TOPOLOGY, "--speed", "1.2", "--out", str(tmp_path / "s.params.json"), "--generations", "2",
           *TINY, "--seed", "7", "--resume"], 2, "seed 1, not 7")


def test_the_checkpoint_holds_no_pickle(saved):
    with zipfile.ZipFile(io.BytesIO(saved)) as archive:
        for info in archive.infolist():
            assert b"|O" not in archive.read(info)[:128], info.filename
