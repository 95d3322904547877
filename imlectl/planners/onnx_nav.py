"""The navigation IMLE planner on ONNX Runtime: a navigation run's whole plan as one exported graph, numpy and
onnxruntime only, no torch.

For a robot, and behind `imlectl serve` (docs/deploy.md). The graph (written by imlectl/export/onnx_nav.py) is
the torch planner's plan, `imle` or `imle-mppi` (imlectl/planners/imle_nav.py; paper imle_gmpc.tex IV-D):
generator forward on given latents, unnormalise, then the navigation cost over the K candidates (`imle`) or MPPI
over them with the perturbation draws given as an input (`imle-mppi`), and the cheapest candidate. Around it,
in numpy: the condition (`nav_condition`), its normalisation, the latents and draws from a numpy Generator, the
cost's scene of the context, and the rollout of the controls into plan rows [p_{t+1}, u_t]. Its metadata
(`ExportedPlanInfo`, under the key `imlectl` as for the Maze2D generator) holds the layout, the normalisers, the
time grid, K, the cost's weights and MPPI's settings, all fixed at export.

Deviations from the torch planners, and why:
- Latents and MPPI draws come from a numpy Generator, seeded as the Maze2D ONNX planner's are
  (imlectl/planners/onnx_runtime.py `NumpyRandom`): the same seed draws other numbers than torch; the same draws
  (`plan_with_draws`) give the same plan.
- K, the cost's weights and MPPI's settings are constants of the graph; asking for others is refused.
- The timings are one phase: the graph computes generate, refine and select in one call, so `generate_ms` is
  everything up to its outputs and `select_ms` the rollout into plan rows; `refine_ms` is 0.
- A scene with no pedestrian gets one empty (masked) slot: the graph needs at least one; the cost is the same.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from imlectl.control.nav_cost_config import NavCostConfig
from imlectl.errors import ArtifactError, ConfigError
from imlectl.families import canonical_planner
from imlectl.models.nav_condition import NavLayout, nav_condition
from imlectl.planners.base import Plan, PlanTimings
from imlectl.planners.mppi_config import MPPIConfig
from imlectl.planners.nav_base import NavigationPlanner, NavPlanContext, shifted_controls
from imlectl.planners.onnx_runtime import (
    METADATA_SCHEMA_VERSION,
    NAV_PLAN_GRAPH,
    ONNX_PLANNER_NAME,
    NumpyRandom,
    OnnxIMLEPlanner,
    SupportsInitialSeed,
    create_session,
    graph_metadata,
    limits_normalize,
    limits_scale,
)

PLANNERS: Final[tuple[str, ...]] = ("imle", "imle-mppi")  # the torch plans the graph can be (`planner`)
# inputs of the graph: B problems, M pedestrian slots (>= 1), S counted steps (the steps left, or H)
INPUT_CONDITION: Final = "cond"  # (B, C) normalised nav_condition
INPUT_LATENTS: Final = "z"  # (B, K, latent_dim, H) standard normal
INPUT_NOISE: Final = "noise"  # (B, *noise_shape) standard normal MPPI draws (imle-mppi only)
INPUT_POSITION: Final = "position"  # (B, 2) the robot's p_0
INPUT_VELOCITY: Final = "velocity"  # (B, 2)
INPUT_GOAL: Final = "goal"  # (B, 2)
INPUT_PEDESTRIANS: Final = "pedestrians"  # (B, M, 2) last observed positions
INPUT_PEDESTRIAN_VELOCITIES: Final = "pedestrian_velocities"  # (B, M, 2)
INPUT_PEDESTRIAN_MASK: Final = "pedestrian_mask"  # (B, M) bool
INPUT_PREVIOUS: Final = "previous"  # (B, S, 2) the previous plan's controls shifted to now (zeros without one)
INPUT_HAS_PREVIOUS: Final = "has_previous"  # (B,) 1.0 where `previous` is a plan, 0.0 where there is none
INPUT_RADIUS: Final = "radius"  # () the safety radius (m), chosen at inference
OUTPUT_CANDIDATES: Final = "candidates"  # (B, K, H, 2) world-frame controls (refined, for imle-mppi)
OUTPUT_COSTS: Final = "costs"  # (B, K)
OUTPUT_CHOSEN: Final = "chosen"  # (B, H, 2) the plan's controls


@dataclass(frozen=True)
class ExportedPlanInfo:
    """What an exported navigation plan says about itself: everything its planner needs without torch."""

    planner: str  # the torch plan it is: "imle" or "imle-mppi"
    env: str
    layout: NavLayout  # condition layout and time grid (H, dt)
    condition_low: np.ndarray  # (C,) the condition normaliser
    condition_high: np.ndarray
    control_low: np.ndarray  # (2,) the generator's output normaliser (applied inside the graph)
    control_high: np.ndarray
    latent_dim: int
    num_candidates: int  # K, fixed
    cost: NavCostConfig
    mppi: MPPIConfig | None  # imle-mppi's settings (num_samples and iterations fixed in the graph)
    noise_shape: tuple[int, ...]  # per problem: (iterations, P, S, N, 2) or, for mppi.proposals "best", (iterations,
    # S, N, 2), N the knots or H; () without MPPI
    step: int
    imlectl_version: str
    source: dict[str, str]

    def to_json(self) -> str:
        record = {
            "schema_version": METADATA_SCHEMA_VERSION,
            "graph": NAV_PLAN_GRAPH,
            "planner": self.planner,
            "env": self.env,
            "layout": self.layout.as_dict(),
            "condition_normalizer": {"low": self.condition_low.tolist(), "high": self.condition_high.tolist()},
            "normalizer": {"low": self.control_low.tolist(), "high": self.control_high.tolist()},
            "latent_dim": self.latent_dim,
            "num_candidates": self.num_candidates,
            "cost": asdict(self.cost),
            "mppi": None if self.mppi is None else asdict(self.mppi),
            "noise_shape": list(self.noise_shape),
            "checkpoint_step": self.step,
            "imlectl_version": self.imlectl_version,
            "source": self.source,
        }
        return json.dumps(record, sort_keys=True)

    @classmethod
    def from_record(cls, record: dict[str, Any], where: str) -> ExportedPlanInfo:
        """From the metadata record (`graph_metadata`); `where` names the file in the one-line error."""
        try:
            cond, control = record["condition_normalizer"], record["normalizer"]
            return cls(
                planner=str(record["planner"]),
                env=str(record["env"]),
                layout=NavLayout.from_dict(record["layout"]),
                condition_low=np.asarray(cond["low"], np.float32),
                condition_high=np.asarray(cond["high"], np.float32),
                control_low=np.asarray(control["low"], np.float32),
                control_high=np.asarray(control["high"], np.float32),
                latent_dim=int(record["latent_dim"]),
                num_candidates=int(record["num_candidates"]),
                cost=NavCostConfig(**record["cost"]),
                mppi=None if record["mppi"] is None else MPPIConfig(**record["mppi"]),
                noise_shape=tuple(int(n) for n in record["noise_shape"]),
                step=int(record["checkpoint_step"]),
                imlectl_version=str(record["imlectl_version"]),
                source=dict(record.get("source", {})),
            )
        except (KeyError, TypeError, ValueError, ConfigError) as exc:
            raise ArtifactError(f"{where}: malformed imlectl metadata ({exc!r})") from None


class OnnxNavPlanner(NavigationPlanner):
    """A navigation run's exported plan on ONNX Runtime (module docstring); numpy in and out."""

    name = ONNX_PLANNER_NAME

    def __init__(self, model: str | Path | bytes, *, threads: int = 1, seed: int | None = None):
        """`model`: an .onnx path (or its bytes) from `imlectl export onnx` of a navigation run; `threads`
        intra-op threads; `seed` for the draws of plans called without a generator."""
        where = "<in-memory model>" if isinstance(model, bytes) else str(model)
        self.session = create_session(model, threads=threads)
        record = graph_metadata(self.session, where)
        if record.get("graph") != NAV_PLAN_GRAPH:
            raise _not_a_plan(where, record)
        self.info = ExportedPlanInfo.from_record(record, where)
        if self.info.planner not in PLANNERS:
            raise ArtifactError(f"{where}: an exported {self.info.planner!r} plan; this imlectl runs {PLANNERS}")
        self.layout = self.info.layout
        self.horizon, self.dt_s = self.layout.horizon, self.layout.dt_s
        self.num_candidates = self.info.num_candidates
        self.cost = self.info.cost
        self.mppi = self.info.mppi
        self.threads = threads
        self._random = NumpyRandom(seed)
        low, high = self.info.condition_low, self.info.condition_high
        self._cond_low, self._cond_scale = low, limits_scale(low, high)
        self._inputs = {arg.name for arg in self.session.get_inputs()}

    @property
    def proposal_rule(self) -> str | None:
        """How MPPI refines the proposals (`mppi.proposals`); None for the `imle` plan."""
        return None if self.mppi is None else self.mppi.proposals

    def random_source(self, seed: int) -> np.random.Generator:
        """A numpy Generator seeded with `seed`: the draws of a session's plans."""
        return np.random.default_rng(seed)

    def plan(self, ctx: NavPlanContext, *, generator: np.random.Generator | SupportsInitialSeed | None = None) -> Plan:
        """The plan for ctx's problems, its latents and MPPI draws from `generator` (module docstring)."""
        start = time.perf_counter()
        rng = self._random.generator(generator)
        batch = len(ctx.observation)
        latents = rng.standard_normal((batch, self.num_candidates, self.info.latent_dim, self.horizon), np.float32)
        noise = rng.standard_normal((batch, *self.info.noise_shape), np.float32) if self.info.noise_shape else None
        return self._plan(ctx, latents, noise, start)

    def plan_with_draws(self, ctx: NavPlanContext, latents: np.ndarray, noise: np.ndarray | None = None) -> Plan:
        """Plan from given latents (B, K, latent_dim, H) and, for imle-mppi, MPPI draws (B, *noise_shape): the
        torch planner's draws in its order give its plan."""
        return self._plan(ctx, np.asarray(latents, np.float32), noise, time.perf_counter())

    def _plan(self, ctx: NavPlanContext, latents: np.ndarray, noise: np.ndarray | None, start: float) -> Plan:
        self.check_context(ctx)
        feeds = self._scene(ctx) | {INPUT_CONDITION: self._condition(ctx), INPUT_LATENTS: latents}
        if INPUT_NOISE in self._inputs:
            if noise is None:
                raise ValueError(f"the {self.info.planner} plan needs MPPI draws (B, *{self.info.noise_shape})")
            feeds[INPUT_NOISE] = np.asarray(noise, np.float32)
        candidates, costs, chosen = self.session.run([OUTPUT_CANDIDATES, OUTPUT_COSTS, OUTPUT_CHOSEN], feeds)
        generated = time.perf_counter()
        position = np.asarray(ctx.observation, np.float32)[:, :2]
        plan_rows = rows(position, np.concatenate([chosen[:, None], candidates], axis=1), self.dt_s)
        done = time.perf_counter()
        timings = PlanTimings((generated - start) * 1e3, 0.0, (done - generated) * 1e3)
        return Plan(plan_rows[:, 0], plan_rows[:, 1:], costs, timings)

    def _condition(self, ctx: NavPlanContext) -> np.ndarray:
        goal = np.asarray(ctx.goal)[:, :2]
        cond = nav_condition(self.layout, ctx.observation, goal, ctx.neighbours, ctx.neighbour_mask, ctx.ego_history)
        return limits_normalize(cond, self._cond_low, self._cond_scale)

    def _scene(self, ctx: NavPlanContext) -> dict[str, np.ndarray]:
        """The cost's inputs, as imlectl/planners/nav_tensors.py `cost_scene` makes them: slots empty in every
        problem dropped (one kept when none is left), the previous plan shifted to now and cut to the steps left."""
        obs = np.asarray(ctx.observation, np.float32)
        present = np.asarray(ctx.neighbour_mask, bool)
        keep = present.any(0)
        neighbours, mask = np.asarray(ctx.neighbours, np.float32)[:, keep], present[:, keep]
        if not keep.any():  # one empty slot: the graph needs one
            neighbours, mask = np.zeros((len(obs), 1, 4), np.float32), np.zeros((len(obs), 1), bool)
        steps = ctx.goal_step
        if ctx.previous is None:
            previous = np.zeros((len(obs), steps, 2), np.float32)
        else:
            shifted = shifted_controls(ctx.previous, ctx.previous_shift_s, ctx.dt_s, ctx.horizon)
            previous = np.ascontiguousarray(shifted[:, :steps], np.float32)
        return {
            INPUT_POSITION: np.ascontiguousarray(obs[:, :2]),
            INPUT_VELOCITY: np.ascontiguousarray(obs[:, 2:4]),
            INPUT_GOAL: np.ascontiguousarray(np.asarray(ctx.goal, np.float32)[:, :2]),
            INPUT_PEDESTRIANS: np.ascontiguousarray(neighbours[..., :2]),
            INPUT_PEDESTRIAN_VELOCITIES: np.ascontiguousarray(neighbours[..., 2:4]),
            INPUT_PEDESTRIAN_MASK: np.ascontiguousarray(mask),
            INPUT_PREVIOUS: previous,
            INPUT_HAS_PREVIOUS: np.full(len(obs), float(ctx.previous is not None), np.float32),
            INPUT_RADIUS: np.asarray(ctx.radius_m, np.float32),
        }


def _not_a_plan(where: str, record: dict[str, Any]) -> ConfigError:
    return ConfigError(
        f"{where}: a Maze2D generator ({record.get('env')}); a navigation planner needs the exported plan of a "
        "navigation run (`imlectl export onnx --checkpoint NAV_RUN`)"
    )


def rows(position: np.ndarray, controls: np.ndarray, dt: float) -> np.ndarray:
    """[p_{t+1}, u_t] rows from p_0 (B, 2) and controls (B, K, H, 2) -> (B, K, H, 4), float32 (as
    imlectl/planners/nav_tensors.py `nav_trajectories`)."""
    positions = position[:, None, None] + np.float32(dt) * np.cumsum(controls, axis=-2, dtype=np.float32)
    return np.concatenate([positions, controls], axis=-1).astype(np.float32)


def check_onnx_runtime(name: str, dtype: str, layout: str, device: str) -> None:
    """ConfigError for runtime settings an exported float32, channels-first CPU graph cannot run with."""
    if device != "cpu":
        raise ConfigError(f"planner {name!r} runs on the CPU only; `runtime.device` {device} is not supported")
    if layout != "channels-first":
        raise ConfigError(f"planner {name!r} runs the exported ONNX graph; `runtime.layout` {layout} is not supported")
    if dtype != "fp32":
        raise ConfigError(f"planner {name!r} runs the float32 ONNX graph; `runtime.dtype` {dtype} is not supported")


def load_onnx_planner(
    name: str,
    path: Path,
    num_candidates: int | None = None,
    *,
    threads: int = 1,
    cost: NavCostConfig | None = None,
    mppi: Sequence[str] = (),
) -> OnnxIMLEPlanner | OnnxNavPlanner:
    """The ONNX Runtime planner of an exported `.onnx` file, by its metadata: `OnnxIMLEPlanner` for a Maze2D
    generator, `OnnxNavPlanner` for a navigation plan. `cost` (given by navigation callers) and `mppi` must be
    the graph's; K (`num_candidates`) too for a navigation plan. Imports no torch."""
    if canonical_planner(name) != ONNX_PLANNER_NAME:
        raise ConfigError(f"{path}: an ONNX file; it runs with `planner` {ONNX_PLANNER_NAME}")
    if num_candidates is not None and num_candidates <= 0:
        raise ConfigError(f"`num_candidates` must be > 0, got {num_candidates}")
    record = graph_metadata(create_session(path), str(path))
    if record.get("graph") != NAV_PLAN_GRAPH:
        if cost is not None:  # a navigation caller
            raise _not_a_plan(str(path), record)
        if mppi:
            raise ConfigError(f"`mppi` sets MPPI's refinement; `planner` {name} has none for {path}")
        return OnnxIMLEPlanner(path, num_candidates=num_candidates, threads=threads)
    planner = OnnxNavPlanner(path, threads=threads)
    fixed = f"is fixed in {path}'s graph; export again (`imlectl export onnx`) to change it"
    if num_candidates is not None and num_candidates != planner.num_candidates:
        raise ConfigError(f"`num_candidates` {planner.num_candidates} {fixed} (asked for {num_candidates})")
    if cost is not None and cost != planner.cost:
        raise ConfigError(f"`cost` {fixed}")
    if mppi:
        raise ConfigError(f"`mppi` {fixed}")
    return planner
