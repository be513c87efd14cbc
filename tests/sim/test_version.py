"""The evaluation version: one id of what scores a lap, changing with the profile, the controller spec it
compiles in (an integrator default included), a track's reference, the vehicle and the metric version."""

import dataclasses

import pytest

from wmpc_fmi.mpc import profile as profile_mod
from wmpc_fmi.sim import version as V


def test_the_same_inputs_give_the_same_id_and_other_tracks_another():
    a = V.evaluation_version("paper", ["oval"])
    assert a == V.evaluation_version("paper", ["oval"])
    assert a["format"] == V.FORMAT and a["metric_version"] == V.METRIC_VERSION and len(a["id"]) == 16
    assert V.evaluation_version("paper", ["oval", "tech"])["id"] != a["id"]
    assert V.evaluation_version("ideal", ["oval"])["id"] != a["id"]
    assert V.compare_versions(a, a) == []


def test_a_new_controller_default_rekeys_without_a_bump(monkeypatch):
    """What branch i29's integrator change does: the compiled spec changes, so the profile digest does."""
    before = V.evaluation_version("paper", ["oval"])
    orig = profile_mod.LoopProfile.ocp_spec
    monkeypatch.setattr(profile_mod.LoopProfile, "ocp_spec", lambda self, base=None: dataclasses.replace(
        orig(self, base), N=orig(self, base).N + 1))
    after = V.evaluation_version("paper", ["oval"])
    assert after["id"] != before["id"] and after["tracks"] == before["tracks"]
    assert [d.split(":")[0] for d in V.compare_versions(before, after)] == ["profile_digest"]


def test_metric_version_and_track_reference_are_compared(monkeypatch):
    before = V.evaluation_version("paper", ["oval"])
    monkeypatch.setattr(V, "METRIC_VERSION", V.METRIC_VERSION + 1)
    assert V.evaluation_version("paper", ["oval"])["id"] != before["id"]
    moved = {**before, "tracks": {"oval": "0" * 64}}
    assert V.compare_versions(moved, before) == [f"track oval: recorded reference {'0' * 12}, now "
                                                 f"{before['tracks']['oval'][:12]}"]
    assert "no evaluation version recorded" in V.compare_versions(None, before)[0]


def test_usage_changes_the_track_digest():
    assert V.track_digest("oval") != V.track_digest("oval", {"usage_lat": 0.85, "usage_lon": 0.85})
    with pytest.raises(ValueError):
        V.track_digest("no-such-track")
