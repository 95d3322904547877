"""What `imlectl data inspect` reports about an `eth-ucy-windows` artifact (plain data; the CLI renders it)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from imlectl.artifacts import read_manifest, read_table
from imlectl.artifacts.manifest import check_schema
from imlectl.control.reward_weights import summarize_weights
from imlectl.datasets.eth_ucy.labels import collision_column
from imlectl.datasets.eth_ucy.prepare import INDEX_FILE, NAV_WINDOWS_KIND, NAV_WINDOWS_SCHEMA_VERSION

LABEL_COLUMNS = ("min_clearance_gt_m", "min_clearance_cv_m", "safety_return", "safety_return_cv", "clf_return")


def summarize_eth_ucy_windows(path: Path) -> dict[str, Any]:
    """Windows per scene, share clear at the safety radius per group, collision rates and label statistics.

    Rigid copies have exactly their originals' clearances, so the smoothed copies are also compared with
    their own originals ("paired").
    """
    path = Path(path)
    manifest = read_manifest(path, NAV_WINDOWS_KIND)
    check_schema(path, manifest, NAV_WINDOWS_SCHEMA_VERSION)
    index = read_table(path / INDEX_FILE).to_pandas()
    radius = float(manifest.config["safety_radius_m"])
    radii = [float(r) for r in manifest.config["collision_radii_m"]]
    per_scene = (
        index.groupby(["split", "scene_set", "scene"], sort=True)
        .agg(windows=("window_id", "size"), original=("augmented", lambda a: int((~a).sum())))
        .reset_index()
    )
    train = index[index["split"] == "train"]
    copies = train[train["augmented"]]
    by_id = index.set_index("window_id")
    subsets = {
        "train, original": train[~train["augmented"]],
        "train, augmented, rigid only": copies[~copies["smoothed"]],
        "train, augmented, smoothed": copies[copies["smoothed"]],
        "  their originals (paired)": by_id.loc[copies.loc[copies["smoothed"], "source_window"].to_numpy()],
        "train, all": train,
        "test (eval set)": index[index["split"] == "test"],
    }
    groups = {}
    for name, rows in subsets.items():
        groups[name] = {
            "windows": len(rows),
            "clear": float((rows["min_clearance_gt_m"] >= radius).mean()) if len(rows) else float("nan"),
            **{
                f"collision {r:g} m": float(rows[collision_column(r)].mean()) if len(rows) else float("nan")
                for r in radii
            },
        }
    labels = {
        split: {column: summarize_weights(_finite(rows[column].to_numpy())) for column in LABEL_COLUMNS}
        for split, rows in index.groupby("split", sort=False)
    }
    return {
        "config": manifest.config,
        "safety_radius_m": radius,
        "per_scene": per_scene.to_dict("records"),
        "groups": groups,
        "labels": labels,
    }


def _finite(values: np.ndarray) -> np.ndarray:
    """Drop +inf clearances (windows without any neighbour); keep at least one value."""
    finite = values[np.isfinite(values)]
    return finite if finite.size else np.array([np.nan])
