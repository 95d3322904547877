"""The IMLE planner on ONNX Runtime: the exported generator, numpy and onnxruntime only, no torch.

This module is the Maze2D one and what every exported file shares (the session, the metadata record and its
`graph`, the numpy normaliser, the seeding); a navigation run's exported plan runs in imlectl/planners/onnx_nav.py.

For a robot that runs `imlectl export onnx` files (docs/deploy.md). Same semantics as `IMLEPlanner`
(imlectl/planners/imle.py; paper imle_gmpc.tex section IV-D): normalise start and goal with the
normaliser's observation slice, run K candidates per problem from standard-normal latents through one
forward pass, unnormalise, and pick the candidate whose first and last observations are nearest the
start and the goal. Everything a planner needs besides the graph (dimensions, normaliser, default K)
is read from the model's `metadata_props` under the key `imlectl` (written by imlectl/export/onnx.py).

Deviations from `IMLEPlanner`, and why:
- Latents come from a numpy `Generator`, so the same seed gives different draws than torch's; feeding
  the same latents (`plan_with_latents`) gives the same plan. An object with `initial_seed()` (the
  `torch.Generator` the evaluation loop passes) seeds one numpy Generator the first time it is passed, and
  that Generator advances on every later plan with it (a receding-horizon loop gets fresh latents at every
  plan), so evaluation stays seeded without this module importing torch.
- The normaliser (Diffuser's LimitsNormalizer, imlectl/datasets/normalization.py) is re-done here in
  numpy with the same formula and epsilon, because that module imports torch.
- Latent, condition and output buffers are allocated once per batch shape and bound to the session
  (ONNX Runtime I/O binding), so a real-time loop at a fixed batch allocates only the returned plan.
- Float32 inputs and outputs, the exported graph's; an int8 export (imlectl/export/quantize.py) has the same.
- Its own `plan` skeleton, not the torch planners' core (imlectl/planners/generator.py `GeneratorPlanner`):
  that module imports torch.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, Protocol, runtime_checkable

import numpy as np

from imlectl.errors import ArtifactError, ConfigError
from imlectl.planners.base import Plan, PlanContext, PlanTimings

if TYPE_CHECKING:
    import onnxruntime

METADATA_KEY: Final = "imlectl"  # metadata_props key of the JSON below
METADATA_SCHEMA_VERSION: Final = 1
ONNX_PLANNER_NAME: Final = "imle-onnx"  # the planner of every exported file, chosen by its metadata's `graph`
GENERATOR_GRAPH: Final = "generator"  # `graph` of the Maze2D generator's file (this module); files without one
NAV_PLAN_GRAPH: Final = "navigation-plan"  # `graph` of a navigation run's whole plan (imlectl/planners/onnx_nav.py)
QUANTIZATION_KEY: Final = "imlectl.quantization"  # metadata_props key of an int8 file's record (export/quantize.py)
INPUT_LATENTS: Final = "z"  # (N, latent_dim, H) standard-normal latents
INPUT_CONDITION: Final = "cond"  # (N, condition_dim) normalised (start, goal)
OUTPUT_TRAJECTORY: Final = "trajectory"  # (N, H, D) normalised trajectories
_EPS: Final = 1e-6  # as LimitsNormalizer's
_DEPLOY_HINT: Final = "install the deploy extra in its own environment: pip install 'imlectl[deploy]' (docs/deploy.md)"


@runtime_checkable
class SupportsInitialSeed(Protocol):
    """A seeded generator of another library (torch.Generator) whose seed we can reuse."""

    def initial_seed(self) -> int: ...


@dataclass(frozen=True)
class ExportedModelInfo:
    """What an exported .onnx generator says about itself: everything a planner needs without torch."""

    family: str  # "imle"
    env: str  # dataset env, e.g. "maze2d-umaze-v1"
    observation_dim: int  # O
    transition_dim: int  # D (observation then action)
    condition_dim: int  # C = 2 O (start, goal)
    latent_dim: int
    horizon: int  # H
    normalizer_low: np.ndarray  # (D,) raw units
    normalizer_high: np.ndarray  # (D,)
    step: int  # training step of the exported checkpoint
    num_candidates: int  # default K per plan
    imlectl_version: str  # of the exporter
    source: dict[str, str]  # {"path", "sha256"} of the checkpoint manifest

    def as_dict(self) -> dict[str, Any]:
        return {
            "schema_version": METADATA_SCHEMA_VERSION,
            "graph": GENERATOR_GRAPH,
            "family": self.family,
            "env": self.env,
            "observation_dim": self.observation_dim,
            "transition_dim": self.transition_dim,
            "condition_dim": self.condition_dim,
            "latent_dim": self.latent_dim,
            "horizon": self.horizon,
            "normalizer": {"low": self.normalizer_low.tolist(), "high": self.normalizer_high.tolist()},
            "checkpoint_step": self.step,
            "num_candidates": self.num_candidates,
            "imlectl_version": self.imlectl_version,
            "source": self.source,
        }

    def to_json(self) -> str:
        return json.dumps(self.as_dict(), sort_keys=True)

    @classmethod
    def from_record(cls, record: dict[str, Any], where: str) -> ExportedModelInfo:
        """From the metadata record (`graph_metadata`); `where` names the file in the one-line error."""
        try:
            norm = record["normalizer"]
            return cls(
                family=str(record["family"]),
                env=str(record["env"]),
                observation_dim=int(record["observation_dim"]),
                transition_dim=int(record["transition_dim"]),
                condition_dim=int(record["condition_dim"]),
                latent_dim=int(record["latent_dim"]),
                horizon=int(record["horizon"]),
                normalizer_low=np.asarray(norm["low"], np.float32),
                normalizer_high=np.asarray(norm["high"], np.float32),
                step=int(record["checkpoint_step"]),
                num_candidates=int(record["num_candidates"]),
                imlectl_version=str(record["imlectl_version"]),
                source=dict(record.get("source", {})),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ArtifactError(f"{where}: malformed imlectl metadata ({exc!r})") from None


def graph_metadata(session: onnxruntime.InferenceSession, where: str) -> dict[str, Any]:
    """The imlectl metadata record of a session's model (`metadata_record`)."""
    text = session.get_modelmeta().custom_metadata_map.get(METADATA_KEY)
    if text is None:
        raise ArtifactError(f"{where}: no imlectl metadata; export it with `imlectl export onnx`")
    return metadata_record(text, where)


def metadata_record(text: str, where: str) -> dict[str, Any]:
    """An exported file's imlectl metadata JSON as a record, its schema version checked; its `graph` says which
    graph it is (GENERATOR_GRAPH, also for files written before `graph` was, or NAV_PLAN_GRAPH). The
    AOTInductor package (imlectl/export/aoti.py) holds the same JSON."""
    try:
        record = json.loads(text)
        version = int(record["schema_version"])
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise ArtifactError(f"{where}: malformed imlectl metadata ({exc!r})") from None
    if version != METADATA_SCHEMA_VERSION:
        raise ArtifactError(f"{where}: imlectl metadata schema {version}, this imlectl reads {METADATA_SCHEMA_VERSION}")
    return record | {"graph": record.get("graph", GENERATOR_GRAPH)}


def limits_scale(low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """LimitsNormalizer's scale (imlectl/datasets/normalization.py, which imports torch): max(high - low, eps)."""
    return np.maximum(high - low, _EPS)


def limits_normalize(x: np.ndarray, low: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """LimitsNormalizer.normalize in numpy: 2 (x - low) / scale - 1, with `limits_scale`'s scale."""
    return (2.0 * (x - low) / scale - 1.0).astype(np.float32)


class NumpyRandom:
    """The numpy Generator an ONNX planner's plan draws from: its own (seeded with `seed`), the numpy one passed,
    or the one a foreign generator with `initial_seed()` (torch's) seeded when first passed, kept so that its
    draws advance from plan to plan (module docstring)."""

    def __init__(self, seed: int | None = None):
        self._rng = np.random.default_rng(seed)
        self._seeded_by: SupportsInitialSeed | None = None  # the last foreign generator passed
        self._seeded_rng = self._rng  # the numpy Generator it seeded

    def generator(self, generator: np.random.Generator | SupportsInitialSeed | None) -> np.random.Generator:
        if generator is None:
            return self._rng
        if isinstance(generator, np.random.Generator):
            return generator
        if not isinstance(generator, SupportsInitialSeed):
            raise TypeError(f"generator must be a numpy Generator, got {type(generator).__name__}")
        if generator is not self._seeded_by:
            self._seeded_by, self._seeded_rng = generator, np.random.default_rng(generator.initial_seed())
        return self._seeded_rng


def _onnxruntime() -> Any:
    try:
        import onnxruntime
    except ImportError:
        raise ConfigError(f"onnxruntime is not installed; {_DEPLOY_HINT}") from None
    return onnxruntime


def create_session(
    model: str | Path | bytes, *, threads: int = 1, providers: Sequence[str] = ("CPUExecutionProvider",)
) -> onnxruntime.InferenceSession:
    """An ONNX Runtime session: `threads` intra-op threads, one inter-op thread, all graph optimisations."""
    ort = _onnxruntime()
    if threads <= 0:
        raise ConfigError(f"ONNX Runtime threads must be > 0, got {threads}")
    where = "<in-memory model>" if isinstance(model, bytes) else str(model)
    if not isinstance(model, bytes):
        path = Path(model)
        if not path.is_file():
            raise ArtifactError(f"{path}: no such ONNX file")
        model = str(path)
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    # Idle intra-op threads would otherwise spin and starve torch or the control loop sharing the cores.
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    try:
        return ort.InferenceSession(model, sess_options=options, providers=list(providers))
    except Exception as exc:  # onnxruntime raises its own exception types, not importable without it
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ArtifactError(f"{where}: not a loadable ONNX model ({first})") from None


def session_info(session: onnxruntime.InferenceSession, where: str) -> ExportedModelInfo:
    """The imlectl metadata of a session's Maze2D generator, checked against its inputs and outputs."""
    record = graph_metadata(session, where)
    if record["graph"] != GENERATOR_GRAPH:
        raise ConfigError(
            f"{where}: the exported plan of a navigation run ({record.get('env')}); it plans navigation "
            "(`imlectl eval --task ucy`, `imlectl serve`)"
        )
    info = ExportedModelInfo.from_record(record, where)
    inputs = {arg.name: arg.shape for arg in session.get_inputs()}
    outputs = {arg.name: arg.shape for arg in session.get_outputs()}
    expected_inputs = {INPUT_LATENTS: [info.latent_dim, info.horizon], INPUT_CONDITION: [info.condition_dim]}
    expected_outputs = {OUTPUT_TRAJECTORY: [info.horizon, info.transition_dim]}
    for found, expected in ((inputs, expected_inputs), (outputs, expected_outputs)):
        for name, tail in expected.items():
            if name not in found or list(found[name][1:]) != tail:
                raise ArtifactError(
                    f"{where}: graph {name!r} has shape {found.get(name)}, the metadata says (batch, "
                    f"{', '.join(map(str, tail))})"
                )
    return info


def quantization_record(metadata: dict[str, str]) -> dict[str, Any] | None:
    """The quantization record of a model's custom metadata map (ONNX Runtime's), or None for a float32 one."""
    text = metadata.get(QUANTIZATION_KEY)
    return None if text is None else json.loads(text)


def read_onnx_info(path: Path) -> ExportedModelInfo:
    """The metadata of an exported .onnx file (loads it into ONNX Runtime to read it)."""
    return session_info(create_session(path), str(path))


class OnnxIMLEPlanner:
    """Goal-conditioned IMLE planner running an exported generator on ONNX Runtime (numpy in and out)."""

    name = ONNX_PLANNER_NAME

    def __init__(
        self,
        model: str | Path | bytes,
        *,
        num_candidates: int | None = None,
        threads: int = 1,
        seed: int | None = None,
        providers: Sequence[str] = ("CPUExecutionProvider",),
    ):
        """`model`: an .onnx path (or its bytes); `num_candidates` K (default: the file's); `threads`
        intra-op threads; `seed` for the latents of plans called without a generator."""
        where = "<in-memory model>" if isinstance(model, bytes) else str(model)
        self.session = create_session(model, threads=threads, providers=providers)
        self.info = session_info(self.session, where)
        self.quantization = quantization_record(self.session.get_modelmeta().custom_metadata_map)  # None: float32
        if self.info.family != "imle":
            raise ConfigError(f"{where}: a {self.info.family} model; planner {self.name!r} needs an imle one")
        if num_candidates is not None and num_candidates <= 0:
            raise ConfigError(f"`num_candidates` must be > 0, got {num_candidates}")
        self.num_candidates = num_candidates or self.info.num_candidates
        self.threads = threads
        self._random = NumpyRandom(seed)
        obs = self.info.observation_dim
        low, high = self.info.normalizer_low, self.info.normalizer_high
        self._low, self._scale = low, limits_scale(low, high)  # (D,)
        self._obs_low, self._obs_scale = self._low[:obs], self._scale[:obs]
        self._batch = -1  # batch B the buffers below are bound for
        self._latents = np.empty(0, np.float32)
        self._cond = np.empty(0, np.float32)
        self._output = np.empty(0, np.float32)
        self._binding = self.session.io_binding()

    def reset(self) -> None:
        """Stateless: nothing to reset."""

    def plan(self, ctx: PlanContext, *, generator: np.random.Generator | SupportsInitialSeed | None = None) -> Plan:
        """Plan for ctx.observation (B, O) to ctx.goal (B, O) from K standard-normal latents per problem."""
        start = time.perf_counter()
        batch = self._check(ctx)
        self._bind(batch)
        self._random.generator(generator).standard_normal(out=self._latents, dtype=np.float32)
        return self._plan(ctx, batch, start)

    def plan_with_latents(self, ctx: PlanContext, latents: np.ndarray) -> Plan:
        """Plan from given latents, (B, K, latent_dim, H) or (B K, latent_dim, H) with row b K + k for
        problem b, candidate k: the layout of `IMLEGenerator.generate`'s draws, so the same latents give
        the torch planner's plan."""
        start = time.perf_counter()
        batch = self._check(ctx)
        self._bind(batch)
        try:
            self._latents[...] = np.asarray(latents, np.float32).reshape(self._latents.shape)
        except ValueError:
            raise ValueError(f"latents of shape {np.shape(latents)}, need {self._latents.shape}") from None
        return self._plan(ctx, batch, start)

    def _check(self, ctx: PlanContext) -> int:
        if ctx.goal is None:
            raise ValueError("the IMLE Maze2D planner needs a goal")
        obs = self.info.observation_dim
        if ctx.observation.ndim != 2 or ctx.observation.shape[1] != obs or ctx.goal.shape != ctx.observation.shape:
            raise ValueError(
                f"observation and goal must be (B, {obs}), got {ctx.observation.shape} and {ctx.goal.shape}"
            )
        return ctx.observation.shape[0]

    def _bind(self, batch: int) -> None:
        """(Re)allocate the latent, condition and output buffers for batch B and bind them to the session."""
        if batch == self._batch:
            return
        rows, info = batch * self.num_candidates, self.info
        self._latents = np.empty((rows, info.latent_dim, info.horizon), np.float32)
        self._cond = np.empty((rows, info.condition_dim), np.float32)
        self._output = np.empty((rows, info.horizon, info.transition_dim), np.float32)
        self._binding.clear_binding_inputs()
        self._binding.clear_binding_outputs()
        for name, array in ((INPUT_LATENTS, self._latents), (INPUT_CONDITION, self._cond)):
            self._binding.bind_input(name, "cpu", 0, np.float32, list(array.shape), array.ctypes.data)
        self._binding.bind_output(
            OUTPUT_TRAJECTORY, "cpu", 0, np.float32, list(self._output.shape), self._output.ctypes.data
        )
        self._batch = batch

    def _plan(self, ctx: PlanContext, batch: int, start: float) -> Plan:
        assert ctx.goal is not None
        k, obs = self.num_candidates, self.info.observation_dim
        cond = np.concatenate([self._normalize_obs(ctx.observation), self._normalize_obs(ctx.goal)], 1)
        self._cond.reshape(batch, k, -1)[...] = cond[:, None]  # repeat_interleave: row b K + k
        self.session.run_with_iobinding(self._binding)
        normalised = self._output.reshape(batch, k, self.info.horizon, self.info.transition_dim)
        candidates = ((normalised + 1.0) * 0.5 * self._scale + self._low).astype(np.float32)  # a fresh array
        generated = time.perf_counter()
        first_gap = np.linalg.norm(candidates[:, :, 0, :obs] - ctx.observation[:, None], axis=-1)
        last_gap = np.linalg.norm(candidates[:, :, -1, :obs] - ctx.goal[:, None], axis=-1)
        costs = first_gap + last_gap
        best = costs.argmin(axis=1)
        trajectory = candidates[np.arange(batch), best]
        done = time.perf_counter()
        return Plan(
            trajectory, candidates, costs, PlanTimings((generated - start) * 1e3, 0.0, (done - generated) * 1e3)
        )

    def _normalize_obs(self, x: np.ndarray) -> np.ndarray:
        return limits_normalize(x, self._obs_low, self._obs_scale)
