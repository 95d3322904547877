"""`imlectl serve`: the navigation planner as a ZeroMQ service, or (`--replay`) a load generator against one."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from imlectl.cli.console import console, progress_bar
from imlectl.cli.options import FASTEST, Seed, Threads, configure_compute, runtime_note

if TYPE_CHECKING:
    from imlectl.client import PlanClient
    from imlectl.control.nav_cost_config import NavCostConfig
    from imlectl.models.runtime import Runtime
    from imlectl.planners.nav_base import NavigationPlanner
    from imlectl.serve.server import ServeConfig

SERVER = "Server"
REPLAY = "Replay (load generator)"
RUNTIME = "How the planner runs"


def serve(
    planner: Annotated[
        str,
        typer.Option(
            "--planner",
            help="A navigation planner: imle-mppi, imle, mppi, straight, cobl, cfm-nav, ...; imle-onnx for an "
            "exported plan (.onnx), which serves without torch.",
        ),
    ] = "imle-mppi",
    checkpoint: Annotated[
        Path | None,
        typer.Option(
            "--checkpoint",
            help="Run folder from `imlectl train` (not for straight, mppi), or a navigation plan from "
            "`imlectl export onnx` (.onnx).",
        ),
    ] = None,
    rate: Annotated[
        float, typer.Option("--rate", help="Requests per second; the deadline of a reply is 1 / rate.")
    ] = 50.0,
    bind: Annotated[
        str, typer.Option("--bind", help="ZeroMQ endpoint to listen on.", rich_help_panel=SERVER)
    ] = "tcp://127.0.0.1:5555",
    candidates: Annotated[
        int | None,
        typer.Option("--candidates", "--batch", help="K: candidate trajectories per plan (default: the checkpoint's)."),
    ] = None,
    radius: Annotated[float, typer.Option("--radius", help="Safety radius of the planning cost (m).")] = 0.5,
    horizon: Annotated[
        int | None,
        typer.Option("--horizon", help="Plan steps, for planners without a checkpoint.", show_default="20"),
    ] = None,
    dt: Annotated[
        float | None,
        typer.Option("--dt", help="Seconds per plan step, for planners without a checkpoint.", show_default="0.4"),
    ] = None,
    cost: Annotated[
        list[str] | None, typer.Option("--cost", help="A cost weight, e.g. --cost clearance_weight=50 (repeatable).")
    ] = None,
    mppi: Annotated[
        list[str] | None,
        typer.Option("--mppi", help="For planners that refine with MPPI: a setting, e.g. --mppi num_samples=32."),
    ] = None,
    max_request_bytes: Annotated[
        int, typer.Option("--max-request-bytes", help="Larger requests get an error reply.", rich_help_panel=SERVER)
    ] = 256 * 1024,
    metrics_every: Annotated[
        float, typer.Option("--metrics-every", help="Seconds between metrics lines.", rich_help_panel=SERVER)
    ] = 5.0,
    foxglove: Annotated[
        bool,
        typer.Option("--foxglove", help="Publish every plan live to Foxglove (WebSocket).", rich_help_panel=SERVER),
    ] = False,
    foxglove_port: Annotated[
        int, typer.Option("--foxglove-port", help="Port of the Foxglove WebSocket server.", rich_help_panel=SERVER)
    ] = 8765,
    replay: Annotated[
        Path | None,
        typer.Option(
            "--replay",
            help="Instead of serving: replay this eth-ucy-windows artifact's evaluation scenes against the server at "
            "--connect, in real time at --rate.",
            rich_help_panel=REPLAY,
        ),
    ] = None,
    connect: Annotated[
        str, typer.Option("--connect", help="The server's endpoint.", rich_help_panel=REPLAY)
    ] = "tcp://127.0.0.1:5555",
    requests: Annotated[int, typer.Option("--requests", help="Plan requests to send.", rich_help_panel=REPLAY)] = 10000,
    scenes: Annotated[
        int, typer.Option("--scenes", help="Evaluation scenes to cycle through.", rich_help_panel=REPLAY)
    ] = 500,
    timeout: Annotated[
        float, typer.Option("--timeout", help="Seconds to wait for a reply.", rich_help_panel=REPLAY)
    ] = 1.0,
    wait: Annotated[
        float,
        typer.Option("--wait", help="Seconds to wait for the server to answer a first ping.", rich_help_panel=REPLAY),
    ] = 120.0,
    out: Annotated[
        Path | None, typer.Option("--out", help="JSON file for the replay's summary.", rich_help_panel=REPLAY)
    ] = None,
    dtype: Annotated[
        str | None,
        typer.Option("--dtype", help="fp32, bf16 or mixed.", show_default=FASTEST, rich_help_panel=RUNTIME),
    ] = None,
    graph: Annotated[
        str | None,
        typer.Option(
            "--graph", help="eager or compiled (needs a C++ compiler).", show_default=FASTEST, rich_help_panel=RUNTIME
        ),
    ] = None,
    layout: Annotated[
        str | None,
        typer.Option(
            "--layout",
            help="channels-first, channels-last or time-major.",
            show_default=FASTEST,
            rich_help_panel=RUNTIME,
        ),
    ] = None,
    device: Annotated[str, typer.Option("--device", help="cpu or cuda.", rich_help_panel=RUNTIME)] = "cpu",
    seed: Seed = 0,
    threads: Threads = 0,
) -> None:
    """Serve plans to a robot over ZeroMQ (JSON messages, docs/deploy.md): each request gets a plan within
    1 / --rate, or the previous plan shifted and flagged stale. SIGTERM or Ctrl-C stop it. With --replay, drive
    recorded UCY scenes against a running server and report its rate, round-trip latency and misses."""
    from imlectl.errors import ConfigError

    if not rate > 0:
        raise ConfigError(f"--rate must be > 0, got {rate}")
    if replay is not None:
        _replay(replay, connect, rate, requests, scenes, timeout, wait, out)
        return
    from imlectl.control.nav_cost_config import cost_config
    from imlectl.serve.server import ServeConfig

    config = ServeConfig(bind, rate, max_request_bytes, metrics_every)  # validated before the planner loads
    weights, settings = cost_config(list(cost or ())), tuple(mppi or ())
    if checkpoint is not None and checkpoint.suffix == ".onnx":  # without torch (docs/deploy.md)
        configure_compute(threads, torch_threads=False)
        onnx_runtime = (dtype or "fp32", layout or "channels-first", device)
        built = _onnx_planner(planner, checkpoint, candidates, onnx_runtime, weights, settings, threads)
    else:
        from imlectl.models.fastest import choose_runtime, network_has_attention
        from imlectl.planners.registry import NAVIGATION, planner_spec

        # validated before the planner loads; unset settings by the default rule
        has_graph = planner_spec(planner).compiled_graph
        attention = has_graph and network_has_attention(checkpoint)
        runtime = choose_runtime(dtype, graph, layout, device, has_graph, NAVIGATION, attention)
        configure_compute(threads)
        built = _torch_planner(planner, checkpoint, candidates, runtime, weights, settings, seed)
    _serve(built, planner, radius, horizon, dt, config, foxglove_port if foxglove else None, seed)


def _onnx_planner(
    planner_name: str,
    checkpoint: Path,
    candidates: int | None,
    runtime: tuple[str, str, str],
    cost: NavCostConfig,
    mppi: tuple[str, ...],
    threads: int,
) -> NavigationPlanner:
    """The exported plan's planner, built without importing torch; `runtime` (dtype, layout, device) checked."""
    from imlectl.planners.nav_base import NavigationPlanner
    from imlectl.planners.onnx_nav import check_onnx_runtime, load_onnx_planner

    check_onnx_runtime(planner_name, *runtime)
    built = load_onnx_planner(planner_name, checkpoint, candidates, threads=threads or 1, cost=cost, mppi=mppi)
    assert isinstance(built, NavigationPlanner)  # given a cost, it refuses a Maze2D file
    return built


def _torch_planner(
    planner_name: str,
    checkpoint: Path | None,
    candidates: int | None,
    runtime: Runtime,
    cost: NavCostConfig,
    mppi: tuple[str, ...],
    seed: int,
) -> NavigationPlanner:
    import torch

    from imlectl.errors import ConfigError
    from imlectl.planners.nav_base import NavigationPlanner
    from imlectl.planners.registry import NAVIGATION, build_planner, planner_spec, planners_for

    spec = planner_spec(planner_name)
    if NAVIGATION not in spec.domains:
        known = ", ".join(planners_for(NAVIGATION))
        raise ConfigError(f"--planner {planner_name} does not plan navigation; serve takes {known}")
    if runtime.dtype == "int8":
        raise ConfigError("serve runs no int8 networks (they need calibration windows); --dtype int8 is eval's")
    if spec.compiled_graph:  # the server compiles before it binds: say why it takes a while
        console.print(runtime_note(runtime), highlight=False)
    torch.manual_seed(seed)
    built = build_planner(planner_name, checkpoint, candidates, runtime, cost=cost, mppi=mppi)
    assert isinstance(built, NavigationPlanner)  # every NAVIGATION planner is one (planners/registry.py)
    return built


def _serve(
    built: NavigationPlanner,
    planner_name: str,
    radius: float,
    horizon: int | None,
    dt: float | None,
    config: ServeConfig,
    foxglove_port: int | None,
    seed: int,
) -> None:
    from imlectl.serve.server import PlanServer
    from imlectl.serve.session import open_session

    session = open_session(built, horizon=horizon, dt_s=dt, radius_m=radius, seed=seed)
    listener = None
    if foxglove_port is not None:
        from imlectl.serve.live import LiveView

        listener = LiveView("127.0.0.1", foxglove_port, radius)
        console.print(f"Foxglove: connect to ws://127.0.0.1:{listener.port}")
    server = PlanServer(session, config, log=lambda line: console.print(line, highlight=False), listener=listener)
    server.install_signal_handlers()
    console.print(
        f"[green]serving[/green] {planner_name} (K {built.num_candidates}, H {session.horizon}, dt {session.dt_s:g} s) "
        f"on {server.address} at {config.rate_hz:g} Hz; SIGTERM or Ctrl-C stops"
    )
    try:
        totals = server.serve_forever()
    finally:
        if listener is not None:
            listener.close()
    console.print(
        f"stopped: {totals.total_plans} plans, {totals.total_stale} stale, {totals.total_late} late, "
        f"{totals.total_errors} errors"
    )


def _wait_for_server(client: PlanClient, seconds: float) -> dict:
    """The server's pong, pinging until it answers (it warms its planner up before it binds); ConfigError after
    `seconds`."""
    import time

    from imlectl.errors import ConfigError

    give_up = time.monotonic() + seconds
    while True:
        try:
            return client.ping()
        except TimeoutError:
            if time.monotonic() > give_up:
                raise ConfigError(f"no server answers at {client.address} (start one with `imlectl serve`)") from None


def _replay(
    windows: Path,
    connect: str,
    rate: float,
    requests: int,
    scenes: int,
    timeout: float,
    wait: float,
    out: Path | None,
) -> None:
    import json

    from imlectl.artifacts import atomic_file
    from imlectl.client import PlanClient
    from imlectl.errors import ConfigError
    from imlectl.evaluation.navigation import load_eval_scenes
    from imlectl.serve.replay import replay

    if requests < 1 or not timeout > 0 or wait < 0:
        raise ConfigError(f"--requests must be >= 1, --timeout > 0 and --wait >= 0, got {requests}, {timeout}, {wait}")
    data = load_eval_scenes(windows, scenes)
    with PlanClient(connect, timeout_ms=int(timeout * 1000)) as client:
        server = _wait_for_server(client, wait)
        if server["horizon"] != data.horizon or abs(server["dt"] - data.dt_s) > 1e-9:
            raise ConfigError(
                f"the server plans H {server['horizon']} at dt {server['dt']:g} s; {windows} has H {data.horizon} "
                f"at dt {data.dt_s:g} s"
            )
        with progress_bar(f"replaying {len(data)} scenes against {connect}", requests) as advance:
            summary = replay(client, data, rate, requests, progress=advance)
    console.print(
        f"[green]replay[/green] {summary.requests} requests over {summary.scenes} scenes: achieved "
        f"{summary.achieved_hz:.1f} Hz of {rate:g}, round trip p50 {summary.round_trip_p50_ms:.2f} ms p99 "
        f"{summary.round_trip_p99_ms:.2f} ms (server p50 {summary.server_p50_ms:.2f} ms), {summary.late} late, "
        f"{summary.stale} stale, {summary.errors} errors"
    )
    if out is not None:
        record = summary.record() | {"planner": server["planner"], "candidates": server["candidates"]}
        with atomic_file(out, ".json", [windows]) as tmp:
            tmp.write_text(json.dumps(record, indent=2))
        console.print(f"-> {out}")


def register(app: typer.Typer) -> None:
    app.command("serve")(serve)
