"""The paper's Q network (Fig. 3): an observation head and an action head, added, then Q.

    obs (B, 12) ─normalize─▶ Linear 12→16 ─ReLU─▶ Linear 16→32 ─┐
                                                                (+) ─ReLU─▶ Linear 32→1 ─▶ Q (B, A)
    actions (A, 2) ─normalize─▶ Linear 2→32 ────────────────────┘

The action head is applied to the whole action table at once and broadcast against the
observation head, (B, 1, 32) + (1, A, 32) → (B, A, 32), so one pass gives Q(s, a) for every
discrete action. Where the paper's figure leaves the activations open we put a ReLU after the
16-unit layer and after the sum (none on either head's 32-unit output): the sum is then the
pre-activation of one hidden layer over (observation features, action), the most expressive
reading of "added together and passed through the final layer".

Inputs are normalized inside the network, with constants stored as buffers (so a checkpoint
or an ONNX export carries them):

- observation: (obs − obs_mean) / obs_scale, per number; by default the mean is the target
  pose's reading tiled three times and the scale the spread of readings over the task
  envelope (`observation_normalization`), so the inputs near the target are small and those
  at the start are O(1).
- action: (v / max |v|, ω / max |ω|) over the table, so both components lie in [−1, 1].
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from mowerlib.core.task import COMMAND_SIZE, normalized_commands

__all__ = ["QNetwork", "observation_normalization", "normalized_action_table"]

OBS_HIDDEN = 16  # paper: first layer of the observation head
HEAD_SIZE = 32  # paper: output of both heads


def normalized_action_table(actions: np.ndarray) -> np.ndarray:
    """(A, 2) table of (v m/s, ω rad/s) → (v / max|v|, ω / max|ω|), shape (A, 2)."""
    return normalized_commands(actions)  # a table with all ω = 0 stays all 0


def observation_normalization(
    geometry,
    history_length: int = 3,
    n_poses: int = 4096,
    seed: int = 0,
    u_scale: float | None = None,
    v_scale: float | None = None,
    commands: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """(mean, scale), each (12,): the target reading tiled, and the per-coordinate standard
    deviation of readings over poses drawn from the task envelope (X ∈ ±0.25 m,
    Y ∈ [−0.25, 1] m, θ ∈ ±35°); `u_scale`, `v_scale` replace the scale of the u (v)
    coordinates (a smaller one magnifies the readings near the target); `commands` (the
    observation's last commands, already in [−1, 1]) get mean 0 and scale 1. Deterministic
    given `seed`."""
    rng = np.random.default_rng(seed)
    low = np.array([-0.25, -0.25, np.radians(-35.0)])
    high = np.array([0.25, 1.0, np.radians(35.0)])
    readings = geometry.marker_centers(rng.uniform(low, high, size=(n_poses, 3)))  # (P, 4)
    readings = readings[np.isfinite(readings).all(axis=1)]
    mean = np.tile(np.asarray(geometry.target_readings, dtype=float), history_length)
    per_reading = readings.std(axis=0)  # (4,): u1, v1, u2, v2
    if u_scale is not None:
        per_reading[[0, 2]] = u_scale
    if v_scale is not None:
        per_reading[[1, 3]] = v_scale
    scale = np.maximum(np.tile(per_reading, history_length), 1e-3)
    if commands:
        mean = np.concatenate([mean, np.zeros(COMMAND_SIZE * commands)])
        scale = np.concatenate([scale, np.ones(COMMAND_SIZE * commands)])
    return mean, scale


class QNetwork(nn.Module):
    """Q(s, ·) for every action of a fixed table in one pass: obs (B, 12) → Q (B, A)."""

    def __init__(
        self,
        action_table: np.ndarray,
        obs_mean: np.ndarray,
        obs_scale: np.ndarray,
    ) -> None:
        super().__init__()
        obs_size = len(obs_mean)
        self.register_buffer("obs_mean", torch.as_tensor(obs_mean, dtype=torch.float32))
        self.register_buffer("obs_scale", torch.as_tensor(obs_scale, dtype=torch.float32))
        actions = normalized_action_table(action_table)
        self.register_buffer("actions", torch.as_tensor(actions, dtype=torch.float32))  # (A, 2)
        self.obs_head = nn.Sequential(
            nn.Linear(obs_size, OBS_HIDDEN), nn.ReLU(), nn.Linear(OBS_HIDDEN, HEAD_SIZE)
        )
        self.action_head = nn.Linear(2, HEAD_SIZE)
        self.final = nn.Linear(HEAD_SIZE, 1)

    @property
    def n_actions(self) -> int:
        return int(self.actions.shape[0])

    @property
    def obs_size(self) -> int:
        return int(self.obs_mean.shape[0])

    def _obs_features(self, obs: torch.Tensor) -> torch.Tensor:
        """The observation head on normalized inputs: obs (B, 12) → (B, 32). `F.linear` on the
        weights rather than the modules' calls: the same numbers, a third of the overhead."""
        w1, b1 = self.obs_head[0].weight, self.obs_head[0].bias
        w2, b2 = self.obs_head[2].weight, self.obs_head[2].bias
        x = (obs - self.obs_mean) / self.obs_scale  # (B, 12)
        return F.linear(F.linear(x, w1, b1).relu(), w2, b2)  # (B, 32)

    def _action_features(self) -> torch.Tensor:
        """The action head on the whole table: (A, 32)."""
        return F.linear(self.actions, self.action_head.weight, self.action_head.bias)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Q of every action: obs (B, 12) → (B, A)."""
        h_obs = self._obs_features(obs).unsqueeze(1)  # (B, 1, 32)
        h_act = self._action_features().unsqueeze(0)  # (1, A, 32)
        h = torch.relu(h_obs + h_act)  # (B, A, 32)
        return self.final(h).squeeze(-1)  # (B, A)

    def q_of(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Q of one action per row: obs (B, 12), action (B,) int → (B,); the same numbers as
        `forward(obs).gather(1, action[:, None])` with an A-times smaller tensor."""
        h_act = self._action_features().index_select(0, action)  # (B, 32): the chosen row
        h = torch.relu(self._obs_features(obs) + h_act)  # (B, 32)
        return F.linear(h, self.final.weight, self.final.bias).squeeze(-1)  # (B,)

    @torch.no_grad()
    def huber_loss_backward(
        self, obs: torch.Tensor, action: torch.Tensor, target: torch.Tensor, delta: float
    ) -> torch.Tensor:
        """The Huber loss of Q(obs, action) against `target` (mean over the batch), with its
        gradient written into every parameter's `.grad`: the closed form of
        `F.huber_loss(self.q_of(obs, action), target, delta=delta).backward()`, the same
        numbers to float rounding (tests/test_agent_dqn.py), without an autograd graph (it
        cost a third of the update). obs (B, 12), action (B,) int, target (B,) → the loss
        (0-d). A `.grad` already there (e.g. a view of a flat buffer) is written in place."""
        w1, b1 = self.obs_head[0].weight, self.obs_head[0].bias  # (16, 12), (16,)
        w2, b2 = self.obs_head[2].weight, self.obs_head[2].bias  # (32, 16), (32,)
        wa, ba = self.action_head.weight, self.action_head.bias  # (32, 2), (32,)
        wf, bf = self.final.weight, self.final.bias  # (1, 32), (1,)
        # forward, keeping what the backward needs
        x = (obs - self.obs_mean) / self.obs_scale  # (B, 12)
        a1 = F.linear(x, w1, b1).relu_()  # (B, 16)
        a = self.actions.index_select(0, action)  # (B, 2): the chosen action's row
        h_act = F.linear(self.actions, wa, ba).index_select(0, action)  # (B, 32), as `q_of`
        h = (F.linear(a1, w2, b2) + h_act).relu_()  # (B, 32)
        q = F.linear(h, wf, bf).squeeze(-1)  # (B,)
        loss = F.huber_loss(q, target, delta=delta)
        # backward, layer by layer from dL/dQ = clamp(Q − target, −δ, δ) / B
        g_q = ((q - target).clamp_(-delta, delta) / len(q)).unsqueeze(1)  # (B, 1)
        torch.mm(g_q.t(), h, out=_grad(wf))  # (1, 32)
        torch.sum(g_q, 0, out=_grad(bf))  # (1,)
        # through a ReLU: the gradient where its output is > 0 (autograd's own kernel for it)
        g_h = relu_backward(g_q.mm(wf), h)  # (B, 32): the ReLU after the sum
        torch.mm(g_h.t(), a, out=_grad(wa))  # (32, 2)
        torch.sum(g_h, 0, out=_grad(ba))  # (32,)
        torch.mm(g_h.t(), a1, out=_grad(w2))  # (32, 16)
        _grad(b2).copy_(ba.grad)  # (32,): the sum's two biases get the same gradient
        g_a1 = relu_backward(g_h.mm(w2), a1)  # (B, 16): the ReLU after the 16-unit layer
        torch.mm(g_a1.t(), x, out=_grad(w1))  # (16, 12)
        torch.sum(g_a1, 0, out=_grad(b1))  # (16,)
        return loss

    @torch.no_grad()
    def q_values_into(self, obs: torch.Tensor, workspace: dict) -> torch.Tensor:
        """`forward` without gradients, writing the (B, A, 32) hidden tensor into a reused
        buffer: allocating a fresh multi-megabyte tensor every call costs more than the
        arithmetic on CPU (page faults). `workspace` is any dict the caller keeps."""
        b, a = obs.shape[0], self.n_actions
        key = (b, a)
        if workspace.get("key") != key:
            workspace.clear()
            workspace["key"] = key
            workspace["h"] = torch.empty(b, a, HEAD_SIZE)  # (B, A, 32)
            workspace["q"] = torch.empty(b, a, 1)  # (B, A, 1)
        h, q = workspace["h"], workspace["q"]
        h_obs = self._obs_features(obs).unsqueeze(1)  # (B, 1, 32)
        h_act = self._action_features().unsqueeze(0)  # (1, A, 32)
        torch.add(h_obs, h_act, out=h)
        h.relu_()
        torch.matmul(h, self.final.weight.t(), out=q)  # (B, A, 1)
        return q.squeeze(-1) + self.final.bias  # (B, A)


def relu_backward(grad: torch.Tensor, relu_output: torch.Tensor) -> torch.Tensor:
    """`grad` · [relu_output > 0], a new tensor: ReLU's gradient, by the kernel autograd runs
    for it (a third of the time of a comparison and a multiply here)."""
    return torch.ops.aten.threshold_backward(grad, relu_output, 0)


def _grad(param: torch.Tensor) -> torch.Tensor:
    """The parameter's `.grad`, made (zeros) when it has none yet."""
    if param.grad is None:
        param.grad = torch.zeros_like(param)
    return param.grad
