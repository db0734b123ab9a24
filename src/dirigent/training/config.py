"""`TrainConfig`: one training run (data, split, optimisation, limits, checkpoints), model config nested.

Defaults follow the paper: Adam, batch 6, 20 epochs, lr 1e-4. The field docstrings are the `dirigent train`
help text; `--model.<field>` sets a field of the nested `DirigentConfig`, and with `--model-kind baseline`
`--baseline.<field>` one of the HoRoPose-style baseline's `BaselineConfig` (the other one is then unused).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from dirigent.data.keypoints import DETECTED_3D_KEY, DETECTED_KEY, KEYPOINTS_DEPTH_KEY, KEYPOINTS_KEY
from dirigent.models import PRESETS, BaselineConfig, DirigentConfig
from dirigent.models.config import upgrade_model_dict
from dirigent.training.augment import AUGMENT_KINDS
from dirigent.training.recipes import RECIPES
from dirigent.utils.config import from_dict, to_dict
from dirigent.utils.io import read_json, write_json_atomic

CONFIG_FILE = "train_config.json"
# Limits of one invocation: a resumed run does not inherit them from train_config.json.
SESSION_FIELDS = ("resume", "max_steps", "time_budget", "calibrate", "calibrate_frames", "calibrate_empty")
MODEL_KINDS = ("dirigent", "baseline")


@dataclass
class TrainConfig:
    data: Path | None = None
    """Dataset folder (LeRobotDataset v3.0 layout, e.g. from `dirigent sim record`)."""
    out: Path | None = None
    """Run folder: train_config.json, split.json, checkpoints/, tb/ and later the evaluation."""
    split: str = "random"
    """Held-out split: random (seeded 90:10), random:<train fraction>, person=<id>, fold=<k>, task=<name>."""
    epochs: int = 20
    """Passes over the training split (the paper: 20)."""
    batch_size: int = 6
    """Samples per optimizer step and process (the paper: 6); the effective batch is this times processes."""
    lr: float = 1e-4
    """Adam learning rate."""
    weight_decay: float = 0.0
    """Weight decay: an L2 term in the gradient with adam, decoupled (Loshchilov and Hutter) with adamw."""
    optimizer: Literal["adam", "adamw"] = "adam"
    """Optimizer: adam (the paper) or adamw (decoupled weight decay)."""
    recipe: str = "paper"
    """Named set of the optimisation defaults below (explicit flags override it): paper (Adam 1e-4
    constant, batch 6, no augmentation, as in the paper) or cpu (the best measured on CPU budgets:
    benchmarks/learning_curve.py); see dirigent/training/recipes.py."""
    warmup_steps: int = 0
    """Linear learning-rate warm-up over this many steps (0: none, as in the paper)."""
    lr_schedule: str = "constant"
    """constant (the paper) or cosine: decay from lr to min_lr_ratio * lr over schedule_steps."""
    schedule_steps: int | None = None
    """Horizon of the cosine decay in optimizer steps (default: epochs x steps per epoch)."""
    min_lr_ratio: float = 0.05
    """The cosine decay's final learning rate as a fraction of lr."""
    grad_clip: float = 0.0
    """Clip the gradient norm to this value (0: no clipping)."""
    ema_decay: float = 0.0
    """Exponential moving average of the weights for evaluation and the saved model (0: off; e.g. 0.999).
    The checkpoint's pretrained_model then holds the EMA weights (what eval and Imitator load) and
    training_state the raw ones."""
    augment: str = "none"
    """Image augmentation: none, colour (colour and lighting tint), shift (colour + small shift and
    rotation), standard (shift + scale) or hue (standard + hue rotation and greyscale, so that clothing
    colour does not identify the person); see dirigent/training/augment.py."""
    mirror: bool = False
    """Also mirror half the samples: image flipped, arms swapped with FK-checked joint signs."""
    normalization: str = "limits"
    """Action normalisation to [-1, 1]: limits (the robot's joint limits) or dataset (the training frames'
    range widened by 5 percent, within the limits); it travels with the checkpoint."""
    seed: int = 0
    """Seed of the split, the weight init, the sampler and the diffusion noise."""
    resume: bool = False
    """Continue the run in --out from checkpoints/last (with its saved config; flags given now override)."""
    init_from: str | None = None
    """Fine-tune: start from the saved (EMA) weights and the action normalisation of this run (RUN, or a
    checkpoint folder of it) instead of a random init, e.g. a run trained on many simulated people before a
    lab's own recordings. The network must match that run's (same preset and model flags that shape it)."""
    freeze_image_encoder: bool = False
    """Fine-tune with the image (condition) encoder's weights fixed, e.g. after --init-from a run pretrained
    on many bodies, so that a few people do not overwrite what it learned to see; the noisy path, the fusion
    and the head train."""
    replay: Path | None = None
    """Also train on frames of this dataset (same robot), mixed into every epoch: rehearsal of what
    --init-from learned, for example a recording of some of its pretraining bodies (`dirigent demo`
    records them from the bodies shipped with `nicol-sim`). Never validated or tested on."""
    replay_fraction: float = 0.5
    """With --replay: the share of the training frames that come from it (evenly spaced replay frames,
    all of them if it has fewer)."""
    l2_sp: float = 0.0
    """With --init-from: after every step pull each trainable weight back toward its initial value by
    lr x l2_sp x (w - w_init): L2-SP decoupled from Adam as AdamW decouples weight decay, so a fine-tune
    stays near the pretrained weights (0: off)."""
    wise_ft: float = 1.0
    """With --init-from: save (and validate) wise_ft x the fine-tuned weights + (1 - wise_ft) x the
    --init-from ones (WiSE-FT; training goes on from the fine-tuned weights; 1: off). 0.5 with --replay kept
    new people's accuracy best at equal minutes (benchmarks/finetune.py)."""
    max_steps: int | None = None
    """Stop once the run has made this many optimizer steps in total (this invocation only; not inherited)."""
    time_budget: float | None = None
    """Stop after this many minutes of training in this invocation (writes a checkpoint; not inherited)."""
    calibrate: bool = True
    """When the run stops without a signal, fit the hold's familiarity calibration (RUN/confidence, as
    `dirigent calibrate` does), so that `dirigent imitate` holds still on unfamiliar scenes; --no-calibrate
    skips it (RGB DIRIGENt models only; this invocation only)."""
    calibrate_frames: int = 3000
    """Training frames the end-of-run calibration fits on (fewer: cheaper, looser; this invocation only)."""
    calibrate_empty: int = 24
    """Empty simulated rooms the end-of-run calibration measures the hold on (0: none; this invocation
    only)."""
    val_frames: int = 500
    """Frames held back from the training people for the per-epoch validation (evenly spaced over the
    training split, at most a tenth of it; 0 = none). The held-out test frames are never used in training;
    `dirigent eval` measures them."""
    val_person: str | None = None
    """Validate on every frame of this training participant instead (`auto`: the training split's last one),
    who is then not trained on: the validation error of a body the network never saw, which is what the
    unseen-person test measures and what `--save-best` then selects on; replaces --val-frames."""
    val_batch_size: int = 32
    """Batch size of the validation."""
    save_every_epoch: bool = False
    """Also keep checkpoints/epoch-XXX after every epoch (checkpoints/last is always written)."""
    save_best: bool = False
    """Also keep checkpoints/best: the epoch with the lowest validation end-effector error."""
    save_every_steps: int = 500
    """Also write checkpoints/last (with the position in the epoch) every this many optimizer steps, so an
    interrupted run loses at most these steps on --resume (0: only at epoch ends and stops)."""
    log_every: int = 10
    """Write training scalars to TensorBoard every this many steps."""
    num_workers: int = 2
    """DataLoader worker processes (0: load in the training process)."""
    cache: bool = True
    """Decode the frames once into the dataset's uint8 cache and memory-map it."""
    device: str = "auto"
    """auto (cuda if available), cpu or cuda; under torchrun each process takes its own GPU."""
    ddp_find_unused_parameters: bool = False
    """Multi-process only: let DDP tolerate parameters without gradients (slower; for some ablations)."""
    model_kind: str = "dirigent"
    """Which model to train: dirigent (--model.*) or baseline (the HoRoPose-style regressor, --baseline.*)."""
    preset: str | None = None
    """Model preset giving the --model.* defaults: paper, fast (no 32x32 attention), predecessor (the
    perspective-taking code's heavier block internals) or tiny (tests); with
    --model-kind baseline the --baseline.* defaults: paper or tiny."""
    model: DirigentConfig = field(default_factory=DirigentConfig)
    """The DIRIGENt network, diffusion and loss."""
    baseline: BaselineConfig = field(default_factory=BaselineConfig)
    """The HoRoPose-style baseline (used with --model-kind baseline)."""

    def validate(self) -> None:
        """Raise ValueError naming every bad field."""
        errors = []
        if self.data is None:
            errors.append("--data is required")
        if self.out is None:
            errors.append("--out is required")
        for name in ("epochs", "batch_size", "val_batch_size", "log_every"):
            if getattr(self, name) < 1:
                errors.append(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.lr <= 0:
            errors.append(f"lr must be > 0, got {self.lr}")
        if self.calibrate_frames < 2:
            errors.append(f"calibrate_frames must be >= 2, got {self.calibrate_frames}")
        for name in ("warmup_steps", "val_frames", "num_workers", "save_every_steps", "calibrate_empty"):
            if getattr(self, name) < 0:
                errors.append(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.optimizer not in ("adam", "adamw"):
            errors.append(f"optimizer must be adam or adamw, got {self.optimizer!r}")
        if self.grad_clip < 0 or self.weight_decay < 0:
            errors.append("grad_clip and weight_decay must be >= 0")
        if self.lr_schedule not in ("constant", "cosine"):
            errors.append(f"lr_schedule must be constant or cosine, got {self.lr_schedule!r}")
        if self.schedule_steps is not None and self.schedule_steps < 1:
            errors.append(f"schedule_steps must be >= 1, got {self.schedule_steps}")
        if not 0.0 <= self.min_lr_ratio <= 1.0:
            errors.append(f"min_lr_ratio must be in [0, 1], got {self.min_lr_ratio}")
        if not 0.0 <= self.ema_decay < 1.0:
            errors.append(f"ema_decay must be in [0, 1), got {self.ema_decay}")
        if self.freeze_image_encoder and self.model_kind != "dirigent":
            errors.append("freeze_image_encoder applies to the DIRIGENt network (model_kind dirigent)")
        if self.init_from is not None and self.model_kind != "dirigent":
            errors.append("init_from starts a DIRIGENt network from a DIRIGENt run (model_kind dirigent)")
        if not 0.0 < self.replay_fraction < 1.0:
            errors.append(f"replay_fraction must be in (0, 1), got {self.replay_fraction}")
        if self.l2_sp < 0:
            errors.append(f"l2_sp must be >= 0, got {self.l2_sp}")
        elif self.l2_sp > 0 and self.init_from is None:
            errors.append("l2_sp pulls toward the --init-from weights: it needs --init-from")
        if not 0.0 < self.wise_ft <= 1.0:
            errors.append(f"wise_ft must be in (0, 1], got {self.wise_ft}")
        elif self.wise_ft < 1.0 and self.init_from is None:
            errors.append("wise_ft mixes in the --init-from weights: it needs --init-from")
        if self.replay is not None and self.model_kind != "dirigent":
            errors.append("replay applies to the DIRIGENt network (model_kind dirigent)")
        if self.augment not in AUGMENT_KINDS:
            errors.append(f"augment must be one of {list(AUGMENT_KINDS)}, got {self.augment!r}")
        elif (self.augment != "none" or self.mirror) and self.model_config().condition != "rgb":
            errors.append("augment and mirror act on RGB images: they need condition rgb")
        if self.normalization not in ("limits", "dataset"):
            errors.append(f"normalization must be limits or dataset, got {self.normalization!r}")
        elif self.normalization == "dataset" and self.model_kind == "baseline":
            errors.append("normalization dataset is for the DIRIGENt model (the baseline uses the limits)")
        if self.recipe not in RECIPES:
            errors.append(f"recipe must be one of {sorted(RECIPES)}, got {self.recipe!r}")
        if self.max_steps is not None and self.max_steps < 0:
            errors.append(f"max_steps must be >= 0, got {self.max_steps}")
        if self.time_budget is not None and self.time_budget <= 0:
            errors.append(f"time_budget must be > 0 minutes, got {self.time_budget}")
        if self.device not in ("auto", "cpu", "cuda"):
            errors.append(
                f"device must be auto, cpu or cuda (pick GPUs with CUDA_VISIBLE_DEVICES), got {self.device!r}"
            )
        if self.model_kind not in MODEL_KINDS:
            errors.append(f"model_kind must be one of {list(MODEL_KINDS)}, got {self.model_kind!r}")
        elif self.preset is not None and self.model_kind == "baseline":
            try:
                BaselineConfig.preset(self.preset)
            except ValueError as e:  # names the baseline's presets
                errors.append(str(e))
        elif self.preset is not None and self.preset not in PRESETS:
            errors.append(f"preset must be one of {sorted(PRESETS)}, got {self.preset!r}")
        if errors:
            raise ValueError("train config: " + "; ".join(errors))

    def dataset_kwargs(self) -> dict:
        """What DiriDataset needs for this model: image size, past frames, keypoints (+ depth for pose3d)."""
        return dataset_kwargs(self.model_config(), self.cache, training=True)

    def model_config(self) -> DirigentConfig | BaselineConfig:
        """The config of the model this run trains (`model` or `baseline`, by `model_kind`)."""
        return self.baseline if self.model_kind == "baseline" else self.model


def dataset_kwargs(
    model: DirigentConfig | BaselineConfig, cache: bool = True, training: bool = False
) -> dict:
    """DiriDataset arguments matching a model config (either kind: both have condition, image size, past
    frames); `training` adds the columns of training-only losses (the auxiliary depth and keypoints)."""
    detected = getattr(model, "keypoints", "exact") == "detected"
    extra = {
        "rgb": (),
        "pose2d": (DETECTED_KEY,) if detected else (KEYPOINTS_KEY,),
        "pose3d": (DETECTED_KEY, DETECTED_3D_KEY) if detected else (KEYPOINTS_KEY, KEYPOINTS_DEPTH_KEY),
    }[model.condition]
    if training and getattr(model, "aux_depth", 0.0) > 0:
        aux = DETECTED_3D_KEY if detected else KEYPOINTS_DEPTH_KEY
        extra = extra if aux in extra else (*extra, aux)
    if training and getattr(model, "aux_keypoints", 0.0) > 0:
        aux = DETECTED_KEY if detected else KEYPOINTS_KEY
        extra = extra if aux in extra else (*extra, aux)
    return {
        "image_size": model.image_size,
        "past_frames": model.past_frames,
        "extra_keys": extra,
        "cache": cache,
    }


def save_train_config(cfg: TrainConfig, run_dir: Path) -> None:
    data = to_dict(cfg)
    if cfg.data is not None:  # absolute, so `dirigent eval --run RUN` works from any folder
        data["data"] = str(Path(cfg.data).resolve())
    for name in SESSION_FIELDS:
        data.pop(name, None)
    write_json_atomic(run_dir / CONFIG_FILE, data)


def load_train_config(run_dir: str | Path) -> TrainConfig:
    """The TrainConfig saved in a run folder (session limits left at their defaults)."""
    path = Path(run_dir) / CONFIG_FILE
    data = read_json(path)
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object")
    for name in SESSION_FIELDS:
        data.pop(name, None)
    if isinstance(data.get("model"), dict):
        data["model"] = upgrade_model_dict(data["model"])
    return from_dict(TrainConfig, data, source=str(path))
