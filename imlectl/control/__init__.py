"""Costs and certificates for planning: control barrier and Lyapunov functions, reward weights.

`cbf` and `clf` are pure array functions that take numpy arrays or torch tensors alike (with any leading
batch dimensions), so the same code labels datasets and scores planner candidates. `reward_weights`
turns per-window returns into the paper's per-sample loss weights; `weights_artifact` writes them.
"""
