"""A learned keypoint dynamics model: a fully connected interaction network over the keypoints (``gdoom``).

After Ma, Hsu, Lee, "Learning Latent Graph Dynamics for Visual Manipulation of Deformable Objects" (ICRA
2022), with dom's keypoints as the graph's nodes. One control step of ``dt`` s:

    node i:   o_i = [p_i, dp_i^last, one_hot(i)]                  (position, last displacement, identity)
    action:   a   = [q, q_dot dt]                                 (joints and their motion this step)
    edge i<-j: m_ij = phi_R(o_i, o_j, p_i - p_j)                   (every ordered pair i != j)
    node i:   dp_i = phi_O(o_i, sum_j m_ij, a)                    (the keypoint's next displacement)

The action enters at the nodes (the interaction network's external effect), so the edges, ``n (n - 1)`` of
them, carry only the object's state.

``phi_R`` and ``phi_O`` are MLPs; every input and the output are scaled by statistics of the training
data (buffers of the module, saved with it). Positions ``p`` in metres, ``q`` in rad, ``q_dot`` in rad/s.
:meth:`KeypointGraphDynamics.rollout` chains the step over a horizon in a batch, as the planner needs.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from torch import nn

from control_plugins.common.controller import NUM_JOINTS
from dom_tasks.common.atomic_files import write_atomically
from dom_tasks.common.checks import is_positive, require, require_integer
from dom_tasks.common.torch_files import load_tensors

CHECKPOINT_FORMAT = "dom.graph_dynamics.v1"


@dataclass(frozen=True)
class GraphDynamicsConfig:
    """Architecture and the control period the model steps by.

    Attributes:
        num_keypoints: ``n`` (>= 2: a graph needs edges).
        dt: control period of the training data, s.
        hidden: width of the MLPs and of the edge messages.
        layers: hidden layers per MLP.
    """

    num_keypoints: int
    dt: float
    hidden: int = 64
    layers: int = 2

    def __post_init__(self) -> None:
        for name, minimum in (("num_keypoints", 2), ("hidden", 1), ("layers", 1)):
            value = getattr(self, name)
            require_integer(name, value, minimum)
        require("dt", self.dt, is_positive(self.dt), "a positive finite number of seconds")


def mlp(inputs: int, hidden: int, layers: int, outputs: int) -> nn.Sequential:
    """``layers`` hidden ``Linear + SiLU`` blocks of width ``hidden``, then a linear output."""
    blocks, width = [], inputs
    for _ in range(layers):
        blocks += [nn.Linear(width, hidden), nn.SiLU()]
        width = hidden
    return nn.Sequential(*blocks, nn.Linear(width, outputs))


class KeypointGraphDynamics(nn.Module):
    """The interaction network of the module docstring.

    The normalisation buffers (``position_mean (3,)`` m, ``position_scale``, ``displacement_scale`` m,
    ``q_mean (12,)``, ``q_scale (12,)`` rad, ``motion_scale (12,)`` rad) start as identity; training sets
    them from its data (:func:`control_plugins.gdoom.training.train_graph_dynamics`).
    """

    def __init__(self, config: GraphDynamicsConfig):
        super().__init__()
        self.config = config
        n, h = config.num_keypoints, config.hidden
        node, action = 3 + 3 + n, 2 * NUM_JOINTS
        self.relation = mlp(2 * node + 3, h, config.layers, h)
        self.update = mlp(node + h + action, h, config.layers, 3)
        for name, shape in (("position_mean", (3,)), ("q_mean", (NUM_JOINTS,))):
            self.register_buffer(name, torch.zeros(shape))
        for name, shape in (("position_scale", ()), ("displacement_scale", ()), ("q_scale", (NUM_JOINTS,)),
                            ("motion_scale", (NUM_JOINTS,))):
            self.register_buffer(name, torch.ones(shape))
        senders, receivers = zip(*[(j, i) for i in range(n) for j in range(n) if i != j], strict=True)
        self.register_buffer("senders", torch.tensor(senders), persistent=False)
        self.register_buffer("receivers", torch.tensor(receivers), persistent=False)
        self.register_buffer("identity", torch.eye(n), persistent=False)

    def forward(self, p: torch.Tensor, last_dp: torch.Tensor, q: torch.Tensor, q_dot: torch.Tensor) -> torch.Tensor:
        """Next displacement ``(B, n, 3)`` m from positions ``p (B, n, 3)`` m, last displacements
        ``last_dp (B, n, 3)`` m, joints ``q (B, 12)`` rad and the commanded ``q_dot (B, 12)`` rad/s."""
        batch, n = p.shape[:2]
        position = (p - self.position_mean) / self.position_scale
        nodes = torch.cat([position, last_dp / self.displacement_scale, self.identity.expand(batch, n, n)], dim=-1)
        action = torch.cat([(q - self.q_mean) / self.q_scale, q_dot * self.config.dt / self.motion_scale], dim=-1)
        relation_in = torch.cat([nodes[:, self.receivers], nodes[:, self.senders],
                                 position[:, self.receivers] - position[:, self.senders]], dim=-1)
        messages = self.relation(relation_in)
        summed = torch.zeros(batch, n, messages.shape[-1], dtype=messages.dtype, device=messages.device)
        summed.index_add_(1, self.receivers, messages)
        update_in = torch.cat([nodes, summed, action[:, None].expand(batch, n, action.shape[-1])], dim=-1)
        return self.update(update_in) * self.displacement_scale

    def rollout(self, p: torch.Tensor, last_dp: torch.Tensor, q: torch.Tensor, q_dots: torch.Tensor) -> torch.Tensor:
        """Predicted positions ``(B, H, n, 3)`` m after each of ``H`` commands ``q_dots (B, H, 12)`` rad/s, from
        the state ``p (B, n, 3)``, ``last_dp (B, n, 3)``, ``q (B, 12)``; joints integrate as ``q += dt q_dot``."""
        positions = []
        for step in range(q_dots.shape[1]):
            dp = self(p, last_dp, q, q_dots[:, step])
            p, last_dp, q = p + dp, dp, q + self.config.dt * q_dots[:, step]
            positions.append(p)
        return torch.stack(positions, dim=1)

    def save(self, path: str | Path) -> None:
        """Write the config and the weights (normalisation included) to ``path``."""
        checkpoint = {"format": CHECKPOINT_FORMAT, "config": asdict(self.config), "state_dict": self.state_dict()}
        write_atomically(path, lambda file: torch.save(checkpoint, file))

    @classmethod
    def load(cls, path: str | Path) -> KeypointGraphDynamics:
        """Read a file written by :meth:`save` (``weights_only=True``: tensors and plain containers only); a missing
        file raises ``FileNotFoundError``, an empty, truncated or foreign file or one whose weights do not fit its
        config ``ValueError``, each with the path in the message."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no graph-dynamics checkpoint at {path} (train one with tools/train_gdoom.py)")

        def refuse(found: str) -> ValueError:
            return ValueError(f"{path} is not a {CHECKPOINT_FORMAT} checkpoint: {found} (expected a file written by "
                              "KeypointGraphDynamics.save, e.g. by tools/train_gdoom.py)")

        checkpoint = load_tensors(path, refuse)
        if not isinstance(checkpoint, dict) or checkpoint.get("format") != CHECKPOINT_FORMAT:
            raise refuse(f"format {checkpoint.get('format')!r}" if isinstance(checkpoint, dict) else
                         f"a {type(checkpoint).__name__}")
        try:
            model = cls(GraphDynamicsConfig(**checkpoint["config"]))
            model.load_state_dict(checkpoint["state_dict"])
        except (KeyError, TypeError, ValueError, RuntimeError) as err:
            raise refuse(f"its config or weights do not build the model ({type(err).__name__}: {err})") from None
        return model.eval()
