"""IMLE navigation planners: `imle` (64 candidates, the cheapest) and `imle-mppi` (IMLE proposals inside MPPI).

Paper: imle_gmpc.tex IV-D ("IMLE replaces the standard Gaussian proposal distribution with a learned multi-modal
trajectory generator") and V-B; appendix planning table: 64 trajectory samples, 32 MPPI perturbation samples,
temperature 0.5. The generator is conditioned on `nav_condition` (imlectl/models/nav_condition.py) and outputs
ego-centric single-integrator controls; positions follow by p = p_0 + cumsum(dt u).

`imle-mppi` refines each of the 64 proposals with its own 32 Gaussian perturbations (the proposal itself kept
as one of them) and the MPPI softmax weights, then picks the cheapest refined proposal. Deviation: the paper
does not say whether the weights are taken per proposal or over all 2,048 samples at once; a single weighted
mean over every mode can average two ways around a pedestrian into a collision, so we weight per proposal
(a mixture of MPPIs, one per IMLE mode). The other readings are `MPPIConfig.proposals` "joint" (one softmax
over all samples) and "best" (MPPI from the cheapest proposal; imlectl/planners/mppi.py `refine_proposals`).
The perturbation std (0.3 m/s) is ours.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import torch

from imlectl.control.nav_cost import NavCostConfig, NavScene, nav_cost, padded_obstacles, remaining_steps
from imlectl.datasets.normalization import LimitsNormalizer
from imlectl.errors import ConfigError
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.frozen import compiled_function, network_forward
from imlectl.models.imle import IMLEGenerator
from imlectl.models.nav_condition import NavLayout, nav_condition
from imlectl.planners.base import Plan, PlanTimings
from imlectl.planners.mppi import MPPIConfig, nav_cost_fn, refine_proposals, single_integrator
from imlectl.planners.nav_base import MAX_SPEED_MPS, NavigationPlanner, NavPlanContext, cost_scene, nav_trajectories

PERTURBATIONS = 32  # MPPI perturbation samples per IMLE proposal (paper appendix)
MIN_COMPILED_OBSTACLES = 2  # the compiled cost pads scenes to 2 slots: torch specialises counts of 0 and 1
PROPOSAL_NOISE_MPS = 0.3  # std of those perturbations (ours)
PROPOSAL_NOISE_KNOTS = 6  # drawn at 6 knots over the horizon, linear in between: smooth proposals stay smooth (ours)


def proposal_mppi() -> MPPIConfig:
    """The MPPI settings that refine generator proposals (imle-mppi, cobl-mppi, cfm-mppi): 32 perturbations of
    0.3 m/s at 6 knots each, temperature 0.5 (paper appendix; the noise ours)."""
    return MPPIConfig(
        num_samples=PERTURBATIONS,
        temperature=0.5,
        noise_sigma=PROPOSAL_NOISE_MPS,
        max_action_norm=MAX_SPEED_MPS,
        noise_knots=PROPOSAL_NOISE_KNOTS,
    )


def navigation_facts(info: CheckpointInfo) -> tuple[NavLayout, LimitsNormalizer]:
    """The condition layout and condition normaliser of a navigation checkpoint; ConfigError for any other."""
    if info.navigation is None:
        raise ConfigError(f"a {info.env} checkpoint is not a navigation model; train one on eth-ucy-windows data")
    norm = info.navigation["condition_normalizer"]
    layout = NavLayout.from_dict(info.navigation["layout"])
    return layout, LimitsNormalizer(np.asarray(norm["low"], np.float32), np.asarray(norm["high"], np.float32))


def compiled_nav_cost() -> Callable[[torch.Tensor, NavScene, NavCostConfig], torch.Tensor]:
    """nav_cost through torch.compile, its graphs shared by every number of candidates and pedestrians (scenes
    with fewer than MIN_COMPILED_OBSTACLES get empty slots): four in all, with or without empty slots and with
    or without a previous plan (imlectl.evaluation.navigation.warm_up plans through each). The steps left of
    the replan protocol are cut off outside the graph: a shorter horizon is a new input shape."""
    compiled = compiled_function(nav_cost)

    def cost(controls: torch.Tensor, scene: NavScene, config: NavCostConfig) -> torch.Tensor:
        controls, scene = remaining_steps(controls, scene)
        scene = padded_obstacles(scene, MIN_COMPILED_OBSTACLES)
        for tensor in (scene.obstacles, scene.obstacle_velocities, scene.obstacle_mask, controls):
            torch._dynamo.maybe_mark_dynamic(tensor, 1)  # pedestrians M, candidates K; the horizon stays static
        return compiled(controls, scene, config)

    return cost


class SampledControls(NamedTuple):
    """A navigation planner's candidate controls and the time its sampler spent guiding them."""

    controls: torch.Tensor  # (B, K, H, 2) world-frame velocities, float32, on the CPU
    guide_ms: float  # refinement inside the sampler (guided samplers), reported as refine time; 0 for IMLE


class NavIMLEPlanner(NavigationPlanner):
    """K candidates from one forward pass of the navigation generator; the lowest-cost one is chosen."""

    name = "imle"

    def __init__(
        self,
        model: IMLEGenerator,
        info: CheckpointInfo,
        num_candidates: int,
        cost: NavCostConfig | None = None,
        graph: str = "frozen",
    ):
        self.model = model.eval()
        self._forward = network_forward(model, graph)  # imlectl/models/frozen.py
        # with the compiled graph the cost is compiled too: one fused loop over candidates x pedestrians x steps
        self.compiled = graph == "compiled"  # warm up cold and warm-started (imlectl.evaluation.navigation.warm_up)
        self._cost = compiled_nav_cost() if self.compiled else nav_cost
        self.info = info
        self.layout, self._cond_norm = navigation_facts(info)
        self.horizon = self.layout.horizon
        self.dt_s = self.layout.dt_s
        self.num_candidates = num_candidates
        self.cost = cost or NavCostConfig()

    def check_context(self, ctx: NavPlanContext) -> None:
        """ConfigError when the context's time grid is not the one the model was trained for."""
        if ctx.horizon != self.horizon or abs(ctx.dt_s - self.dt_s) > 1e-9:
            raise ConfigError(
                f"the checkpoint was trained for H {self.horizon} at dt {self.dt_s:g} s; the scenes have "
                f"H {ctx.horizon} at dt {ctx.dt_s:g} s"
            )

    def condition(self, ctx: NavPlanContext) -> torch.Tensor:
        """The normalised navigation condition (B, C) of a context, after checking its time grid."""
        self.check_context(ctx)
        goal = np.asarray(ctx.goal)[:, :2]
        cond = nav_condition(self.layout, ctx.observation, goal, ctx.neighbours, ctx.neighbour_mask, ctx.ego_history)
        return torch.from_numpy(self._cond_norm.normalize(cond))

    def generate_controls(self, ctx: NavPlanContext, generator: torch.Generator | None) -> SampledControls:
        """World-frame candidate controls (B, K, H, 2), float32, on the CPU (wherever the network runs)."""
        normalised = self.model.generate(self.condition(ctx), self.num_candidates, generator, self._forward)
        return SampledControls(self.info.normalizer.unnormalize(normalised.float().cpu()), 0.0)

    @torch.inference_mode()
    def plan(self, ctx: NavPlanContext, *, generator: torch.Generator | None = None) -> Plan:
        start = time.perf_counter()
        controls, guide_ms = self.generate_controls(ctx, generator)
        generated = time.perf_counter()
        scene = cost_scene(ctx)
        costs = self._cost(controls, scene, self.cost)
        candidates = nav_trajectories(scene.position, controls, ctx.dt_s)
        best = costs.argmin(dim=1)
        trajectory = candidates[torch.arange(len(best)), best]
        done = time.perf_counter()
        generate_ms = (generated - start) * 1e3 - guide_ms
        timings = PlanTimings(generate_ms, guide_ms, (done - generated) * 1e3)
        return Plan(trajectory.numpy(), candidates.numpy(), costs.numpy(), timings)


class IMLEMPPIPlanner(NavIMLEPlanner):
    """IMLE proposals (K = 64) each refined by MPPI over its own perturbations (32), the cheapest one chosen
    (or another `MPPIConfig.proposals` rule)."""

    name = "imle-mppi"

    def __init__(
        self,
        model: IMLEGenerator,
        info: CheckpointInfo,
        num_candidates: int,
        cost: NavCostConfig | None = None,
        mppi: MPPIConfig | None = None,
        graph: str = "frozen",
    ):
        super().__init__(model, info, num_candidates, cost, graph)
        self.mppi: MPPIConfig = mppi or proposal_mppi()

    @property
    def proposal_rule(self) -> str:
        """How MPPI refines the proposals (`mppi.proposals`)."""
        return self.mppi.proposals

    @torch.inference_mode()
    def plan(self, ctx: NavPlanContext, *, generator: torch.Generator | None = None) -> Plan:
        start = time.perf_counter()
        proposals, guide_ms = self.generate_controls(ctx, generator)  # (B, P, H, 2)
        generated = time.perf_counter()
        scene = cost_scene(ctx)
        cost = nav_cost_fn(scene, self.cost, self._cost)
        result = refine_proposals(proposals, scene.position, single_integrator(ctx.dt_s), cost, self.mppi, generator)
        refined = time.perf_counter()
        trajectory = nav_trajectories(scene.position, result.actions[:, None], ctx.dt_s)[:, 0]
        candidates = nav_trajectories(scene.position, result.candidates, ctx.dt_s)
        done = time.perf_counter()
        generate_ms = (generated - start) * 1e3 - guide_ms
        refine_ms = (refined - generated) * 1e3 + guide_ms
        timings = PlanTimings(generate_ms, refine_ms, (done - refined) * 1e3)
        return Plan(trajectory.numpy(), candidates.numpy(), result.costs.numpy(), timings)
