"""Training the marker detector: target assignment, loss, crops, checkpoints.

Training runs on crops of the full images (the network is fully convolutional, so the weights
are the same at any input size): a crop holding the markers costs a quarter of a full frame,
and random crops elsewhere add background-only samples. Crop offsets are arbitrary, so the
network also sees every sub-cell phase of the markers.
"""

from __future__ import annotations

import csv
import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from mowerlib.detect.augment import crop_batch, draw_weights, jitter_light
from mowerlib.detect.labels import LabelledSplit, load_split
from mowerlib.detect.model import DetectorConfig, MarkerNet, decode_grid
from mowerlib.detect.train_config import DetectorTrainConfig
from mowerlib.progress import progress as progress_bar
from mowerlib.progress import write
from mowerlib.results import read_torch_file, repo_relative, torch_bytes, write_atomic

__all__ = [
    "DetectorTrainConfig",
    "detector_loss",
    "train_detector",
    "save_detector",
    "load_detector",
    "CheckpointError",
]

CHECKPOINT_FORMAT = "mowerlib-detector"
CHECKPOINT_VERSION = 1


class CheckpointError(ValueError):
    """A detector checkpoint that cannot be used: corrupt, foreign or mismatched."""


def assign_targets(
    boxes: np.ndarray, present: np.ndarray, grid_hw: tuple[int, int], config: DetectorConfig
) -> dict[str, torch.Tensor]:
    """Positive cells per image and class: the center's cell and its two nearest neighbours.

    boxes (B, C, 4) px, present (B, C) → index tensors and regression targets for the loss.
    """
    gh, gw = grid_hw
    s = config.stride
    bi, ci = np.nonzero(present)  # (P,) image and class of each present marker
    cx = (boxes[bi, ci, 0] + boxes[bi, ci, 2]) / 2
    cy = (boxes[bi, ci, 1] + boxes[bi, ci, 3]) / 2
    w = np.maximum(boxes[bi, ci, 2] - boxes[bi, ci, 0], 0.25)
    h = np.maximum(boxes[bi, ci, 3] - boxes[bi, ci, 1], 0.25)
    gx = np.clip(np.floor(cx / s), 0, gw - 1).astype(int)
    gy = np.clip(np.floor(cy / s), 0, gh - 1).astype(int)
    fx, fy = cx / s - gx, cy / s - gy
    nx = np.clip(gx + np.where(fx < 0.5, -1, 1), 0, gw - 1)
    ny = np.clip(gy + np.where(fy < 0.5, -1, 1), 0, gh - 1)
    cells_x = np.concatenate([gx, nx, gx])
    cells_y = np.concatenate([gy, gy, ny])
    rep = lambda a: np.concatenate([a, a, a])  # noqa: E731
    prior = np.asarray(config.prior_wh_px)[rep(ci)]
    return {
        "b": torch.from_numpy(rep(bi)),
        "c": torch.from_numpy(rep(ci)),
        "gy": torch.from_numpy(cells_y),
        "gx": torch.from_numpy(cells_x),
        "cx": torch.from_numpy(rep(cx)).float(),
        "cy": torch.from_numpy(rep(cy)).float(),
        "log_w": torch.from_numpy(np.log(rep(w) / prior[:, 0])).float(),
        "log_h": torch.from_numpy(np.log(rep(h) / prior[:, 1])).float(),
    }


def detector_loss(
    raw: torch.Tensor,
    boxes: np.ndarray,
    present: np.ndarray,
    config: DetectorConfig,
    train: DetectorTrainConfig,
) -> tuple[torch.Tensor, dict[str, float]]:
    """Objectness BCE (positives and negatives averaged separately) + center and size errors."""
    grid_hw = raw.shape[-2:]
    t = assign_targets(boxes, present, grid_hw, config)
    obj_logits = raw[:, :, 0]  # (B, C, Gh, Gw)
    obj_target = torch.zeros_like(obj_logits)
    obj_target[t["b"], t["c"], t["gy"], t["gx"]] = 1.0
    bce = F.binary_cross_entropy_with_logits(obj_logits, obj_target, reduction="none")
    pos = obj_target > 0
    loss_pos = bce[pos].mean() if pos.any() else bce.sum() * 0
    loss_neg = bce[~pos].mean()
    # hard negatives: per image and class, the most confident cell away from the true center
    # (a marker hidden by a leaf, out of view, or a red flower) — averaged over all cells it
    # would weigh 1/900 of an image and the network would keep guessing from context
    near = F.max_pool2d(obj_target, kernel_size=3, stride=1, padding=1) > 0  # (B, C, Gh, Gw)
    hard = torch.where(near, torch.zeros_like(bce), bce).flatten(2).max(dim=-1).values  # (B, C)
    loss_neg = loss_neg + train.hard_negative_weight * hard.mean()
    if len(t["b"]):
        grid = decode_grid(raw, config)
        index = (t["b"], t["c"], t["gy"], t["gx"])
        center = F.smooth_l1_loss(grid["cx"][index], t["cx"], beta=0.5) + F.smooth_l1_loss(
            grid["cy"][index], t["cy"], beta=0.5
        )
        size = F.l1_loss(raw[:, :, 3][index], t["log_w"]) + F.l1_loss(
            raw[:, :, 4][index], t["log_h"]
        )
    else:
        center = size = raw.sum() * 0
    loss = loss_pos + loss_neg + train.center_weight * center + train.size_weight * size
    parts = {
        "obj_pos": loss_pos.item(),
        "obj_neg": loss_neg.item(),
        "center_px": center.item(),
        "size": size.item(),
    }
    return loss, parts


def save_detector(path: str | Path, model: MarkerNet, extra: dict[str, Any] | None = None) -> Path:
    """Write a checkpoint (weights + config + `extra`) atomically: temp file, then rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "config": dataclasses.asdict(model.config),
        "state_dict": model.state_dict(),
        **(extra or {}),
    }
    # bytes from memory: the same training gives the same file (`torch_bytes`)
    return write_atomic(path, lambda tmp: Path(tmp).write_bytes(torch_bytes(payload)))


def _config_from_dict(data: dict) -> DetectorConfig:
    known = {f.name for f in dataclasses.fields(DetectorConfig)}
    unknown = set(data) - known
    if unknown:
        raise CheckpointError(f"checkpoint config has unknown fields {sorted(unknown)}")
    fixed = dict(data)
    for key in ("widths",):
        if key in fixed:
            fixed[key] = tuple(fixed[key])
    if "prior_wh_px" in fixed:
        fixed["prior_wh_px"] = tuple(tuple(p) for p in fixed["prior_wh_px"])
    return DetectorConfig(**fixed)


def load_detector(
    path: str | Path, expect_size: tuple[int, int] | None = None
) -> tuple[MarkerNet, dict[str, Any]]:
    """Load a checkpoint → (model in eval mode, the whole payload). Clear errors for a missing,
    corrupt, foreign or mismatched file; `expect_size` (W, H) checks the input size."""
    path = Path(path)
    payload = read_torch_file(path, "detector checkpoint", CheckpointError)
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(
            f"{path} is not a mowerlib detector checkpoint (format "
            f"{payload.get('format') if isinstance(payload, dict) else type(payload).__name__!r})"
        )
    if payload.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint version {payload.get('version')}, this mowerlib reads "
            f"{CHECKPOINT_VERSION}"
        )
    config = _config_from_dict(payload["config"])
    if expect_size is not None and (config.image_width, config.image_height) != tuple(expect_size):
        raise CheckpointError(
            f"{path}: detector takes {config.image_width}×{config.image_height} images, "
            f"expected {expect_size[0]}×{expect_size[1]}"
        )
    model = MarkerNet(config)
    try:
        model.load_state_dict(payload["state_dict"])
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: weights do not match its config ({exc})") from None
    model.eval()
    return model, payload


def _evaluate_loss(model, split: LabelledSplit, config, train, batch: int = 64) -> float:
    model.eval()
    total, n = 0.0, 0
    with torch.no_grad():
        for i in range(0, len(split), batch):
            raw = model(torch.from_numpy(split.images[i : i + batch]))
            loss, _ = detector_loss(raw, split.boxes[i : i + batch], split.present[i : i + batch],
                                    config, train)  # fmt: skip
            total += float(loss) * len(raw)
            n += len(raw)
    return total / max(n, 1)


def _contiguous(model: MarkerNet) -> MarkerNet:
    """The model with its weights in the default memory format (what a checkpoint holds)."""
    if next(model.parameters()).is_contiguous():
        return model
    import copy

    return copy.deepcopy(model).to(memory_format=torch.contiguous_format)


def train_detector(
    data: str | Path,
    out: str | Path,
    config: DetectorConfig | None = None,
    train: DetectorTrainConfig | None = None,
    progress: bool = True,
    log_csv: str | Path | None = None,
    data_record: Any = None,
) -> dict[str, Any]:
    """Train on `data`/train, keep the checkpoint with the lowest validation loss at `out`.

    The checkpoint records `data` (relative to the repository), or `data_record` instead
    when given (e.g. the recipe of a dataset made in a temporary folder and deleted).

    Returns the history (per-epoch train and val loss), the wall-clock time and whether the
    time budget stopped training early. The checkpoint is rewritten atomically after every
    improving epoch, so a crash loses at most the epoch in progress.
    """
    config = config or DetectorConfig()
    train = train or DetectorTrainConfig()
    torch.manual_seed(train.seed)
    rng = np.random.default_rng(train.seed)
    previous_threads = torch.get_num_threads()
    torch.set_num_threads(train.threads)
    size = (config.image_width, config.image_height)
    train_split = load_split(data, "train", size)
    val_split = load_split(data, "val", size)
    if len(train_split) == 0:
        raise ValueError(f"{data}: the train split has no images")
    model = MarkerNet(config)
    if train.channels_last:
        model = model.to(memory_format=torch.channels_last)
    draw = draw_weights(train_split.images, train)
    opt = torch.optim.AdamW(model.parameters(), lr=train.lr, weight_decay=train.weight_decay)
    steps_per_epoch = max(1, len(train_split) // train.batch_size)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, max_lr=train.lr, total_steps=train.epochs * steps_per_epoch, pct_start=0.15
    )
    history: list[dict[str, float]] = []
    best = float("inf")
    t0 = time.perf_counter()
    stopped_early = False
    bar = progress_bar(total=train.epochs * steps_per_epoch, desc="detector", disable=not progress)
    try:
        for epoch in range(train.epochs):
            model.train()
            n = len(train_split)
            order = rng.permutation(n) if draw is None else rng.choice(n, size=n, p=draw)
            running = []
            for step in range(steps_per_epoch):
                idx = np.sort(order[step * train.batch_size : (step + 1) * train.batch_size])
                crops, boxes, present = crop_batch(
                    train_split.images[idx], train_split.boxes[idx], train_split.present[idx],
                    rng, train,
                )  # fmt: skip
                raw = model(torch.from_numpy(jitter_light(crops, rng, train)))
                loss, parts = detector_loss(raw, boxes, present, config, train)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
                opt.step()
                sched.step()
                running.append(loss.item())
                bar.update(1)
                bar.set_postfix(
                    loss=f"{np.mean(running[-20:]):.3f}", center=f"{parts['center_px']:.2f}"
                )
            elapsed = time.perf_counter() - t0
            out_of_time = train.max_minutes is not None and elapsed > 60 * train.max_minutes
            last = train.validate_last_epochs
            validate = (last is None or epoch >= train.epochs - last or out_of_time) and len(
                val_split
            )
            val_loss = _evaluate_loss(model, val_split, config, train) if validate else np.nan
            elapsed = time.perf_counter() - t0
            history.append({"epoch": epoch + 1, "train_loss": float(np.mean(running)),
                            "val_loss": float(val_loss), "elapsed_s": elapsed})  # fmt: skip
            if len(val_split) and not validate:
                continue
            score = val_loss if np.isfinite(val_loss) else history[-1]["train_loss"]
            if score < best:
                best = score
                losses = [{k: v for k, v in h.items() if k != "elapsed_s"} for h in history]
                save_detector(out, _contiguous(model), {"train_config": dataclasses.asdict(train),
                                           "history": losses,
                                           "data": repo_relative(data) if data_record
                                           is None else data_record})  # fmt: skip
            if out_of_time:
                stopped_early = epoch + 1 < train.epochs
                if stopped_early:
                    write(
                        f"detector training stopped after epoch {epoch + 1} of {train.epochs}: "
                        f"the time budget of {train.max_minutes} min ran out"
                    )
                break
    finally:
        bar.close()
        torch.set_num_threads(previous_threads)
    if log_csv is not None:
        with open(log_csv, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(history[0]))
            writer.writeheader()
            writer.writerows(history)
    return {
        "history": history,
        "wall_clock_s": time.perf_counter() - t0,
        "stopped_early": stopped_early,
        "best_val_loss": best,
        "checkpoint": str(out),
    }
