"""Configuration of `data prepare eth-ucy`: the paper's three horizon presets and the prepare config.

Presets (paper appendix, "Pedestrian Navigation (ETH/UCY)"): H 20 / 40 / 80 steps at dt 0.4 / 0.2 / 0.1 s,
all 8 s ahead. History: 3.2 s (8 steps at 0.4 s), the usual ETH/UCY observation length (8 observed,
12 predicted frames); the paper does not state its own. The Savitzky-Golay window spans 2.4 s in every
preset (7 / 13 / 25 samples) with a quadratic fit; the paper names no smoothing parameters.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Final

from imlectl.datasets.eth_ucy.source import RAW_DT_S, SCENES
from imlectl.errors import ConfigError


@dataclass(frozen=True)
class NavPreset:
    horizon: int  # H, future steps of a window
    dt_s: float  # seconds between steps
    history: int  # past steps before the current one
    smooth_window: int  # Savitzky-Golay window, in steps (odd)


NAV_PRESETS: Final[dict[str, NavPreset]] = {
    "nav-h20": NavPreset(horizon=20, dt_s=0.4, history=8, smooth_window=7),
    "nav-h40": NavPreset(horizon=40, dt_s=0.2, history=16, smooth_window=13),
    "nav-h80": NavPreset(horizon=80, dt_s=0.1, history=32, smooth_window=25),
}
DEFAULT_PRESET: Final[str] = "nav-h20"
HISTORY_S: Final[float] = 3.2  # history length when --dt differs from the preset's
SMOOTH_SPAN_S: Final[float] = 2.4  # Savitzky-Golay window span when --dt differs from the preset's
TRAIN_SCENES: Final[tuple[str, ...]] = ("eth", "hotel")  # paper V-B: train on (augmented) ETH
TEST_SCENES: Final[tuple[str, ...]] = ("univ", "zara1", "zara2")  # paper V-B: evaluate on UCY
COLLISION_RADII_M: Final[tuple[float, ...]] = (0.5, 0.7, 1.0)  # paper V-B metrics, and the 1 m constraint
SAFETY_RADIUS_M: Final[float] = 1.0  # the paper's conservative CBF constraint for reward weighting
# neighbours of a window: "capped" (ours: within neighbour_radius_m, the max_neighbours nearest) or "all" (every
# agent of the scene at the current step: trajdata's defaults, no distance and no count cap, as the peers use it)
NEIGHBOUR_RULES: Final[tuple[str, ...]] = ("capped", "all")
# which test windows may be drawn into the evaluation set: "clear-start" (ours: at least one neighbour, every
# neighbour at least eval_start_clearance_m away at the current step) or "none" (any test window)
EVAL_FILTERS: Final[tuple[str, ...]] = ("clear-start", "none")


@dataclass(frozen=True)
class PrepareConfig:
    train_scenes: tuple[str, ...] = TRAIN_SCENES  # scene names (keys of source.SCENES) of the train split
    test_scenes: tuple[str, ...] = TEST_SCENES  # scene names of the test split (the evaluation set)
    horizon: int = 20  # H, future steps per window
    dt_s: float = 0.4  # seconds per step; 0.4 s divided or multiplied by an integer (trajdata resamples)
    history: int = 8  # past steps of ego and neighbours before the current step
    neighbours: str = "capped"  # one of NEIGHBOUR_RULES
    neighbour_radius_m: float = 10.0  # capped neighbours: agents this close to the ego at the current step
    max_neighbours: int = 16  # capped neighbours: the nearest kept per window; fewer are padded and masked
    eval_scenes: int = 500  # size of the seeded evaluation set drawn from the test split
    eval_filter: str = "clear-start"  # one of EVAL_FILTERS
    eval_start_clearance_m: float = 1.0  # clear-start: eval windows start at least this far from every neighbour
    augment: int = 0  # augmented copies per train window (0: none)
    translate_m: float = 5.0  # augmentation: translation drawn uniformly in [-t, t]^2 metres
    smooth_prob: float = 1.0  # augmentation: probability that a copy's ego path is smoothed (docs/datasets.md)
    smooth_window: int = 7  # Savitzky-Golay window in steps (odd)
    smooth_polyorder: int = 2  # Savitzky-Golay polynomial order
    safety_radius_m: float = SAFETY_RADIUS_M  # radius r of the CBF labels and the safety return
    collision_radii_m: tuple[float, ...] = COLLISION_RADII_M  # radii of the per-window collision flags

    def __post_init__(self) -> None:
        for name in ("horizon", "history", "max_neighbours", "eval_scenes", "smooth_window"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"`{name}` must be > 0, got {getattr(self, name)}")
        for name in ("dt_s", "neighbour_radius_m", "safety_radius_m"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"`{name}` must be > 0, got {getattr(self, name)}")
        for name, known in (("neighbours", NEIGHBOUR_RULES), ("eval_filter", EVAL_FILTERS)):
            if getattr(self, name) not in known:
                raise ConfigError(f"`{name}` must be one of {', '.join(known)}, got {getattr(self, name)!r}")
        if self.eval_start_clearance_m < 0:
            raise ConfigError(f"`eval_start_clearance_m` must be >= 0, got {self.eval_start_clearance_m}")
        if self.augment < 0 or self.translate_m < 0:
            raise ConfigError(f"`augment` and translate_m must be >= 0, got {self.augment}, {self.translate_m}")
        if not 0 <= self.smooth_prob <= 1:
            raise ConfigError(f"`smooth_prob` must be in [0, 1], got {self.smooth_prob}")
        if self.smooth_window % 2 == 0 or self.smooth_polyorder >= self.smooth_window:
            raise ConfigError(f"smooth_window must be odd and > smooth_polyorder, got {self.smooth_window}")
        ratio = RAW_DT_S / self.dt_s
        if abs(ratio - round(ratio)) > 1e-9 and abs(1 / ratio - round(1 / ratio)) > 1e-9:
            raise ConfigError(
                f"`dt_s` must divide or be a multiple of {RAW_DT_S} s (trajdata resamples), got {self.dt_s}"
            )
        for split, scenes in (("`train_scenes`", self.train_scenes), ("`test_scenes`", self.test_scenes)):
            unknown = [name for name in scenes if name not in SCENES]
            if unknown:
                raise ConfigError(f"{split}: unknown scene(s) {', '.join(unknown)}; known: {', '.join(SCENES)}")
            if not scenes:
                raise ConfigError(f"{split} names no scene; known: {', '.join(SCENES)}")
        both = sorted(set(self.train_scenes) & set(self.test_scenes))
        if both:
            raise ConfigError(f"scene(s) {', '.join(both)} are in both `train_scenes` and `test_scenes`")

    @property
    def history_s(self) -> float:
        return round(self.history * self.dt_s, 9)

    @property
    def horizon_s(self) -> float:
        return round(self.horizon * self.dt_s, 9)

    def as_dict(self) -> dict[str, Any]:
        """The fields as plain values; the caps that a rule does not use are None (no neighbour cap under "all",
        no start clearance under eval filter "none")."""
        unused = {"neighbour_radius_m", "max_neighbours"} if self.neighbours == "all" else set()
        unused |= {"eval_start_clearance_m"} if self.eval_filter == "none" else set()
        return {f.name: None if f.name in unused else _plain(getattr(self, f.name)) for f in fields(self)}


def build_config(
    preset: str,
    *,
    horizon: int | None = None,
    dt_s: float | None = None,
    history: int | None = None,
    **values: Any,
) -> PrepareConfig:
    """A PrepareConfig from a preset, with explicit horizon / dt / history and other fields on top.

    When dt differs from the preset's, history and the smoothing window keep their durations in seconds.
    """
    if preset not in NAV_PRESETS:
        raise ConfigError(f"`preset`: unknown preset {preset!r}; known: {', '.join(NAV_PRESETS)}")
    base = NAV_PRESETS[preset]
    dt = base.dt_s if dt_s is None else dt_s
    if not dt > 0:
        raise ConfigError(f"`dt_s` must be > 0, got {dt}")
    same_dt = abs(dt - base.dt_s) < 1e-12
    if history is None:
        history = base.history if same_dt else max(1, round(HISTORY_S / dt))
    window = base.smooth_window if same_dt else round(SMOOTH_SPAN_S / dt) // 2 * 2 + 1
    return PrepareConfig(
        horizon=base.horizon if horizon is None else horizon,
        dt_s=dt,
        history=history,
        smooth_window=max(window, 3),
        **values,
    )


def parse_scenes(text: str) -> tuple[str, ...]:
    """'eth, hotel' -> ('eth', 'hotel')."""
    return tuple(name.strip().lower() for name in text.split(",") if name.strip())


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value
