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

With `runtime.dtype` int8 both run the generator's forward on its int8 graph (imlectl/planners/int8.py),
calibrated on the conditions of training windows (imlectl/planners/nav_int8.py); the cost and MPPI stay torch.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
import torch

from imlectl.control.nav_cost import NavCostConfig, NavScene, nav_cost, padded_obstacles, remaining_steps
from imlectl.datasets.normalization import LimitsNormalizer
from imlectl.errors import ConfigError
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.frozen import compiled_function
from imlectl.models.imle import IMLEGenerator
from imlectl.models.nav_condition import NavLayout, nav_condition
from imlectl.planners.generator import GeneratorPlanner, Refined, Sampled
from imlectl.planners.int8 import Int8Network
from imlectl.planners.mppi import nav_cost_fn, refine_proposals, single_integrator, torch_noise
from imlectl.planners.mppi_config import MPPIConfig
from imlectl.planners.nav_base import MAX_SPEED_MPS, NavigationPlanner, NavPlanContext
from imlectl.planners.nav_tensors import cost_scene, nav_trajectories

PERTURBATIONS = 32  # MPPI perturbation samples per IMLE proposal (paper appendix)
MIN_COMPILED_OBSTACLES = 2  # the compiled cost pads scenes to 2 slots: torch specialises counts of 0 and 1
MIN_COMPILED_STEPS = 3  # fewer steps left run the eager cost: torch specialises 1 and 2 (compiled_nav_cost)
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
    return info.navigation.layout, info.navigation.condition_normalizer


def packed(tensor: torch.Tensor) -> torch.Tensor:
    """A row-major copy of `tensor`, size-1 dimensions included (`contiguous` keeps a view's strides there)."""
    return tensor.clone(memory_format=torch.contiguous_format)


def compiled_nav_cost() -> Callable[[torch.Tensor, NavScene, NavCostConfig], torch.Tensor]:
    """nav_cost through torch.compile, its graphs shared by every number of candidates, pedestrians and steps
    left: four in all, with or without empty slots (scenes with fewer than MIN_COMPILED_OBSTACLES pedestrians get
    them) and with or without a previous plan (imlectl.evaluation.navigation.warm_up plans through each).

    The steps left of the replan protocol are cut off outside the graph and copied to fresh row-major strides (a
    cut's strides would otherwise be guarded on), and the step axis is dynamic. Torch specialises 1 and 2 steps
    (a step difference of size 1), so cuts shorter than MIN_COMPILED_STEPS run the eager cost.
    """
    compiled = compiled_function(nav_cost)

    def cost(controls: torch.Tensor, scene: NavScene, config: NavCostConfig) -> torch.Tensor:
        controls, scene = remaining_steps(controls, scene)
        if controls.shape[-2] < MIN_COMPILED_STEPS:
            return nav_cost(controls, scene, config)
        controls = packed(controls)
        scene = padded_obstacles(scene, MIN_COMPILED_OBSTACLES)
        if scene.previous is not None:
            scene = replace(scene, previous=packed(scene.previous))
            torch._dynamo.maybe_mark_dynamic(scene.previous, 1)  # steps left
        for tensor in (scene.obstacles, scene.obstacle_velocities, scene.obstacle_mask, controls):
            torch._dynamo.maybe_mark_dynamic(tensor, 1)  # pedestrians M, candidates K
        torch._dynamo.maybe_mark_dynamic(controls, 2)  # steps left
        return compiled(controls, scene, config)

    return cost


class NavIMLEPlanner(GeneratorPlanner[NavPlanContext], NavigationPlanner):
    """K candidates from one forward pass of the navigation generator; the lowest-cost one is chosen.

    The core's hooks (imlectl/planners/generator.py) on world-frame controls (B, K, H, 2): `sample` draws them,
    `score` is the navigation cost, `trajectories` rolls them out into plan rows [p_{t+1}, u_t]. The guided
    samplers (imlectl/planners/cobl.py, cfm_nav.py) replace `sample`. With `int8` the generator's forward runs
    on its int8 graph, and `quantization` holds its record (None: the torch network).
    """

    name = "imle"

    def __init__(
        self,
        model: IMLEGenerator,
        info: CheckpointInfo,
        num_candidates: int,
        cost: NavCostConfig | None = None,
        graph: str = "eager",
        int8: Int8Network | None = None,
    ):
        super().__init__(model, info, num_candidates, graph)  # the network's forward: imlectl/models/frozen.py
        self.quantization = None if int8 is None else int8.record
        if int8 is not None:
            self._forward = int8
        # with the compiled graph the cost is compiled too: one fused loop over candidates x pedestrians x steps
        self.compiled = graph == "compiled"  # warm up cold and warm-started (imlectl.evaluation.navigation.warm_up)
        self._cost = compiled_nav_cost() if self.compiled else nav_cost
        self.layout, self._cond_norm = navigation_facts(info)
        self.horizon = self.layout.horizon
        self.dt_s = self.layout.dt_s
        self.cost = cost or NavCostConfig()

    def condition(self, ctx: NavPlanContext) -> torch.Tensor:
        """The normalised navigation condition (B, C) of a context, after checking its time grid."""
        self.check_context(ctx)
        goal = np.asarray(ctx.goal)[:, :2]
        cond = nav_condition(self.layout, ctx.observation, goal, ctx.neighbours, ctx.neighbour_mask, ctx.ego_history)
        return torch.from_numpy(self._cond_norm.normalize(cond))

    def sample(self, ctx: NavPlanContext, generator: torch.Generator | None) -> Sampled:
        """World-frame candidate controls (B, K, H, 2), float32, on the CPU (wherever the network runs)."""
        return Sampled(self.info.normalizer.unnormalize(self.generate(ctx, generator).float().cpu()))

    def score(self, candidates: torch.Tensor, ctx: NavPlanContext) -> torch.Tensor:
        """The navigation cost (B, K) of controls (B, K, H, 2) (imlectl/control/nav_cost.py)."""
        return self._cost(candidates, cost_scene(ctx), self.cost)

    def trajectories(self, candidates: torch.Tensor, ctx: NavPlanContext) -> torch.Tensor:
        """Controls (B, K, H, 2) as plan rows (B, K, H, 4) from the robot's position."""
        return nav_trajectories(_position(ctx), candidates, ctx.dt_s)


def _position(ctx: NavPlanContext) -> torch.Tensor:
    """The robot's position (B, 2), float32: `cost_scene(ctx).position`."""
    return torch.as_tensor(ctx.observation, dtype=torch.float32)[:, :2]


class IMLEMPPIPlanner(NavIMLEPlanner):
    """IMLE proposals (K = 64) each refined by MPPI over its own perturbations (32), the cheapest one chosen
    (or another `MPPIConfig.proposals` rule): the core's `refine` hook."""

    name = "imle-mppi"

    def __init__(
        self,
        model: IMLEGenerator,
        info: CheckpointInfo,
        num_candidates: int,
        cost: NavCostConfig | None = None,
        mppi: MPPIConfig | None = None,
        graph: str = "eager",
        int8: Int8Network | None = None,
    ):
        super().__init__(model, info, num_candidates, cost, graph, int8)
        self.mppi: MPPIConfig = mppi or proposal_mppi()

    @property
    def proposal_rule(self) -> str:
        """How MPPI refines the proposals (`mppi.proposals`)."""
        return self.mppi.proposals

    def refine(self, candidates: torch.Tensor, ctx: NavPlanContext, *, generator: torch.Generator | None) -> Refined:
        """MPPI over the proposals (B, P, H, 2) by `mppi.proposals` (imlectl/planners/mppi.py)."""
        scene = cost_scene(ctx)
        cost = nav_cost_fn(scene, self.cost, self._cost)
        noise = torch_noise(generator)
        result = refine_proposals(candidates, scene.position, single_integrator(ctx.dt_s), cost, self.mppi, noise)
        return Refined(result.candidates, result.costs, result.actions)
