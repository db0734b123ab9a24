"""Named training recipes: defaults of `TrainConfig` optimisation fields (and a few model fields).

``dirigent train --recipe NAME`` starts from these values; flags given on the command line override them.
``paper`` is the paper's recipe (Adam at a constant 1e-4, batch 6, no augmentation, uniform noise levels).
``cpu`` is the best combination measured by `benchmarks/learning_curve.py` on the simulated DIRI task at CPU
budgets (README, "Learning per CPU minute"); the demo uses it. ``horopose`` is HoRoPose's training (its
default batch 64, Adam 1e-4 without warm-up, gradient clip 5, augmentation; cosine decay) for the
HoRoPose-style baseline.
"""

from __future__ import annotations

from typing import Any

RECIPES: dict[str, dict[str, Any]] = {
    "paper": {},
    "cpu": {
        "batch_size": 16,
        "lr": 5e-4,
        "warmup_steps": 200,
        "lr_schedule": "cosine",
        "grad_clip": 1.0,
        "ema_decay": 0.999,
        "augment": "standard",
        "mirror": True,
        "normalization": "dataset",
        "model.top_noise_fraction": 0.25,
    },
    "horopose": {
        "batch_size": 64,
        "lr": 1e-4,
        "lr_schedule": "cosine",
        "grad_clip": 5.0,
        "augment": "standard",
    },
}


def recipe_values(name: str) -> dict[str, Any]:
    """The recipe's field values (`model.<field>` for DirigentConfig fields); ValueError names the recipes."""
    if name not in RECIPES:
        raise ValueError(f"unknown recipe {name!r}; choose one of {sorted(RECIPES)}")
    return dict(RECIPES[name])


def apply_recipe(cfg: Any, name: str) -> Any:
    """`cfg` (a TrainConfig) with the recipe's values set, model fields included; returns a new config."""
    import dataclasses

    values = recipe_values(name)
    top = {k: v for k, v in values.items() if not k.startswith("model.")}
    model = {k.split(".", 1)[1]: v for k, v in values.items() if k.startswith("model.")}
    out = dataclasses.replace(cfg, recipe=name, **top)
    if model and cfg.model_kind != "baseline":
        out.model = dataclasses.replace(cfg.model, **model)
    return out
