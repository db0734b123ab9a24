"""Checkpoints without pickles: the policy via `save_pretrained`, the training state as safetensors + JSON.

Layout (docs/architecture.md, "Runs")::

    RUN/checkpoints/<name>/pretrained_model/      model.safetensors + config.json (policy.save_pretrained)
    RUN/checkpoints/<name>/training_state/
        optimizer_state.safetensors               every tensor of optimizer.state_dict()["state"]
        rng_state.safetensors                     torch CPU/CUDA generator states of every rank; numpy and
                                                  python `random` states in the safetensors metadata
        training_state.json                       epoch, step, sampler position, best metric, param groups
        train_weights.safetensors                 with EMA only: the trained weights (pretrained_model
                                                  holds the averaged ones, which eval and Imitator load)

A checkpoint is written into a hidden temporary folder and renamed into place, so `last` is always whole.
"""

from __future__ import annotations

import dataclasses
import json
import os
import random
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import safe_open
from safetensors.torch import save_file

from dirigent.utils.io import read_json, write_json_atomic

PRETRAINED = "pretrained_model"
STATE = "training_state"
OPTIMIZER_FILE = "optimizer_state.safetensors"
RNG_FILE = "rng_state.safetensors"
RAW_WEIGHTS_FILE = "train_weights.safetensors"  # with EMA: the trained (not averaged) weights
EMA_WEIGHTS_FILE = "ema_weights.safetensors"  # with EMA and WiSE-FT: the EMA (the saved model is the mix)
STATE_FILE = "training_state.json"


@dataclasses.dataclass
class TrainingState:
    """Where a run stands; enough (with weights, optimizer and RNG) to continue it exactly."""

    epoch: int = 0
    """Current epoch (0-based); equals the number of finished epochs at an epoch boundary."""
    batch_in_epoch: int = 0
    """Batches of `epoch` already consumed (the sampler position)."""
    step: int = 0
    """Optimizer steps done."""
    samples_seen: int = 0
    """Training samples consumed over all processes."""
    best_metric: float | None = None
    """Best validation end-effector error so far (metres, lower is better)."""
    best_epoch: int | None = None
    train_seconds: float = 0.0
    """Wall time spent training over all sessions."""
    world_size: int = 1
    finished: bool = False
    """True once all epochs are done."""


# ---------------------------------------------------------------------------------------------- optimizer
def optimizer_to_flat(state_dict: dict[str, Any]) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Split `optimizer.state_dict()` into named tensors and a JSON-ready rest."""
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for pid, pstate in state_dict["state"].items():
        for key, value in pstate.items():
            if isinstance(value, torch.Tensor):
                tensors[f"state.{pid}.{key}"] = value.detach().cpu().contiguous()
            else:
                scalars.setdefault(str(pid), {})[key] = value
    groups = []
    for g in state_dict["param_groups"]:
        group = {}
        for k, v in g.items():
            if isinstance(v, torch.Tensor):
                v = v.item()
            group[k] = list(v) if isinstance(v, tuple) else v
        groups.append(group)
    return tensors, {"param_groups": groups, "scalars": scalars}


def optimizer_from_flat(tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> dict[str, Any]:
    """Inverse of `optimizer_to_flat`: a state dict for `optimizer.load_state_dict`."""
    state: dict[int, dict[str, Any]] = {}
    for name, value in tensors.items():
        _, pid, key = name.split(".", 2)
        state.setdefault(int(pid), {})[key] = value
    for pid, vals in meta.get("scalars", {}).items():
        state.setdefault(int(pid), {}).update(vals)
    groups = []
    for g in meta["param_groups"]:
        group = dict(g)
        if isinstance(group.get("betas"), list):
            group["betas"] = tuple(group["betas"])
        groups.append(group)
    return {"state": state, "param_groups": groups}


# ---------------------------------------------------------------------------------------------- RNG
def capture_rng() -> dict[str, Any]:
    """This process's RNG states: torch CPU and CUDA as uint8 tensors, numpy and python as JSON-ready data."""
    np_state = np.random.get_state()
    py_version, py_state, py_gauss = random.getstate()
    out: dict[str, Any] = {
        "torch_cpu": torch.get_rng_state(),
        "numpy_keys": torch.from_numpy(np.asarray(np_state[1], dtype=np.uint32).astype(np.int64)),
        "numpy": {
            "kind": np_state[0],
            "pos": int(np_state[2]),
            "has_gauss": int(np_state[3]),
            "cached_gaussian": float(np_state[4]),
        },
        "python": {"version": py_version, "state": list(py_state), "gauss_next": py_gauss},
    }
    if torch.cuda.is_available():
        out["torch_cuda"] = torch.cuda.get_rng_state_all()
    return out


def restore_rng(state: dict[str, Any]) -> None:
    """Set this process's RNGs from `capture_rng()`'s output."""
    torch.set_rng_state(state["torch_cpu"])
    if "torch_cuda" in state and torch.cuda.is_available():
        cuda = state["torch_cuda"]
        if len(cuda) == torch.cuda.device_count():
            torch.cuda.set_rng_state_all(cuda)
        else:  # a different number of GPUs: at least restore the current device
            torch.cuda.set_rng_state(cuda[0])
    np_meta = state["numpy"]
    keys = state["numpy_keys"].numpy().astype(np.uint32)
    np.random.set_state(
        (np_meta["kind"], keys, np_meta["pos"], np_meta["has_gauss"], np_meta["cached_gaussian"])
    )
    py = state["python"]
    random.setstate((py["version"], tuple(py["state"]), py["gauss_next"]))


def save_rng_file(path: Path, per_rank: list[dict[str, Any]]) -> None:
    """Write the RNG states of every rank to one safetensors file (python/numpy parts in its metadata)."""
    tensors: dict[str, torch.Tensor] = {}
    meta: dict[str, str] = {"world_size": str(len(per_rank))}
    for rank, st in enumerate(per_rank):
        tensors[f"rank{rank}.torch_cpu"] = st["torch_cpu"].contiguous()
        tensors[f"rank{rank}.numpy_keys"] = st["numpy_keys"].contiguous()
        for i, t in enumerate(st.get("torch_cuda", [])):
            tensors[f"rank{rank}.torch_cuda.{i}"] = t.contiguous()
        meta[f"rank{rank}.numpy"] = json.dumps(st["numpy"])
        meta[f"rank{rank}.python"] = json.dumps(st["python"])
    save_file(tensors, str(path), metadata=meta)


def load_rng_file(path: Path, rank: int = 0) -> dict[str, Any]:
    """The RNG state of `rank` (rank 0's if the file holds fewer ranks)."""
    with safe_open(str(path), framework="pt") as f:
        meta = f.metadata() or {}
        world = int(meta.get("world_size", "1"))
        r = rank if rank < world else 0
        keys = set(f.keys())
        cuda = sorted(
            (k for k in keys if k.startswith(f"rank{r}.torch_cuda.")), key=lambda k: int(k.rsplit(".", 1)[1])
        )
        out: dict[str, Any] = {
            "torch_cpu": f.get_tensor(f"rank{r}.torch_cpu"),
            "numpy_keys": f.get_tensor(f"rank{r}.numpy_keys"),
            "numpy": json.loads(meta[f"rank{r}.numpy"]),
            "python": json.loads(meta[f"rank{r}.python"]),
        }
        if cuda:
            out["torch_cuda"] = [f.get_tensor(k) for k in cuda]
    return out


def _read_safetensors(path: Path) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    try:
        with safe_open(str(path), framework="pt") as f:
            return {k: f.get_tensor(k) for k in f.keys()}, dict(f.metadata() or {})  # noqa: SIM118
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: file not found") from None
    except Exception as e:  # safetensors raises its own error types for damaged files
        raise ValueError(f"{path}: not a readable safetensors file: {e}") from None


# ------------------------------------------------------------------------------------------ whole checkpoints
def save_checkpoint(
    ckpt_dir: str | Path,
    policy: Any,
    optimizer: torch.optim.Optimizer,
    state: TrainingState,
    rng_per_rank: list[dict[str, Any]],
    extra: dict[str, Any] | None = None,
    ema: Any = None,
    ema_weights: list[torch.Tensor] | None = None,
) -> Path:
    """Write a whole checkpoint to `ckpt_dir` atomically (temporary folder + rename); returns `ckpt_dir`.
    With `ema` (an `EMA` of policy.network) the policy is saved with the averaged weights and the trained
    ones go to training_state/train_weights.safetensors; `ema` may be any weight average with EMA's
    `swapped` (a WiSE-FT mix), and `ema_weights` then the EMA's own weights (per policy.network parameter),
    kept in training_state/ema_weights.safetensors for a resume."""
    ckpt_dir = Path(ckpt_dir)
    ckpt_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = ckpt_dir.parent / f".tmp-{ckpt_dir.name}-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    try:
        (tmp / STATE).mkdir(parents=True)
        if ema is None:
            policy.save_pretrained(tmp / PRETRAINED)
        else:
            raw = {k: v.detach().cpu().contiguous() for k, v in policy.network.state_dict().items()}
            save_file(raw, str(tmp / STATE / RAW_WEIGHTS_FILE))
            with ema.swapped(policy.network):
                policy.save_pretrained(tmp / PRETRAINED)
        if ema_weights is not None:
            names = [n for n, _ in policy.network.named_parameters()]
            shadow = {n: w.detach().cpu().contiguous() for n, w in zip(names, ema_weights, strict=True)}
            save_file(shadow, str(tmp / STATE / EMA_WEIGHTS_FILE))
        tensors, opt_meta = optimizer_to_flat(optimizer.state_dict())
        save_file(tensors, str(tmp / STATE / OPTIMIZER_FILE))
        save_rng_file(tmp / STATE / RNG_FILE, rng_per_rank)
        payload = {"training_state": dataclasses.asdict(state), "optimizer": opt_meta, **(extra or {})}
        write_json_atomic(tmp / STATE / STATE_FILE, payload)
        _swap_into_place(tmp, ckpt_dir)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return ckpt_dir


def _swap_into_place(tmp: Path, final: Path) -> None:
    """Rename `tmp` to `final`; an old `final` is moved aside first and removed after."""
    old = final.parent / f".old-{final.name}"
    if old.exists():
        shutil.rmtree(old)
    if final.exists():
        os.replace(final, old)
    os.replace(tmp, final)
    if old.exists():
        shutil.rmtree(old)


def resolve_checkpoint(run_dir: str | Path, name: str = "last") -> Path:
    """The checkpoint folder `name` of a run (or `name` itself when it is a checkpoint path)."""
    run_dir = Path(run_dir)
    direct = Path(name)
    if (direct / PRETRAINED).is_dir():
        return direct
    ckpt = run_dir / "checkpoints" / name
    if (ckpt / PRETRAINED).is_dir():
        return ckpt
    old = run_dir / "checkpoints" / f".old-{name}"
    if (old / PRETRAINED).is_dir():  # a crash between the two renames of _swap_into_place
        return old
    have = sorted(p.name for p in (run_dir / "checkpoints").glob("*") if not p.name.startswith("."))
    raise FileNotFoundError(f"{ckpt}: no such checkpoint (the run has: {have or 'none'})")


def load_training_state(
    ckpt_dir: str | Path, rank: int = 0
) -> tuple[TrainingState, dict[str, Any], dict[str, Any], dict[str, Any]]:
    """(training state, optimizer state dict, this rank's RNG state, the rest of training_state.json)."""
    sdir = Path(ckpt_dir) / STATE
    payload = read_json(sdir / STATE_FILE)
    try:
        state = TrainingState(**payload.pop("training_state"))
    except (KeyError, TypeError) as e:
        raise ValueError(f"{sdir / STATE_FILE}: bad training_state: {e}") from None
    tensors, _ = _read_safetensors(sdir / OPTIMIZER_FILE)
    opt_state = optimizer_from_flat(tensors, payload.pop("optimizer"))
    if (sdir / RAW_WEIGHTS_FILE).exists():
        payload["train_weights"], _ = _read_safetensors(sdir / RAW_WEIGHTS_FILE)
    if (sdir / EMA_WEIGHTS_FILE).exists():
        payload["ema_weights"], _ = _read_safetensors(sdir / EMA_WEIGHTS_FILE)
    rng = load_rng_file(sdir / RNG_FILE, rank)
    return state, opt_state, rng, payload


def init_policy_from(source: str | Path, model_cfg: Any, robot: Any) -> Any:
    """A DirigentPolicy with `model_cfg`, the action normalisation and diffusion schedule of the run (or
    checkpoint, or pretrained_model folder) `source`, and its saved weights: the start of a fine-tuning run.
    Training-only fields (loss weights, noise sampling) may differ from that run's; the network may not."""
    from dirigent.models import DirigentPolicy
    from dirigent.models.checkpoint import check_robot, load_weights, read_meta
    from dirigent.models.policy import FORMAT
    from dirigent.pretrained import resolve_run

    src = resolve_run(source)
    if (src / PRETRAINED).is_dir():
        directory = src / PRETRAINED
    elif (src / "config.json").is_file():  # a pretrained_model folder itself (a run has train_config.json)
        directory = src
    else:
        directory = resolve_checkpoint(src, "last") / PRETRAINED
    config_path, meta = read_meta(directory, (FORMAT,))
    check_robot(config_path, meta["robot"], robot)
    norm, scheduler = meta["normalization"], meta.get("scheduler")
    policy = DirigentPolicy(model_cfg, robot, normalization=norm, scheduler=scheduler)
    try:
        load_weights(directory, meta, policy.network)
    except ValueError as e:
        hint = "train with the preset and model flags of that run"
        raise ValueError(f"--init-from {source}: {e}; {hint}") from None
    return policy
