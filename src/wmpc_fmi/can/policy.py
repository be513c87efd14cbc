"""Which policy the policy ECU runs: the shipped ``policy.onnx``, an untrained one, or the default set.

Specs (``policy:`` in a scenario file):

- ``auto`` (default): the shipped ``wmpc_fmi/data/policy.onnx`` if it exists and fits the controller's
  catalog, else the shipped group rule ``wmpc_fmi/data/rule_default.json`` if it fits (the rule ships where
  no learned policy beats it, docs/rl.md), else an untrained policy (a freshly initialised PPO network
  exported to ONNX, clearly labelled as such, with the reason);
- ``shipped``: the shipped policy (an error where there is none);
- ``untrained``: an untrained PPO network (seed 0) exported to ONNX for the controller's catalog;
- ``default``: no policy, the catalog's default set every switching time;
- ``constant:K``: catalog set ``K`` every switching time;
- a path to an ``.onnx`` file;
- a path to a group rule ``.json`` (:mod:`wmpc_fmi.rl.rule`; the node tells it the car's place on the
  planner's reference before each decision).

Every ONNX policy is run by :class:`~wmpc_fmi.rl.onnx_policy.OnnxPolicy`, which checks its action
count and stored catalog hash against the controller's catalog.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from ..errors import ConfigError
from ..mpc.catalog import Catalog

log = logging.getLogger(__name__)

SHIPPED_POLICY = Path(str(resources.files("wmpc_fmi.data").joinpath("policy.onnx")))
SHIPPED_RULE = Path(str(resources.files("wmpc_fmi.data").joinpath("rule_default.json")))


@dataclass
class ResolvedPolicy:
    """A policy ready for the policy node.

    Attributes:
        policy: has ``step(obs) -> int``. label: what it is, for summaries and tables. kind: ``shipped``,
        ``untrained``, ``onnx``, ``default`` or ``constant``. path: its ONNX file, if any. hash32: the
        catalog hash its frames carry. default_only: no trained policy behind it.
    """

    policy: object
    label: str
    kind: str
    path: Path | None
    hash32: int
    default_only: bool = False
    env_options: object = None

    def info(self) -> dict:
        return {"label": self.label, "kind": self.kind, "path": str(self.path) if self.path else None,
                "catalog_hash32": f"0x{self.hash32:08x}"}


def catalog_of(controller) -> Catalog:
    """The catalog compiled into an exported controller (same content hash as the one exported)."""
    return Catalog(controller.table.copy(), controller.default_set, source=str(controller.lib.path))


_UNTRAINED: dict[tuple[str, int], Path] = {}


def untrained_onnx(catalog: Catalog, ref, out: str | Path, *, seed: int = 0) -> Path:
    """Export an untrained PPO policy (random initial network, fixed seed) for ``catalog`` to ``out``.

    Used where no trained policy is shipped, and by the tests (about 3 s, most of it importing torch).
    Within one process the first export for a catalog and seed is reused (it does not depend on the track).
    """
    import shutil

    key = (catalog.content_hash, int(seed))
    done = _UNTRAINED.get(key)
    if done is not None and done.is_file():
        out = Path(out)
        if done.resolve() != out.resolve():
            out.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(done, out)
        return out
    from ..common.extras import require_extra

    require_extra("rl", "an untrained policy (policy: untrained, or auto without a fitting shipped policy)")
    from stable_baselines3 import PPO

    from ..rl.config import EnvOptions
    from ..rl.env import WmpcEnv
    from ..rl.onnx_export import export_onnx
    from ..rl.policy import SB3Policy

    options = EnvOptions(tracks=(ref.name,))
    env = WmpcEnv(options, catalog, references=[ref])
    model = PPO("MlpPolicy", env, seed=seed, device="cpu", n_steps=64, batch_size=64)
    path = export_onnx(SB3Policy(model, catalog), out, catalog=catalog, env_options=options)
    env.close()
    _UNTRAINED[key] = Path(path)
    return path


#: the policy specs that name no file
NAMED_POLICIES = ("auto", "shipped", "untrained", "default")


def _unhashed(path, allow: bool, where: str) -> None:
    """An ONNX policy without ``wmpc.catalog_hash`` is refused unless ``allow`` (then a warning)."""
    msg = (f"{where}: policy {path}: carries no catalog hash (wmpc.catalog_hash), so nothing checks that its "
           "actions index this controller's catalog (it may select other sets than it was trained for); export "
           "it with wmpc rl export-onnx --catalog, or pass --allow-unhashed-policy")
    if not allow:
        raise ConfigError(msg)
    log.warning("%s; run anyway (--allow-unhashed-policy)", msg.split("; export")[0])


def check_policy_spec(spec, *, allow_unhashed: bool = False, where: str = "policy", catalog=None) -> None:
    """Check a policy spec as far as it can be without the controller (before anything is built): a known
    name, ``constant:K`` with an integer K >= 0, or a readable ``.onnx`` policy (with a catalog hash unless
    ``allow_unhashed``) or group rule ``.json``; given the ``catalog`` the controller will carry, K, the
    policy's action count and catalog hash against it.

    Raises:
        ConfigError, PolicyError: naming ``where``, the spec and what is valid.
    """
    if spec is None or str(spec) in NAMED_POLICIES:
        return
    spec = str(spec)
    if spec.startswith("constant:"):
        k = spec.split(":", 1)[1]
        if not (k.isdigit() and k.isascii()):
            raise ConfigError(f"{where}: policy {spec!r}: expected constant:K with an integer K >= 0")
        if catalog is not None and int(k) >= len(catalog):
            raise ConfigError(f"{where}: policy {spec!r}: K must be in 0..{len(catalog) - 1} (the catalog's sets)")
        return
    if spec.endswith(".onnx"):
        from ..rl.onnx_policy import OnnxPolicy

        pol = OnnxPolicy(spec, catalog=catalog)
        if not pol.metadata.get("wmpc.catalog_hash"):
            _unhashed(spec, allow_unhashed, where)
        return
    if spec.endswith(".json"):
        from ..rl.rule import GroupRulePolicy

        GroupRulePolicy.load(spec, catalog)
        return
    raise ConfigError(f"{where}: policy {spec!r} is not a policy; valid: {', '.join(NAMED_POLICIES)}, constant:K "
                      "or a path to an .onnx or group rule .json file")


def resolve_policy(spec: str | Path | None, controller, ref, out_dir: str | Path | None = None, *,
                   allow_unhashed: bool = False) -> ResolvedPolicy:
    """Build the policy named by ``spec`` (see the module docstring) for ``controller``'s catalog.

    Args:
        allow_unhashed: run an ONNX file without a catalog hash (else refused: nothing binds it to the catalog).

    Raises:
        ConfigError: unknown spec, ``shipped`` without a shipped policy, a bad ``constant:K``, or an ONNX file
            without a catalog hash.
        PolicyError: the ONNX policy does not fit the catalog (action count or catalog hash).
    """
    from ..rl.onnx_policy import OnnxPolicy
    from ..rl.policy import ConstantPolicy

    spec = "auto" if spec is None else str(spec)
    catalog = catalog_of(controller)
    if spec == "default":
        return ResolvedPolicy(ConstantPolicy(controller.default_set), f"default set {controller.default_set} "
                              "(no policy)", "default", None, controller.hash32, default_only=True)
    if spec.startswith("constant:"):
        try:
            k = int(spec.split(":", 1)[1])
        except ValueError:
            raise ConfigError(f"policy: {spec!r}: expected constant:K with an integer K") from None
        if not 0 <= k < controller.n_sets:
            raise ConfigError(f"policy: {spec!r}: K must be in 0..{controller.n_sets - 1}")
        return ResolvedPolicy(ConstantPolicy(k), f"constant set {k}", "constant", None, controller.hash32)
    why = "no trained policy shipped"
    if spec == "auto":
        if SHIPPED_POLICY.is_file():
            from ..rl.observation import PolicyError

            try:
                return resolve_policy("shipped", controller, ref, out_dir)
            except PolicyError as exc:
                why = f"the shipped policy does not fit this controller's catalog: {exc}"
        else:
            why = f"no shipped policy at {SHIPPED_POLICY}"
        if SHIPPED_RULE.is_file():
            from ..rl.observation import PolicyError

            try:
                return resolve_policy(str(SHIPPED_RULE), controller, ref, out_dir)
            except PolicyError as exc:
                why = f"{why}; the shipped group rule does not fit either: {exc}"
        log.warning("%s: the policy ECU runs an UNTRAINED policy", why)
        spec = "untrained"
    if spec == "shipped":
        if not SHIPPED_POLICY.is_file():
            raise ConfigError(f"policy: 'shipped' but there is no {SHIPPED_POLICY}; use 'auto', 'untrained', "
                              "'default' or a path")
        path, kind, label = SHIPPED_POLICY, "shipped", "shipped policy.onnx"
    elif spec == "untrained":
        out = Path(out_dir) if out_dir is not None else Path.cwd()
        path = untrained_onnx(catalog, ref, out / "policy_untrained.onnx")
        kind, label = "untrained", f"UNTRAINED policy (random initial network, seed 0; {why})"
    elif spec.endswith(".onnx"):
        path, kind, label = Path(spec), "onnx", f"policy {Path(spec).name}"
    elif spec.endswith(".json"):
        from ..mpc.profile import warn_if_other_profile
        from ..rl.config import EnvOptions
        from ..rl.rule import GroupRulePolicy

        rule = GroupRulePolicy.load(spec, catalog)
        label = f"group rule {Path(spec).name} (curve {rule.picks['curve']}, straight {rule.picks['straight']})"
        warn_if_other_profile(rule.profile, getattr(controller, "profile", "paper"), label)
        return ResolvedPolicy(rule, label, "rule", Path(spec), controller.hash32,
                              env_options=EnvOptions(tracks=(ref.name,), random_start=False))
    else:
        raise ConfigError(f"policy: {spec!r} is not a policy; valid: auto, shipped, untrained, default, "
                          "constant:K or a path to an .onnx or group rule .json file")
    pol = OnnxPolicy(path, catalog=catalog)
    from ..mpc.profile import warn_if_other_profile

    warn_if_other_profile(pol.metadata.get("wmpc.profile"), getattr(controller, "profile", "paper"), label)
    stored = pol.metadata.get("wmpc.catalog_hash")
    if not stored:
        _unhashed(path, allow_unhashed, "policy")
    hash32 = int(stored[:8], 16) if stored else controller.hash32
    return ResolvedPolicy(pol, label, kind, path, hash32, env_options=policy_env_options(pol, ref))


def policy_env_options(policy, ref):
    """The environment options an ONNX policy was exported with (preview count, look-ahead and switching
    time from its metadata; defaults where a key is missing)."""
    from ..rl.config import EnvOptions, ObservationOptions

    meta = getattr(policy, "metadata", {}) or {}
    obs = {}
    if "wmpc.n_preview" in meta:
        obs["n_preview"] = int(meta["wmpc.n_preview"])
    if "wmpc.lookahead_s" in meta:
        obs["lookahead"] = float(meta["wmpc.lookahead_s"])
    kw = {"switching_time": float(meta["wmpc.switching_time_s"])} if "wmpc.switching_time_s" in meta else {}
    return EnvOptions(tracks=(ref.name,), random_start=False, observation=ObservationOptions(**obs), **kw)
