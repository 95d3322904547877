"""Library errors name config keys; the CLI shows each as the flag the user typed (imlectl/cli/flags.py)."""

from dataclasses import fields
from pathlib import Path

import pytest
import typer
import typer.core

from imlectl.cli import app, main
from imlectl.cli.flags import FLAGS, flag, message
from imlectl.errors import ArtifactError, ConfigError
from imlectl.evaluation.navigation import check_protocol
from imlectl.evaluation.options import task_options


def _options(command: typer.core.TyperCommand | typer.core.TyperGroup) -> set[str]:
    names = {opt for param in command.params for opt in (*param.opts, *param.secondary_opts)}
    if isinstance(command, typer.core.TyperGroup):
        for sub in command.commands.values():
            names |= _options(sub)
    return names


def test_an_error_lists_the_config_keys_it_names() -> None:
    error = ConfigError("`task` hopper needs `value` (a run from `imlectl train --model value`)")
    assert error.keys == ("task", "value")  # a command in backticks is no key
    assert ConfigError("train.steps must be > 0, got 0").keys == ()


def test_the_cli_writes_each_key_as_its_flag() -> None:
    assert message(ConfigError("`cost.radius` must be > 0, got -1")) == "--radius must be > 0, got -1"
    assert message(ConfigError("`num_candidates` must be > 0, got 0")) == "--candidates must be > 0, got 0"
    assert message(ArtifactError("x: already holds a run; pass `resume` to continue it or choose another `out`")) == (
        "x: already holds a run; pass --resume to continue it or choose another --out"
    )
    # a key no flag sets alone (a preset key, set with --set) is written as the key
    assert message(ConfigError("`train.lr` must be > 0")) == "train.lr must be > 0"
    assert flag("mppi.num_samples") == "--mppi num_samples" and flag("overrides") == "--set"


def test_library_errors_name_keys_and_the_cli_flags() -> None:
    with pytest.raises(ConfigError) as raised:
        check_protocol("replan", closed_loop=True)
    assert raised.value.keys == ("closed_loop", "rate", "protocol")
    assert "--" not in str(raised.value)
    assert (
        message(raised.value)
        == "--closed-loop replans at --rate on its own; it cannot be combined with --protocol replan"
    )
    with pytest.raises(ConfigError) as raised:
        task_options("maze2d-umaze", {"candidates": 4, "scenes": 3})
    assert message(raised.value) == "--scenes is a navigation (--task ucy) option; --task maze2d-umaze does not take it"


def test_every_flag_of_the_table_is_an_imlectl_option() -> None:
    options = _options(typer.main.get_command(app))
    missing = {key: f for key, f in FLAGS.items() if f.split()[0] not in options}
    assert not missing
    assert all(f.startswith("--") for f in FLAGS.values())


def test_the_error_line_names_the_flag(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["eval", "--planner", "straight", "--task", "ucy", "--data", str(tmp_path), "--scenes", "2",
              "--rate", "5", "--protocol", "replan", "--closed-loop", "--out", str(tmp_path / "e")])  # fmt: skip
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert exit_info.value.code == 2 and len(lines) == 1, lines
    assert lines[0] == "error: --closed-loop replans at --rate on its own; it cannot be combined with --protocol replan"


def test_every_option_field_of_eval_and_bench_has_its_flag_in_the_table() -> None:
    """The option groups' fields are the keys `given_options` names; each maps to an option of its command."""
    from imlectl.cli.bench import BENCH_MODES, bench
    from imlectl.cli.evaluate import evaluate
    from imlectl.evaluation.options import DOMAINS

    for command, groups in ((evaluate, DOMAINS), (bench, BENCH_MODES)):
        single = typer.Typer()
        single.command()(command)
        options = _options(typer.main.get_command(single))
        names = {f.name for group in groups.values() for f in fields(group)}
        assert names and {name: flag(name) for name in names if flag(name) not in options} == {}
