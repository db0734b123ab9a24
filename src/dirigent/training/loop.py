"""The training loop: accelerate (one process, or many under torchrun), exact resume, validation, TensorBoard.

Exactness: the sampler's order is a pure function of (seed, epoch) and its position is saved, the DataLoader
has its own generator (so iterating it never touches the global RNG), validation draws its noise from a
private generator, and weights, Adam state and every rank's RNG states are checkpointed. A run stopped after
K steps and resumed thus ends with the same weights as an uninterrupted one (fp32, deterministic kernels).
Interruptions: SIGINT / SIGTERM end the run after the current step with a checkpoint (`stop.py`), and
`save_every_steps` bounds what a hard kill (SIGKILL, power loss) loses.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import math
import os
import random
import signal
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from dirigent.data.errors import DatasetError
from dirigent.training.augment import Augmenter
from dirigent.training.checkpoint import (
    PRETRAINED,
    TrainingState,
    capture_rng,
    init_policy_from,
    load_training_state,
    resolve_checkpoint,
    restore_rng,
    save_checkpoint,
)
from dirigent.training.config import TrainConfig, save_train_config
from dirigent.training.ema import EMA, WiseFT
from dirigent.training.stop import TIME_UP, GracefulStop, agreed_stop, ignore_stop_signals_in_worker
from dirigent.utils.config import to_dict
from dirigent.utils.io import read_json, write_json_atomic
from dirigent.utils.progress import progress

SPLIT_FILE = "split.json"
HISTORY_FILE = "history.json"


# ---------------------------------------------------------------------------------------------- split record
def index_hash(indices: np.ndarray) -> str:
    return hashlib.sha256(np.asarray(indices, dtype="<i8").tobytes()).hexdigest()


def split_record(
    spec: str, seed: int, train_idx: np.ndarray, test_idx: np.ndarray, meta: Any
) -> dict[str, Any]:
    """What a run stores about its split: the held-out indices in full, the training side as count + hash."""
    return {
        "spec": spec,
        "seed": seed,
        "dataset": {
            "root": str(meta.root),
            "n_frames": int(meta.n_frames),
            "n_episodes": int(meta.n_episodes),
        },
        "n_train": int(len(train_idx)),
        "n_test": int(len(test_idx)),
        "train_sha256": index_hash(train_idx),
        "test_sha256": index_hash(test_idx),
        "test_indices": [int(i) for i in test_idx],
    }


def check_split(record: dict[str, Any], train_idx: np.ndarray, test_idx: np.ndarray, where: Path) -> None:
    if record["train_sha256"] != index_hash(train_idx) or record["test_sha256"] != index_hash(test_idx):
        raise DatasetError(
            f"{where}: the split {record['spec']!r} (seed {record['seed']}) now gives other frames than "
            f"when the run started ({record['n_train']}/{record['n_test']} then, "
            f"{len(train_idx)}/{len(test_idx)} now): "
            "has the dataset changed?"
        )


def validation_split(train_idx: np.ndarray, val_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """(frames to fit, validation frames): `val_frames` evenly spaced frames of the training split (at most
    10% of it) held back for validation, so that validation never looks at the held-out test frames."""
    k = min(val_frames, len(train_idx) // 10)
    if k <= 0:
        return np.asarray(train_idx), np.zeros(0, dtype=np.int64)
    val = evenly_spaced(train_idx, k)
    return np.setdiff1d(train_idx, val), val


def person_validation_split(train_idx: np.ndarray, meta: Any, person: str) -> tuple[np.ndarray, np.ndarray]:
    """(frames to fit, validation frames): every training frame of one participant (`auto`: the training
    split's last one) held back, so that validation measures a body the network never saw, as the
    unseen-person test does, without looking at the test split."""
    owners = np.asarray(meta.frame_participant)[train_idx]
    people = [p for p in meta.participants if p in set(owners)]
    name = people[-1] if person == "auto" else person
    if name not in people or len(people) < 2:
        raise ValueError(
            f"val_person {person!r}: needs a participant of the training split other than the only one; "
            f"the training split has {people}"
        )
    keep = owners != name
    return np.asarray(train_idx)[keep], np.asarray(train_idx)[~keep]


def replay_frames(n_replay: int, n_fit: int, fraction: float) -> np.ndarray:
    """Indices of the replay frames mixed into the training set: evenly spaced, so that they are the
    `fraction` share of the mix (all of them if there are fewer)."""
    want = int(round(fraction / (1 - fraction) * n_fit))
    return evenly_spaced(np.arange(n_replay), want)


def replay_dataset(train_ds: Any, cfg: TrainConfig, robot: Any, ds_kw: dict[str, Any]) -> Any:
    """`train_ds` followed by the --replay frames (`replay_frames`), checked to be of the same robot."""
    from torch.utils.data import ConcatDataset

    from dirigent.data import DiriDataset, dataset_robot, load_meta

    meta = load_meta(cfg.replay)
    other = dataset_robot(meta)
    if list(other.action_names) != list(robot.action_names):
        raise DatasetError(
            f"--replay {cfg.replay}: recorded for robot {other.name!r} whose actions differ from "
            f"{cfg.data}'s ({robot.name!r})"
        )
    idx = replay_frames(meta.n_frames, len(train_ds), cfg.replay_fraction)
    return ConcatDataset([train_ds, DiriDataset(cfg.replay, idx, meta=meta, **ds_kw)])


def learning_rate(cfg: TrainConfig, step: int, horizon: int) -> float:
    """The learning rate of optimizer step `step` (0-based): linear warm-up, then constant or cosine decay
    to min_lr_ratio * lr at `horizon` steps."""
    lr = cfg.lr
    if cfg.warmup_steps and step < cfg.warmup_steps:
        return lr * (step + 1) / cfg.warmup_steps
    if cfg.lr_schedule == "cosine":
        span = max(horizon - cfg.warmup_steps, 1)
        progress = min(max(step - cfg.warmup_steps, 0) / span, 1.0)
        return lr * (cfg.min_lr_ratio + (1 - cfg.min_lr_ratio) * 0.5 * (1 + math.cos(math.pi * progress)))
    return lr


def evenly_spaced(indices: np.ndarray, k: int) -> np.ndarray:
    """At most k entries of `indices`, evenly spaced (all when k is 0 or larger than the array)."""
    if k <= 0 or k >= len(indices):
        return np.asarray(indices)
    pos = np.unique(np.linspace(0, len(indices) - 1, k).round().astype(np.int64))
    return np.asarray(indices)[pos]


# ---------------------------------------------------------------------------------------------- sampler
class EpochBatchSampler:
    """Shuffled batches of dataset positions for one rank: the order depends only on (seed, epoch).

    DistributedSampler-style sharding: the permutation is padded (by wrapping) to a multiple of the world size
    and rank r takes every world-th entry, so all ranks make the same number of steps.
    `set_epoch(e, start_batch=b)` makes the next iteration start at batch b of epoch e (resume).
    """

    def __init__(
        self, n: int, batch_size: int, seed: int, rank: int = 0, world_size: int = 1, shuffle: bool = True
    ):
        if n < 1:
            raise ValueError("the training split is empty")
        self.n, self.batch_size, self.seed = n, batch_size, seed
        self.rank, self.world_size, self.shuffle = rank, world_size, shuffle
        self.per_rank = math.ceil(n / world_size)
        self.epoch, self.start_batch = 0, 0

    @property
    def batches_per_epoch(self) -> int:
        return math.ceil(self.per_rank / self.batch_size)

    def set_epoch(self, epoch: int, start_batch: int = 0) -> None:
        self.epoch, self.start_batch = epoch, start_batch

    def epoch_batches(self, epoch: int) -> list[list[int]]:
        if self.shuffle:
            g = torch.Generator().manual_seed((self.seed * 1_000_003 + epoch) % (2**63))
            order = torch.randperm(self.n, generator=g).tolist()
        else:
            order = list(range(self.n))
        total = self.per_rank * self.world_size
        padded = [order[i % self.n] for i in range(total)]
        shard = padded[self.rank : total : self.world_size]
        batches = [shard[i : i + self.batch_size] for i in range(0, len(shard), self.batch_size)]
        if len(batches) > 1 and len(batches[-1]) == 1:  # a batch of one breaks batch norm: borrow a frame
            batches[-1] = batches[-1] + batches[0][:1]
        return batches

    def __iter__(self) -> Iterator[list[int]]:
        yield from self.epoch_batches(self.epoch)[self.start_batch :]

    def __len__(self) -> int:
        return max(self.batches_per_epoch - self.start_batch, 0)


class LossModule(nn.Module):
    """`forward(batch) = policy.compute_loss(batch)`, so DDP sees (and synchronises) the training call."""

    def __init__(self, policy: nn.Module):
        super().__init__()
        self.policy = policy

    def forward(self, batch: dict[str, Any]) -> tuple[torch.Tensor, dict[str, float]]:
        return self.policy.compute_loss(batch)


# ---------------------------------------------------------------------------------------------- helpers
def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)


def to_device(batch: dict[str, Any], device: torch.device) -> dict[str, Any]:
    non_blocking = device.type == "cuda"
    return {
        k: v.to(device, non_blocking=non_blocking) if isinstance(v, torch.Tensor) else v
        for k, v in batch.items()
    }


def make_accelerator(cfg: TrainConfig) -> Any:
    from accelerate import Accelerator
    from accelerate.utils import DistributedDataParallelKwargs

    cpu = cfg.device == "cpu" or not torch.cuda.is_available()
    ddp = DistributedDataParallelKwargs(find_unused_parameters=cfg.ddp_find_unused_parameters)
    # The policy runs its own bf16 autocast (DirigentConfig.precision), so accelerate adds none.
    return Accelerator(cpu=cpu, mixed_precision="no", kwargs_handlers=[ddp])


def gather_rng(accelerator: Any) -> list[dict[str, Any]]:
    """Every rank's RNG states, on every rank (all ranks must call this together)."""
    mine = capture_rng()
    if accelerator.num_processes == 1:
        return [mine]
    out: list[Any] = [None] * accelerator.num_processes
    torch.distributed.all_gather_object(out, mine)
    return out


@dataclass
class TrainResult:
    run_dir: Path
    state: TrainingState
    history: list[dict[str, Any]] = field(default_factory=list)
    stopped: str = "finished"
    """finished, max_steps, time_budget, SIGINT or SIGTERM."""
    signum: int = 0
    """The signal that stopped the run (0: none); `dirigent train` exits with 128 + signum."""


@dataclass
class _Accum:
    """Running sums of the training scalars over one epoch (kept in checkpoints so resume logs the same)."""

    n: int = 0
    loss: float = 0.0
    joint_mse: float = 0.0
    cartesian_mse: float = 0.0

    def add(self, info: dict[str, float]) -> None:
        self.n += 1
        self.loss += info["loss"]
        self.joint_mse += info.get("joint_mse", 0.0)
        self.cartesian_mse += info.get("cartesian_mse", 0.0)

    def means(self) -> dict[str, float]:
        n = max(self.n, 1)
        return {
            "train_loss": self.loss / n,
            "train_joint_mse": self.joint_mse / n,
            "train_cartesian_mse": self.cartesian_mse / n,
        }


def _reduced(accum: _Accum, accelerator: Any) -> _Accum:
    """The epoch's training sums over all ranks (the local ones with one process)."""
    if accelerator.num_processes == 1:
        return accum
    t = torch.tensor(
        [accum.n, accum.loss, accum.joint_mse, accum.cartesian_mse],
        dtype=torch.float64,
        device=accelerator.device,
    )
    n, loss, joint, cart = accelerator.reduce(t, reduction="sum").tolist()
    return _Accum(int(n), loss, joint, cart)


# ---------------------------------------------------------------------------------------------- validation
@torch.no_grad()
def validate(policy: Any, loader: Any, accelerator: Any, seed: int) -> dict[str, float]:
    """Validation from one prediction per frame (the model's default sampling): joint MSE in the robot's
    limits, end-effector MSE and mean absolute error (x, y, z averaged over arms), over all ranks.
    (The baseline's prediction ignores the generator.)"""
    device = accelerator.device
    gen = torch.Generator(device=device).manual_seed(seed)
    was_training = policy.training
    policy.eval()
    robot = policy.robot
    sums = torch.zeros(6, dtype=torch.float64, device=device)  # n, joint, cart, |dx|+|dy|+|dz|, dist, arms
    for batch in loader:
        batch = to_device(batch, device)
        b = batch["action"].shape[0]
        pred = policy.predict(batch, generator=gen).float()
        target = batch["action"].float()
        pos_pred = robot.forward_kinematics(pred).position
        pos_true = robot.forward_kinematics(target).position
        diff = (pos_pred - pos_true).double()
        joint = (robot.normalize(pred) - robot.normalize(target)).double().pow(2).mean(1).sum().item()
        sums += torch.tensor(
            [
                b,
                joint,
                diff.pow(2).mean((1, 2)).sum().item(),
                diff.abs().sum().item(),
                diff.norm(dim=-1).sum().item(),
                diff.shape[1] * b,
            ],
            dtype=torch.float64,
            device=device,
        )
    policy.train(was_training)
    if accelerator.num_processes > 1:
        sums = accelerator.reduce(sums, reduction="sum")
    n, joint, cart, abs_sum, dist, arm_frames = sums.tolist()
    if n == 0:
        return {}
    return {
        "val_joint_mse": joint / n,
        "val_cartesian_mse": cart / n,
        "val_ee_error_m": abs_sum / (3 * arm_frames),
        "val_ee_distance_m": dist / arm_frames,
        "val_frames": int(n),
    }


# ---------------------------------------------------------------------------------------------- training
def train(cfg: TrainConfig) -> TrainResult:
    """Train (or resume) the run in `cfg.out`; see the module docstring and `TrainConfig`."""
    from torch.utils.data import DataLoader

    from dirigent.data import DiriDataset, dataset_robot, load_meta, make_split
    from dirigent.models import BaselinePolicy, DirigentPolicy

    cfg.validate()
    run_dir = Path(cfg.out)  # type: ignore[arg-type]
    accelerator = make_accelerator(cfg)
    rank, world, main = accelerator.process_index, accelerator.num_processes, accelerator.is_main_process
    device = accelerator.device
    say = accelerator.print

    last = run_dir / "checkpoints" / "last"
    has_ckpt = (last / PRETRAINED).is_dir() or (run_dir / "checkpoints" / ".old-last" / PRETRAINED).is_dir()
    if cfg.resume and not has_ckpt:
        raise FileNotFoundError(f"{last}: nothing to resume (no checkpoint); drop --resume to start the run")
    if not cfg.resume and has_ckpt:
        raise FileExistsError(
            f"{run_dir}: the run already has checkpoints; pass --resume to continue it "
            "or choose another --out"
        )

    meta = load_meta(cfg.data)
    robot = dataset_robot(meta)
    train_idx, test_idx = make_split(meta, cfg.split, cfg.seed)
    if len(test_idx) == 0:
        raise ValueError(f"split {cfg.split!r} holds out no frames of {cfg.data}")
    record = split_record(cfg.split, cfg.seed, train_idx, test_idx, meta)
    if cfg.val_person:
        fit_idx, val_idx = person_validation_split(train_idx, meta, cfg.val_person)
    else:
        fit_idx, val_idx = validation_split(train_idx, cfg.val_frames)
    record["val_indices"] = [int(i) for i in val_idx]
    if cfg.resume and (run_dir / SPLIT_FILE).exists():
        check_split(read_json(run_dir / SPLIT_FILE), train_idx, test_idx, run_dir / SPLIT_FILE)

    # Same initial weights on every rank (DDP also broadcasts rank 0's); then per-rank streams for the noise.
    seed_everything(cfg.seed)
    state = TrainingState(world_size=world)
    extra: dict[str, Any] = {}
    policy_cls = BaselinePolicy if cfg.model_kind == "baseline" else DirigentPolicy
    model_cfg = cfg.model_config()
    ema: EMA | None = None
    if cfg.resume:
        ckpt = resolve_checkpoint(run_dir, "last")
        policy = policy_cls.from_pretrained(ckpt / PRETRAINED, robot=robot, precision=model_cfg.precision)
        state, opt_state, rng, extra = load_training_state(ckpt, rank)
        raw = extra.pop("train_weights", None)  # with EMA, pretrained_model holds the average
        if cfg.ema_decay > 0:
            ema = EMA(policy.network, cfg.ema_decay, updates=int(extra.get("ema_updates", 0)))
            shadow = extra.pop("ema_weights", None)  # saved apart when pretrained_model holds a WiSE-FT mix
            if shadow is not None:
                ema.shadow = [shadow[n].float().clone() for n, _ in policy.network.named_parameters()]
        if raw is not None:  # continue from the trained weights (also when EMA is switched off now)
            policy.network.load_state_dict(raw)
    elif cfg.init_from:
        policy = init_policy_from(cfg.init_from, model_cfg, robot)
    elif cfg.normalization == "dataset":
        actions = torch.tensor(np.stack(meta.read_column("action"))[fit_idx], dtype=torch.float32)
        norm = DirigentPolicy.dataset_normalization(robot, model_cfg, actions)
        policy = policy_cls(model_cfg, robot, normalization=norm)
    else:
        policy = policy_cls(model_cfg, robot)
    if not cfg.resume and getattr(model_cfg, "init", "middle") == "mean":  # HoRoPose: from the mean pose
        actions = torch.tensor(np.stack(meta.read_column("action"))[fit_idx], dtype=torch.float32)
        policy.set_init(policy.normalize_actions(actions).mean(dim=0))
    if ema is None and cfg.ema_decay > 0:
        ema = EMA(policy.network, cfg.ema_decay)
    augmenter = Augmenter(cfg.augment, cfg.mirror, robot, cfg.seed + 7919 * rank)
    policy.to(device)
    policy.robot.to(device)
    policy.train()
    # fused Adam: one kernel for all parameters (~15% more samples/s on the 2-core CPU, same numbers).
    opt_class = torch.optim.AdamW if cfg.optimizer == "adamw" else torch.optim.Adam
    if cfg.freeze_image_encoder:  # GroupNorm only: no running statistics move while frozen
        policy.network.encoder_c.requires_grad_(False)
    trainable = [q for q in policy.parameters() if q.requires_grad]
    pulled, anchor, averager = [], [], ema
    if cfg.l2_sp > 0 or cfg.wise_ft < 1:  # the --init-from weights (on resume too: the fine-tune's start)
        start = policy if not cfg.resume else init_policy_from(cfg.init_from, model_cfg, robot)
        initial = [w.detach().clone().to(device) for w in start.network.parameters()]
        if cfg.l2_sp > 0:
            pairs = [
                (q, w0) for q, w0 in zip(policy.network.parameters(), initial, strict=True) if q.requires_grad
            ]
            pulled, anchor = [q for q, _ in pairs], [w0 for _, w0 in pairs]
        if cfg.wise_ft < 1:
            averager = WiseFT(initial, cfg.wise_ft, ema)
    optimizer = opt_class(trainable, lr=cfg.lr, weight_decay=cfg.weight_decay, fused=True)
    seed_everything(cfg.seed + rank)
    if cfg.resume:
        optimizer.load_state_dict(opt_state)
        for g in optimizer.param_groups:  # --lr / --weight-decay given on resume take effect
            g["lr"], g["weight_decay"] = cfg.lr, cfg.weight_decay
        restore_rng(rng)
        if state.world_size != world:
            done = state.batch_in_epoch * cfg.batch_size * state.world_size
            say(
                f"resuming with {world} processes (the checkpoint had {state.world_size}): the sampler "
                "continues at the same fraction of the epoch, but not bit-exactly",
                file=sys.stderr,
            )
            state.batch_in_epoch = done // (cfg.batch_size * world)
            state.world_size = world
    model = accelerator.prepare(LossModule(policy))

    if main:
        run_dir.mkdir(parents=True, exist_ok=True)
        save_train_config(cfg, run_dir)
        write_json_atomic(run_dir / SPLIT_FILE, record)
    ds_kw = cfg.dataset_kwargs()
    # The uint8 cache lives in the dataset folder: one process per node builds it, the others reuse it.
    with accelerator.local_main_process_first():
        train_ds = DiriDataset(cfg.data, fit_idx, meta=meta, **ds_kw)
        val_ds = DiriDataset(cfg.data, val_idx[rank::world], meta=meta, **ds_kw)
        if cfg.replay is not None:
            train_ds = replay_dataset(train_ds, cfg, robot, ds_kw)
            say(f"replay: {len(train_ds) - len(fit_idx)} frames of {cfg.replay} mixed in", file=sys.stderr)
    sampler = EpochBatchSampler(len(train_ds), cfg.batch_size, cfg.seed, rank, world)
    pin = device.type == "cuda"
    loader = DataLoader(
        train_ds,
        batch_sampler=sampler,
        num_workers=cfg.num_workers,
        pin_memory=pin,
        generator=torch.Generator().manual_seed(cfg.seed),
        persistent_workers=False,
        worker_init_fn=ignore_stop_signals_in_worker if cfg.num_workers else None,
    )
    val_loader = DataLoader(
        val_ds,
        batch_size=cfg.val_batch_size,
        shuffle=False,
        num_workers=cfg.num_workers,
        pin_memory=pin,
        worker_init_fn=ignore_stop_signals_in_worker if cfg.num_workers else None,
    )

    steps_per_epoch = sampler.batches_per_epoch
    total_steps = cfg.epochs * steps_per_epoch
    horizon = cfg.schedule_steps or total_steps  # of the cosine decay
    if cfg.max_steps is not None:
        total_steps = min(total_steps, cfg.max_steps)
    effective = cfg.batch_size * world
    n_params = sum(p.numel() for p in policy.parameters())
    say(
        f"train: {len(fit_idx)} frames (+ {len(val_idx)} "
        f"{'of ' + str(cfg.val_person) + ' ' if cfg.val_person else 'of the same people '}for validation), "
        f"held out ({cfg.split}): {len(test_idx)}; recipe {cfg.recipe}; "
        f"{cfg.model_kind} model, {n_params / 1e6:.2f} M parameters; device {device}, "
        f"{'bf16 autocast' if policy.bf16_enabled() else 'fp32'}; "
        f"effective batch {effective} = {cfg.batch_size} "
        f"x {world} process(es); {steps_per_epoch} steps/epoch x {cfg.epochs} epochs"
        + (f"; resuming at epoch {state.epoch}, step {state.step}" if cfg.resume else ""),
        file=sys.stderr,
    )

    if world > 1:  # one line per process, so a launch shows that every rank runs
        print(
            f"rank {rank}/{world}: {sampler.per_rank} of {len(train_ds)} training frames, "
            f"{steps_per_epoch} batches of {cfg.batch_size} per epoch on {device}",
            file=sys.stderr,
            flush=True,
        )
    writer = None
    if main:
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(str(run_dir / "tb"), purge_step=state.step if cfg.resume else None)

    history: list[dict[str, Any]] = list(extra.get("history", []))
    accum = _Accum(**extra.get("epoch_accum", {}))
    saved_step = state.step if cfg.resume else -1

    def checkpoint(names: list[str]) -> None:
        nonlocal saved_step
        rngs = gather_rng(accelerator)
        if main:
            payload = {
                "history": history,
                "epoch_accum": dataclasses.asdict(accum),
                "split_spec": cfg.split,
                "train_config": to_dict(cfg),
            }
            if ema is not None:
                payload["ema_updates"] = ema.updates
            for name in names:
                save_checkpoint(
                    run_dir / "checkpoints" / name,
                    policy,
                    optimizer,
                    state,
                    rngs,
                    payload,
                    ema=averager,
                    ema_weights=ema.shadow if ema is not None and averager is not ema else None,
                )
            write_json_atomic(run_dir / HISTORY_FILE, history)
        accelerator.wait_for_everyone()
        saved_step = state.step

    session_start = time.monotonic()
    budget_s = cfg.time_budget * 60 if cfg.time_budget else None
    stopped, signum = "finished", 0
    bar = progress(
        total=total_steps,
        initial=min(state.step, total_steps),
        unit="sample",
        unit_scale=effective,
        desc="train",
        disable=not main or os.environ.get("DIRIGENT_PROGRESS", "1") == "0",
    )
    rate_t, rate_steps = time.monotonic(), 0
    guard = GracefulStop(verbose=main)

    def stop_code() -> int:
        """0, TIME_UP or a signal number, the same on every rank (a collective when distributed)."""
        local = guard.signum
        if not local and budget_s is not None and time.monotonic() - session_start >= budget_s:
            local = TIME_UP
        return agreed_stop(local, accelerator)

    def stop_reason(code: int) -> tuple[str, int]:
        if code == TIME_UP:
            return "time_budget", 0
        return signal.Signals(code).name, code

    with guard:
        while state.epoch < cfg.epochs and stopped == "finished":
            if cfg.max_steps is not None and state.step >= cfg.max_steps:
                stopped = "max_steps"
                break
            sampler.set_epoch(state.epoch, state.batch_in_epoch)
            t_session = time.monotonic()
            for batch in loader:
                batch = augmenter(to_device(batch, device), state.step)
                lr = learning_rate(cfg, state.step, horizon)
                for g in optimizer.param_groups:
                    g["lr"] = lr
                loss, info = model(batch)
                accelerator.backward(loss)
                if cfg.grad_clip > 0:
                    accelerator.clip_grad_norm_(policy.parameters(), cfg.grad_clip)
                optimizer.step()
                optimizer.zero_grad(set_to_none=True)
                if pulled:
                    with torch.no_grad():  # w -= lr * l2_sp * (w - w_init)
                        torch._foreach_lerp_(pulled, anchor, lr * cfg.l2_sp)
                if ema is not None:
                    ema.update(policy.network)
                state.step += 1
                state.batch_in_epoch += 1
                state.samples_seen += batch["action"].shape[0] * world
                accum.add(info)
                rate_steps += 1
                bar.update(1)
                if state.step % cfg.log_every == 0 or state.step == 1:
                    now = time.monotonic()
                    sps = rate_steps * effective / max(now - rate_t, 1e-9)
                    rate_t, rate_steps = now, 0
                    bar.set_postfix(epoch=state.epoch, loss=f"{info['loss']:.4f}")
                    if writer is not None:
                        for key in ("loss", "joint_mse", "cartesian_mse"):
                            if key in info:
                                writer.add_scalar(f"train/{key}", info[key], state.step)
                        writer.add_scalar("train/lr", optimizer.param_groups[0]["lr"], state.step)
                        writer.add_scalar("train/samples_per_s", sps, state.step)
                code = stop_code()  # every step on every rank, before any break
                if code > TIME_UP:
                    stopped, signum = stop_reason(code)
                    break
                if cfg.max_steps is not None and state.step >= cfg.max_steps:
                    stopped = "max_steps"
                    break
                if code:
                    stopped, signum = stop_reason(code)
                    break
                if (
                    cfg.save_every_steps
                    and state.step % cfg.save_every_steps == 0
                    and state.batch_in_epoch < steps_per_epoch  # the epoch's end writes one anyway
                ):
                    now = time.monotonic()
                    state.train_seconds += now - t_session
                    t_session = now
                    checkpoint(["last"])
            state.train_seconds += time.monotonic() - t_session
            if state.batch_in_epoch < steps_per_epoch:
                break  # stopped inside the epoch
            with averager.swapped(policy.network) if averager is not None else contextlib.nullcontext():
                val = validate(policy, val_loader, accelerator, cfg.seed)
            row = {"epoch": state.epoch, "step": state.step, **_reduced(accum, accelerator).means(), **val}
            history.append(row)
            state.epoch += 1
            state.batch_in_epoch = 0
            accum = _Accum()
            names = ["last"]
            if cfg.save_every_epoch:
                names.append(f"epoch-{state.epoch:03d}")
            metric = val.get("val_ee_error_m")
            if metric is not None and (state.best_metric is None or metric < state.best_metric):
                state.best_metric, state.best_epoch = metric, row["epoch"]
                if cfg.save_best:
                    names.append("best")
            state.finished = state.epoch >= cfg.epochs
            if writer is not None:
                for key, value in row.items():
                    if key.startswith("val_") and key != "val_frames":
                        writer.add_scalar(f"val/{key[4:]}", value, state.step)
                writer.add_scalar("train/epoch_loss", row["train_loss"], state.step)
            say(
                f"epoch {row['epoch'] + 1}/{cfg.epochs}: train loss {row['train_loss']:.4f}"
                + (f", validation end-effector error {1000 * metric:.1f} mm" if metric is not None else ""),
                file=sys.stderr,
            )
            checkpoint(names)
            if stopped == "finished" and not state.finished:  # a signal during the validation
                code = stop_code()
                if code:
                    stopped, signum = stop_reason(code)
        bar.close()
        if state.step != saved_step:
            checkpoint(["last"])  # still guarded: a SIGTERM now does not cut the save short
    if writer is not None:
        writer.close()
    if signum:
        say(
            f"{stopped}: stopped at epoch {state.epoch + 1}/{cfg.epochs} "
            f"(batch {state.batch_in_epoch}/{steps_per_epoch}), step {state.step}; "
            f"saved {last}. Continue with: dirigent train --out {run_dir} --resume",
            file=sys.stderr,
        )
    elif stopped != "finished":
        say(
            f"stopped ({stopped}) at epoch {state.epoch}, step {state.step}; continue with --resume",
            file=sys.stderr,
        )
    accelerator.wait_for_everyone()
    return TrainResult(run_dir=run_dir, state=state, history=history, stopped=stopped, signum=signum)
