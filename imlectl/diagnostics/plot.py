"""`diagnostics.png`: the per-window diagnostics of `imlectl diagnose` as histograms (matplotlib Agg)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def plot_diagnostics(
    path: Path,
    table: dict[str, list],
    config: dict[str, Any],
    weight_curve: tuple[np.ndarray, np.ndarray] | None,
) -> None:
    """Panels: the candidates' first-action std, the first-action error by window group, the min-of-K MSE, and
    where they apply the mean weight by episode step (`weight_curve`: every window's first step in its episode and
    its weight), the Maze2D per-step displacement of plans against the data's, and the navigation candidates'
    path spread in metres."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    maze2d = table["plan_max_step"][0] is not None
    navigation = table["path_spread_end_m"][0] is not None
    panels = 3 + (weight_curve is not None) + maze2d + navigation
    figure = Figure(figsize=(4 * panels, 3.4), dpi=100)
    axes = list(figure.subplots(1, panels))
    groups = np.asarray(table["group"])
    k = config["num_candidates"]
    axes[0].hist(table["first_action_std"], bins=30, color="tab:blue")
    axes[0].set(title=f"first-action std over K = {k}", xlabel="std (normalised)", ylabel="windows")
    errors = np.asarray(table["first_action_error"])
    for group in dict.fromkeys(groups.tolist()):
        chosen = errors[groups == group]
        axes[1].hist(chosen, bins=np.histogram_bin_edges(errors, 30), alpha=0.6, label=f"{group} ({len(chosen)})")
    axes[1].set(title="first-action error", xlabel="squared L2 (normalised)")
    axes[1].legend(fontsize=8)
    axes[2].hist(table["min_of_k_mse"], bins=30, color="tab:green")
    axes[2].set(title=f"min-of-{k} MSE to the windows", xlabel="MSE (normalised)")
    next_axis = 3
    if weight_curve is not None:
        offsets, weights = weight_curve
        sums, counts = np.bincount(offsets, weights=weights), np.bincount(offsets)
        steps = np.flatnonzero(counts)
        axes[next_axis].plot(steps, sums[steps] / counts[steps], color="tab:blue", linewidth=1)
        axes[next_axis].axhline(float(weights.mean()), color="tab:gray", linestyle="--", linewidth=1, label="all")
        axes[next_axis].set(title="mean weight by episode step", xlabel="window's first step", ylabel="weight")
        axes[next_axis].legend(loc="lower right", fontsize=8)
        next_axis += 1
    if maze2d:
        bins = np.histogram_bin_edges(table["plan_max_step"] + table["data_max_step"], 40)
        for column, label in (("plan_max_step", "plans"), ("data_max_step", "data windows")):
            axes[next_axis].hist(table[column], bins=bins, alpha=0.6, label=label)
        axes[next_axis].set(title="largest per-step displacement", xlabel="grid units per step")
        axes[next_axis].legend(fontsize=8)
    if navigation:
        bins = np.histogram_bin_edges(table["path_spread_mid_m"] + table["path_spread_end_m"], 30)
        for column, label in (("path_spread_mid_m", "mid-horizon"), ("path_spread_end_m", "last step")):
            axes[-1].hist(table[column], bins=bins, alpha=0.6, label=label)
        axes[-1].set(title=f"path spread over K = {k}", xlabel="m")
        axes[-1].legend(fontsize=8)
    figure.suptitle(f"{config['env']} · step {config['checkpoint_step']} · {config['reference']}", fontsize=9)
    figure.tight_layout()
    figure.savefig(path, format="png", metadata={"Software": None})
