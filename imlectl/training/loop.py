"""The training loop shared by every model family (nanoGPT's shape, CORL's state handling).

A family supplies an objective with `loss(batch, generator, autocast) -> (loss, metrics)`, `batch` counting
mini-batches from the start of training; the loop owns Adam, gradient accumulation (`train.accumulate`
mini-batches per optimizer step, their mean loss), the learning rate (a pure function of the step),
gradient clipping, the EMA, the log and checkpoints. The paper's code (kir-/mpc-imle `Trainer.train`)
accumulates 2 mini-batches, updates the EMA every 10 steps after copying the weights for the first 2,000,
and clips nothing. A checkpoint falls on a selection boundary of the cIMLE objective, so a resumed run
repeats exactly what the uninterrupted run would have done. Under data parallelism (imlectl/training/distributed.py)
the loop averages the gradients over the ranks before each optimizer step, and the ranks agree on when to stop.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import torch
from torch import nn

from imlectl.config import TrainConfig
from imlectl.models.checkpoint import TrainingState
from imlectl.training.distributed import SINGLE_PROCESS, Shard


class Objective(Protocol):
    def loss(
        self, batch: int, generator: torch.Generator, autocast: bool = False
    ) -> tuple[torch.Tensor, dict[str, float]]: ...

    def state_dict(self) -> dict[str, torch.Tensor]:
        """State the objective carries from step to step (saved with the checkpoint); {} for most."""
        ...

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Restore what `state_dict` returned, on resume."""
        ...


class StatelessObjective:
    """The state methods of an objective that keeps none between steps."""

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        if state:
            raise ValueError(f"this objective keeps no state; the checkpoint holds {sorted(state)}")


def learning_rate(step: int, config: TrainConfig) -> float:
    """The learning rate of optimizer step `step` (0-based): linear warm-up to config.lr over
    `warmup_steps`, then constant or (`lr_schedule` "linear", transformers' get_linear_schedule_with_warmup)
    falling linearly to 0 at `config.steps`."""
    if config.warmup_steps and step < config.warmup_steps:
        return config.lr * (step + 1) / config.warmup_steps
    if config.lr_schedule == "linear":
        return config.lr * max(0.0, (config.steps - step) / max(1, config.steps - config.warmup_steps))
    return config.lr


def update_ema(
    ema_params: list[torch.Tensor], params: list[torch.Tensor], steps_done: int, config: TrainConfig
) -> None:
    """After optimizer step number `steps_done` (1-based): every `ema_every` steps, copy the weights while
    `steps_done <= ema_start`, else move the EMA toward them by 1 - `ema_decay`."""
    if steps_done % config.ema_every:
        return
    with torch.no_grad():
        if steps_done <= config.ema_start:
            torch._foreach_copy_(ema_params, params)
        else:
            torch._foreach_lerp_(ema_params, params, 1.0 - config.ema_decay)


@dataclass
class LoopCallbacks:
    """Hooks the caller provides: save a checkpoint, report progress (steps done since last call), and ask
    for a stop (checked after every step: the loop saves and returns at the next step divisible by
    `stop_boundary`, where a resumed run continues exactly)."""

    save: Callable[[TrainingState], None]
    progress: Callable[[int], None] | None = None
    stop_requested: Callable[[], bool] | None = None
    stop_boundary: int = 1


def run_loop(
    model: nn.Module,
    objective: Objective,
    config: TrainConfig,
    generator: torch.Generator,
    callbacks: LoopCallbacks,
    resume: TrainingState | None = None,
    shard: Shard = SINGLE_PROCESS,
) -> TrainingState:
    """Train from step 0 (or `resume.step`) to `config.steps`; returns the final state (already saved).

    Under data parallelism every rank runs this loop on `shard`'s share of each mini-batch; the callbacks are
    the main rank's to act on (the caller gives the others no-op ones)."""
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr, fused=True)  # one kernel per step
    ema = copy.deepcopy(model).requires_grad_(False)
    step, log = 0, []
    if resume is not None:
        model.load_state_dict(resume.model)
        ema.load_state_dict(resume.ema)
        optimizer.load_state_dict(resume.optimizer)
        generator.set_state(resume.rng)
        objective.load_state_dict(resume.objective)
        step, log = resume.step, list(resume.log)
    params, ema_params = list(model.parameters()), list(ema.parameters())
    autocast = config.precision == "bf16"
    window_start, window_loss, window_steps = time.perf_counter(), 0.0, 0

    def snapshot() -> TrainingState:
        return TrainingState(
            step,
            model.state_dict(),
            ema.state_dict(),
            optimizer.state_dict(),
            generator.get_state(),
            log,
            objective.state_dict(),
        )

    model.train()
    while step < config.steps:
        for group in optimizer.param_groups:
            group["lr"] = learning_rate(step, config)
        optimizer.zero_grad(set_to_none=True)
        step_loss = 0.0
        for micro in range(config.accumulate):
            loss, metrics = objective.loss(step * config.accumulate + micro, generator, autocast)
            (loss / config.accumulate).backward()
            step_loss += metrics["loss"] / config.accumulate
        shard.average_gradients(params)
        step_loss = shard.mean(step_loss)
        grad_norm = nn.utils.clip_grad_norm_(params, config.grad_clip) if config.grad_clip else torch.nan
        optimizer.step()
        step += 1
        update_ema(ema_params, params, step, config)
        window_loss += step_loss
        window_steps += 1
        if callbacks.progress:
            callbacks.progress(1)
        if step % config.log_every == 0 or step == config.steps:
            elapsed = time.perf_counter() - window_start
            row = {k: float(v) for k, v in metrics.items()} | {
                "step": float(step),
                "loss": window_loss / window_steps,
                "lr": learning_rate(step - 1, config),
                "grad_norm": float(grad_norm),
                "steps_per_s": window_steps / max(elapsed, 1e-9),
            }
            log.append(row)
            window_start, window_loss, window_steps = time.perf_counter(), 0.0, 0
        asked = bool(callbacks.stop_requested and callbacks.stop_requested())
        stopping = shard.any(asked) and step % callbacks.stop_boundary == 0
        if step % config.checkpoint_every == 0 or step == config.steps or stopping:
            callbacks.save(snapshot())
        if stopping:
            break
    return snapshot()
