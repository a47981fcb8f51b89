"""Agent checkpoints and the `Policy` that runs one.

A checkpoint is one `torch.save` file (read back with `weights_only=True`, so loading runs no
pickled code) holding:

- `state_dict`: the online Q network's weights and its normalization buffers;
- `action_table`: the (v m/s, ω rad/s) pairs the network's outputs index, and `obs_size`;
- `docking_config`, `geometry_config`: the task the agent was trained on (plain dicts);
- `training_config`: the curriculum and learner settings; `training_summary`: its figures.

It is written atomically (a temporary file, then `os.replace`), so an interrupted save never
leaves a half-written agent. Loading checks the format and, given the env's action table and
observation size, that they match: a mismatched agent would otherwise pick wrong actions.
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mowerlib.agent.network import QNetwork
from mowerlib.core import observation_commands_of
from mowerlib.core.reward import CurriculumPhase, RewardConfig
from mowerlib.geometry import GeometryConfig
from mowerlib.results import read_torch_file, torch_bytes, write_atomic
from mowerlib.sim import DockingConfig

__all__ = ["Policy", "CheckpointError", "docking_config_from_dict", "FORMAT", "FORMAT_VERSION"]

FORMAT = "mowerlib-agent"
FORMAT_VERSION = 1
_REQUIRED = ("format", "format_version", "state_dict", "action_table", "obs_size")


class CheckpointError(ValueError):
    """A checkpoint that cannot be read, or does not fit the env it is used with."""


def _plain(value: Any) -> Any:
    """Dataclasses → dicts, tuples → lists, numpy → Python: what `weights_only` loads."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _docking_plain(docking: DockingConfig) -> dict:
    """`_plain` of a docking config, without the reward's training options left at None (a
    checkpoint without them stays byte for byte as before they existed)."""
    plain = _plain(docking)
    if plain["reward"].get("dock_v_tolerance") is None:
        del plain["reward"]["dock_v_tolerance"]
    return plain


def _tuples(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    return value


def docking_config_from_dict(data: dict) -> DockingConfig:
    """Rebuild a `DockingConfig` from its checkpoint dict (lists become tuples again)."""
    data = dict(data)
    geometry = GeometryConfig(**data.pop("geometry"))
    reward = dict(data.pop("reward"))
    phases = tuple(CurriculumPhase(**p) for p in reward.pop("phases"))
    reward_config = RewardConfig(phases=phases, **{k: _tuples(v) for k, v in reward.items()})
    rest = {k: _tuples(v) for k, v in data.items()}
    return DockingConfig(geometry=geometry, reward=reward_config, **rest)


def _format_table(table: np.ndarray) -> str:
    rows = ", ".join(f"({v:g}, {w:g})" for v, w in np.asarray(table).tolist())
    return f"{len(table)} actions [{rows}]"


class Policy:
    """A trained Q network as a policy: observation(s) → greedy action index, or (v, ω).

    `act` takes one 12-number observation (returns an int) or a batch (N, 12) (returns (N,)
    int64); everything runs under `torch.no_grad`. An agent trained with
    `observation_commands` = k takes 12 + 2k numbers (`observation_commands` says k; the
    control loop builds them).
    """

    def __init__(
        self,
        network: QNetwork,
        docking_config: DockingConfig,
        training_config: dict | None = None,
        training_summary: dict | None = None,
    ) -> None:
        self.network = network.eval()
        self.docking_config = docking_config
        self.training_config = training_config or {}
        self.training_summary = training_summary or {}
        self.action_table = np.asarray(docking_config.actions, dtype=float)  # (A, 2)
        self.check_compatible(self.action_table, network.obs_size, source="the network")
        try:
            self.observation_commands = observation_commands_of(network.obs_size)
        except ValueError as exc:
            raise CheckpointError(f"the network's input does not fit: {exc}") from exc
        trained = self.training_config.get("observation_commands", 0)
        if trained != self.observation_commands:
            raise CheckpointError(
                f"inconsistent agent: trained with observation_commands={trained!r} but its "
                f"network takes {network.obs_size} numbers "
                f"({self.observation_commands} commands beside the readings)"
            )

    @property
    def obs_size(self) -> int:
        return self.network.obs_size

    @property
    def n_actions(self) -> int:
        return self.network.n_actions

    # ------------------------------------------------------------------ acting
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q of every action: (12,) → (A,), (N, 12) → (N, A)."""
        x = np.asarray(obs, dtype=np.float32)
        single = x.ndim == 1
        if x.shape[-1] != self.obs_size or x.ndim not in (1, 2):
            raise ValueError(
                f"an observation must have {self.obs_size} numbers (the last three readings "
                f"u1, v1, u2, v2, then {self.observation_commands} commands), or be a batch of "
                f"shape (N, {self.obs_size}); got shape {x.shape}"
            )
        if not np.isfinite(x).all():
            raise ValueError("observation contains NaN or inf; hold the last reading instead")
        with torch.no_grad():
            q = self.network(torch.from_numpy(np.atleast_2d(x))).numpy()  # (N, A)
        return q[0] if single else q

    def act(self, obs: np.ndarray) -> int | np.ndarray:
        """Greedy action index: one observation → int, a batch (N, 12) → (N,) int64."""
        q = self.q_values(obs)
        actions = q.argmax(axis=-1)
        return int(actions) if np.ndim(actions) == 0 else actions.astype(np.int64)

    __call__ = act

    def command(self, obs: np.ndarray) -> tuple[float, float] | np.ndarray:
        """The greedy (v m/s, ω rad/s): one observation → a pair, a batch → (N, 2)."""
        a = self.act(obs)
        if isinstance(a, int):
            v, w = self.action_table[a]
            return float(v), float(w)
        return self.action_table[a]

    # ------------------------------------------------------------------ checks
    def check_compatible(
        self, action_table: np.ndarray, obs_size: int, source: str = "the env"
    ) -> None:
        """Raise `CheckpointError` unless `action_table` and `obs_size` match the policy's."""
        table = np.asarray(action_table, dtype=float)
        mine = np.asarray(self.docking_config.actions, dtype=float)
        if table.shape != mine.shape or not np.allclose(table, mine, rtol=0, atol=1e-9):
            raise CheckpointError(
                f"action table mismatch: the agent was trained with {_format_table(mine)} "
                f"but {source} has {_format_table(table)}"
            )
        if int(obs_size) != self.network.obs_size:
            raise CheckpointError(
                f"observation size mismatch: the agent takes {self.network.obs_size} numbers "
                f"but {source} gives {int(obs_size)}"
            )

    def check_env(self, env) -> None:
        """`check_compatible` against a (vector) env's config and observation space."""
        obs_size = (
            int(env.single_observation_space.shape[0])
            if hasattr(env, "single_observation_space")
            else int(env.observation_space.shape[0])
        )
        self.check_compatible(env.unwrapped.config.action_array, obs_size)

    # ------------------------------------------------------------------ files
    def save(self, path: str | os.PathLike) -> Path:
        """Write the checkpoint atomically (tmp file + os.replace); the same network and
        run give the same bytes (`torch_bytes`)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "state_dict": {k: v.detach().clone() for k, v in self.network.state_dict().items()},
            "action_table": self.action_table.tolist(),
            "obs_size": self.obs_size,
            "docking_config": _docking_plain(self.docking_config),
            "geometry_config": _plain(self.docking_config.geometry),
            "training_config": _plain(self.training_config),
            "training_summary": _plain(self.training_summary),
        }
        return write_atomic(path, lambda tmp: Path(tmp).write_bytes(torch_bytes(payload)))

    @classmethod
    def load(
        cls,
        path: str | os.PathLike,
        docking_config: DockingConfig | None = None,
        obs_size: int | None = None,
    ) -> Policy:
        """Read a checkpoint; given the env's `docking_config` (its action table) and/or
        `obs_size`, check that they match. Errors are `CheckpointError` (a ValueError)."""
        path = Path(path)
        data = read_torch_file(path, "mowerlib agent checkpoint", CheckpointError)
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            found = data.get("format") if isinstance(data, dict) else type(data).__name__
            raise CheckpointError(
                f"{path} is not a mowerlib agent checkpoint (format {found!r}, expected {FORMAT!r})"
            )
        missing = [k for k in _REQUIRED if k not in data]
        if missing:
            raise CheckpointError(f"{path} lacks the checkpoint fields {missing}")
        if data["format_version"] > FORMAT_VERSION:
            raise CheckpointError(
                f"{path} has format version {data['format_version']}; this mowerlib reads up "
                f"to {FORMAT_VERSION}"
            )
        try:
            docking = docking_config_from_dict(data["docking_config"])
        except (KeyError, TypeError, ValueError) as exc:
            raise CheckpointError(f"{path} has an unreadable docking_config: {exc}") from exc
        table = np.asarray(data["action_table"], dtype=float)
        if table.shape != docking.action_array.shape or not np.allclose(
            table, docking.action_array
        ):
            raise CheckpointError(
                f"{path} is inconsistent: action_table {_format_table(table)} differs from its "
                f"docking_config's {_format_table(docking.action_array)}"
            )
        state = data["state_dict"]
        network = QNetwork(table, np.zeros(int(data["obs_size"])), np.ones(int(data["obs_size"])))
        try:
            network.load_state_dict(state)
        except (RuntimeError, KeyError) as exc:
            raise CheckpointError(
                f"{path}: the weights do not fit a Q network for {len(table)} actions and "
                f"{data['obs_size']} observation numbers ({str(exc).splitlines()[0]})"
            ) from exc
        policy = cls(
            network,
            docking,
            training_config=data.get("training_config"),
            training_summary=data.get("training_summary"),
        )
        if docking_config is not None:
            policy.check_compatible(
                docking_config.action_array,
                obs_size if obs_size is not None else policy.obs_size,
                source="the env",
            )
        elif obs_size is not None:
            policy.check_compatible(policy.action_table, obs_size, source="the env")
        return policy

    def export_onnx(self, path: str | os.PathLike) -> Path:
        """Export the network as ONNX: input `obs` (batch, 12) float32 → `q_values`
        (batch, A); the greedy action is the argmax over the last axis. Needs the `onnx`
        package (`pip install onnx onnxruntime`)."""
        try:
            import onnx  # noqa: F401  (torch's exporter imports it; fail early with a hint)
        except ImportError as exc:
            raise ImportError(
                "ONNX export needs the onnx package: pip install onnx onnxruntime"
            ) from exc
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        dummy = torch.zeros(1, self.obs_size)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        try:
            # The TorchScript exporter: the torch.export one needs `onnxscript`, which the
            # environment does not carry; for this static feed-forward net both give the
            # same graph.
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)
                torch.onnx.export(
                    self.network,
                    (dummy,),
                    str(tmp),
                    input_names=["obs"],
                    output_names=["q_values"],
                    dynamic_axes={"obs": {0: "batch"}, "q_values": {0: "batch"}},
                    dynamo=False,
                )
            os.replace(tmp, path)
        finally:
            if tmp.exists():
                tmp.unlink()
        return path
