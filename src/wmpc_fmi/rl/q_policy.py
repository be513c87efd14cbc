"""The runtime form of a fitted Q policy (:mod:`wmpc_fmi.rl.fqi` learns it): a torch MLP ``Q(s, .)``, greedy
in Q, with the same ``reset``/``step``/``close`` as the other policies. Loading it needs torch but nothing of
the training or evaluation code."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..mpc.catalog import Catalog
from .observation import PolicyError, check_action_count, check_observation


def q_net(obs_dim: int, n_actions: int, arch: tuple):
    """The Q network: an MLP ``(obs_dim,) -> (n_actions,)`` with ReLU hidden layers of widths ``arch``."""
    import torch

    layers, d = [], obs_dim
    for h in arch:
        layers += [torch.nn.Linear(d, h), torch.nn.ReLU()]
        d = h
    layers.append(torch.nn.Linear(d, n_actions))
    return torch.nn.Sequential(*layers)


HEADS = ("q", "advantage")


def q_module(obs_dim: int, n_actions: int, arch: tuple, *, members: int = 1, head: str = "q"):
    """The Q function of a fitted-Q policy: with ``members`` 1 and ``head`` ``"q"`` the plain :func:`q_net`;
    else a :class:`torch.nn.Module` whose ``forward`` is the mean over ``members`` networks of
    ``Q(s, a)``. Head ``"advantage"``: each member is two MLPs, ``V(s)`` (one output) and ``A(s, a)``,
    ``Q = V + scale * (A - mean_a A)``, the advantage regressed on its own scale ``scale`` (a buffer, saved
    with the weights)."""
    import torch

    if head not in HEADS:
        raise PolicyError(f"Q head {head!r} unknown; valid: {', '.join(HEADS)}")
    if members == 1 and head == "q":
        return q_net(obs_dim, n_actions, arch)

    class Member(torch.nn.Module):
        def __init__(self):
            super().__init__()
            if head == "q":
                self.q = q_net(obs_dim, n_actions, arch)
            else:
                self.v = q_net(obs_dim, 1, arch)
                self.a = q_net(obs_dim, n_actions, arch)
                self.register_buffer("scale", torch.ones(()))

        def value(self, x):
            return self.v(x)

        def advantage(self, x):
            a = self.a(x)
            return a - a.mean(dim=-1, keepdim=True)

        def forward(self, x):
            if head == "q":
                return self.q(x)
            return self.value(x) + self.scale * self.advantage(x)

    class Ensemble(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.members = torch.nn.ModuleList(Member() for _ in range(int(members)))

        def forward(self, x):
            return torch.stack([m(x) for m in self.members]).mean(dim=0)

    return Ensemble()


class QPolicy:
    """Greedy policy of a fitted Q network (takes the normalised observation, like :class:`SB3Policy`).

    Raises:
        PolicyError: the action count differs from ``catalog``.
    """

    raw_input = False

    def __init__(self, net, obs_dim: int, n_actions: int, catalog: Catalog | None = None):
        self.net, self.obs_dim, self.n_actions = net, int(obs_dim), int(n_actions)
        check_action_count(self.n_actions, catalog, where="QPolicy")

    def save(self, path: Path, meta: dict) -> None:
        import torch

        torch.save({"state_dict": self.net.state_dict(), "obs_dim": self.obs_dim, "n_actions": self.n_actions,
                    "net_arch": list(meta["net_arch"]), "members": int(meta.get("members", 1)),
                    "head": str(meta.get("head", "q")), "meta": meta}, path)

    @classmethod
    def load(cls, path: str | Path, catalog: Catalog | None = None) -> QPolicy:
        import torch

        path = Path(path)
        if not path.is_file():
            raise PolicyError(f"{path}: no such policy file")
        try:
            d = torch.load(path, map_location="cpu", weights_only=True)
            net = q_module(int(d["obs_dim"]), int(d["n_actions"]), tuple(d["net_arch"]),
                           members=int(d.get("members", 1)), head=str(d.get("head", "q")))
            net.load_state_dict(d["state_dict"])
        except Exception as exc:  # noqa: BLE001 - torch.load raises pickle, zip, EOF and bare errors for a bad file
            raise PolicyError(f"{path}: not a Q policy of wmpc_fmi.rl.fqi (wmpc rl fqi) "
                              f"({type(exc).__name__}: {str(exc)[:200]})") from exc
        return cls(net.eval(), d["obs_dim"], d["n_actions"], catalog)

    def reset(self) -> None:
        """Nothing to reset (the policy has no memory)."""

    def scores(self, obs) -> np.ndarray:
        """Q-values ``(batch, n_actions)`` for normalised observations ``(batch, obs_dim)``."""
        import torch

        a = check_observation(obs, self.obs_dim, where="QPolicy.scores")
        with torch.no_grad():
            return self.net(torch.as_tensor(np.atleast_2d(a), dtype=torch.float32)).numpy()

    def actions(self, obs) -> np.ndarray:
        return np.argmax(self.scores(obs), axis=1).astype(np.int64)

    def step(self, obs) -> int:
        a = check_observation(obs, self.obs_dim, where="QPolicy.step")
        if a.ndim != 1:
            raise PolicyError(f"QPolicy.step takes one observation ({self.obs_dim},), got {a.shape}; use actions()")
        return int(self.actions(a[None])[0])

    def score_module(self):
        """The torch module ``normalised observation -> scores`` (what the ONNX export wraps)."""
        return self.net

    def close(self) -> None:
        pass
