"""Certification bound to content: a set is certified only with the hash of the θ it was certified with, so an
edit (with or without the file's content hash) or a forged flag leaves it uncertified, whatever the file says."""

import json
from importlib import resources

import numpy as np
import pytest

from wmpc_fmi.errors import ParameterError
from wmpc_fmi.mpc.catalog import Catalog, set_hash
from wmpc_fmi.mpc.ocp import THETA_EXPERT


def _shipped() -> dict:
    return json.loads(resources.files("wmpc_fmi.data").joinpath("catalog_default.json").read_text())


def _two() -> np.ndarray:
    th = np.tile(THETA_EXPERT, (2, 1))
    th[1, 0] = 8.0
    return th


def test_the_shipped_catalog_is_certified_set_by_set():
    raw = _shipped()
    cat = Catalog.load(resources.files("wmpc_fmi.data").joinpath("catalog_default.json"))
    assert cat.uncertified() == [] and not cat.integrity and all(c is True for c in cat.certified)
    assert [s["certified_hash"] for s in raw["sets"]] == [set_hash(r) for r in cat.theta]


@pytest.mark.parametrize("drop_hash", [True, False])
def test_an_edited_set_is_not_certified(tmp_path, drop_hash):
    raw = _shipped()
    raw["sets"][3]["theta"][2] += 1.0
    if drop_hash:
        raw.pop("content_hash")
    f = tmp_path / "c.json"
    f.write_text(json.dumps(raw))
    if not drop_hash:  # the stored content hash no longer matches: refused outright
        with pytest.raises(ParameterError, match="content_hash .* does not match its sets"):
            Catalog.load(f)
        return
    cat = Catalog.load(f)
    assert cat.certified[3] is None and all(c is True for i, c in enumerate(cat.certified) if i != 3)
    (why,) = cat.uncertified()
    assert why.startswith("set 3: certified: True for θ") and "edited after certification" in why
    # saved again, the set carries no certification: the edit cannot be laundered by a round trip
    again = Catalog.load(cat.save(tmp_path / "again.json"))
    assert again.certified[3] is None and "certified_hash" not in json.loads((tmp_path / "again.json").read_text())[
        "sets"][3]


def test_a_forged_or_unhashed_flag_is_not_certified(tmp_path):
    f = tmp_path / "c.json"
    f.write_text(json.dumps({"sets": [{"theta": list(THETA_EXPERT), "certified": True},
                                      {"theta": list(THETA_EXPERT * 1.01), "certified": True,
                                       "certified_hash": set_hash(THETA_EXPERT)}]}))
    cat = Catalog.load(f)
    assert cat.certified == (None, None)
    assert [w.split(":")[0] for w in cat.uncertified()] == ["set 0", "set 1"]
    assert "no certified_hash" in cat.uncertified()[0] and "edited after certification" in cat.uncertified()[1]


def test_certified_in_code_round_trips_and_subsets_keep_the_binding(tmp_path):
    cat = Catalog(_two(), 0, certified=(True, False))
    assert cat.certified_hash == tuple(set_hash(r) for r in _two())
    back = Catalog.load(cat.save(tmp_path / "c.json"))
    assert back.certified == (True, False) and back.uncertified() == ["set 1: failed certification"]
    sub = back.subset([0])
    assert sub.certified == (True,) and sub.uncertified() == []
    assert Catalog(_two()).uncertified() == ["set 0: never certified", "set 1: never certified"]


def test_certification_records_what_it_certified(monkeypatch):
    """``certify_catalog`` binds each flag to its set and the record to the certified catalog's hash."""
    import wmpc_fmi.mobo.certify as certify

    def laps(theta, track, **kw):
        return [{"feasible": i == 0, "rms_lat_m": 0.1, "rms_vel_mps": 0.2, "solver_failures": 0,
                 "max_abs_lat_m": 2.5 * i, "stopped_early": False, "max_gg_ratio": 1.0, "driven_s": 1.0}
                for i in range(len(theta))]

    monkeypatch.setattr(certify, "nominal_laps", laps)
    cat = Catalog(_two(), 0)
    full, safe = certify.certify_catalog(cat, certify.CertifyOptions(tracks=("oval",)))
    assert full.certified == (True, False) and full.certified_hash == tuple(set_hash(r) for r in _two())
    assert full.provenance["certification"]["catalog_hash"] == cat.content_hash
    assert safe.uncertified() == [] and len(safe) == 1


@pytest.mark.parametrize("default, needle", [(2.7, "default = 2.7: must be an integer"),
                                             ("abc", "default = 'abc'"), (True, "default = True"),
                                             (5, "default set 5 must be an integer in [0, 1]")])
def test_a_bad_default_is_refused_not_truncated(tmp_path, default, needle):
    f = tmp_path / "c.json"
    f.write_text(json.dumps({"default": default, "sets": [{"theta": list(r)} for r in _two()]}))
    with pytest.raises(ParameterError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        Catalog.load(f)
