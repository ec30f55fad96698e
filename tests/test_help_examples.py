"""Every command's --help shows at least one example, and every example there is a valid command line.

An example is checked without doing its work: it is split with shlex, its command path must be the
command whose help shows it, every option it names must be one of that command's options, click must
accept its arguments and values (parsed into a context, nothing invoked), and the CLI run with the
example's arguments plus --help must exit 0. Examples that need no data run for real.
Bracketed text in a help string (``pip install -e '.[viz]'``) must survive rich markup.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
import typer
from rich.errors import StyleSyntaxError
from rich.style import Style
from typer.testing import CliRunner

from graspnerf_cli.cli import app

REPO = Path(__file__).resolve().parents[1]
ROOT = typer.main.get_command(app)
RUNNER = CliRunner()
WIDE = {"COLUMNS": "400"}  # no wrapping: one example per line
SHELL_BREAKS = {"&&", "||", "|", ";"}  # what follows runs another program
ENV_ASSIGNMENT = re.compile(r"[A-Z_][A-Z0-9_]*=.*")
NUMBER = re.compile(r"-\d.*")  # a negative value, not an option
EXAMPLE_LINE = re.compile(r"^[\s│]*(?:Example:\s*)?((?:[A-Z_][A-Z0-9_]*=\S+\s+)*graspnerf\s.*?)[\s│]*$")
# Examples that need no dataset or run: executed for real (cwd: None = a fresh folder, else that folder).
RUN_FOR_REAL = {("models", "list"): None, ("schema", "check"): REPO, ("schema", "export"): None,
                ("datasets", "list"): None, ("runs", "list"): None}  # fmt: skip


def _commands(cmd=ROOT, path: tuple[str, ...] = ()):
    subs = getattr(cmd, "commands", None)  # a group (typer ships its own click: no isinstance check)
    if subs is None:
        yield path, cmd
        return
    for name in sorted(subs):
        yield from _commands(subs[name], (*path, name))


COMMANDS = dict(_commands())


def _help(path: tuple[str, ...]) -> str:
    result = RUNNER.invoke(app, [*path, "--help"], env=WIDE)
    assert result.exit_code == 0, result.output
    return result.output


def examples_in(help_text: str) -> list[str]:
    return [m.group(1) for line in help_text.splitlines() if (m := EXAMPLE_LINE.match(line))]


def parse_example(example: str) -> tuple[dict[str, str], tuple[str, ...], list[str]]:
    """(environment, command path, arguments) of one example's graspnerf call."""
    tokens = shlex.split(example, comments=True)
    for i, token in enumerate(tokens):
        if token in SHELL_BREAKS:
            tokens = tokens[:i]
            break
    env = {}
    while tokens and ENV_ASSIGNMENT.fullmatch(tokens[0]):
        key, value = tokens.pop(0).split("=", 1)
        env[key] = value
    assert tokens and tokens[0] == "graspnerf", f"{example!r} does not call graspnerf"
    cmd, path, args = ROOT, [], tokens[1:]
    while getattr(cmd, "commands", None) is not None:
        assert args and args[0] in cmd.commands, f"{example!r}: no command {' '.join([*path, *args[:1]])!r}"
        cmd = cmd.commands[args[0]]
        path.append(args.pop(0))
    return env, tuple(path), args


def option_names(cmd) -> set[str]:
    names = {"--help"}
    for param in cmd.params:
        names.update(getattr(param, "opts", ()), getattr(param, "secondary_opts", ()))
    return {n for n in names if n.startswith("-")}


def check_example(shown_by: tuple[str, ...], example: str) -> tuple[dict[str, str], list[str]]:
    """Fail unless `example`, shown by the help of command `shown_by`, is a valid call of it."""
    env, path, args = parse_example(example)
    assert path == shown_by, f"{example!r} is shown by `{' '.join(shown_by)} --help` but calls {' '.join(path)!r}"
    cmd = COMMANDS[path]
    known = option_names(cmd)
    for token in args:
        if token.startswith("-") and not NUMBER.fullmatch(token):
            assert token.split("=", 1)[0] in known, f"{example!r}: {token} is not an option of {' '.join(path)}"
    try:  # click's parsing and type conversion, as a real call would do before any work
        cmd.make_context(path[-1], list(args))
    except Exception as exc:  # click's own exception classes (typer vendors click)
        pytest.fail(f"{example!r}: {exc}")
    result = RUNNER.invoke(app, [*path, *args, "--help"], env={**WIDE, **env})
    assert result.exit_code == 0 and "Usage:" in result.output, f"{example!r} + --help:\n{result.output}"
    return env, args


@pytest.mark.parametrize("path", sorted(COMMANDS), ids=" ".join)
def test_every_example_in_the_help_is_a_valid_call(path: tuple[str, ...], tmp_path, monkeypatch) -> None:
    examples = examples_in(_help(path))
    assert examples, f"`graspnerf {' '.join(path)} --help` shows no example"
    assert len(set(examples)) == len(examples), f"an example is shown twice: {examples}"
    for example in examples:
        env, args = check_example(path, example)
        if path in RUN_FOR_REAL:
            monkeypatch.chdir(RUN_FOR_REAL[path] or tmp_path)
            if "GRASPNERF_RUNS" in env:  # as the pipeline the example names would have left it
                Path(env["GRASPNERF_RUNS"]).mkdir(parents=True, exist_ok=True)
            env = {"GRASPNERF_DATASETS": str(tmp_path / "datasets"), **env}
            result = RUNNER.invoke(app, [*path, *args], env=env)
            assert result.exit_code == 0, f"{example!r}:\n{result.output}"


@pytest.mark.parametrize(
    ("shown_by", "example", "says"),
    [
        (("gen-scenes",), "graspnerf gen-scenes --set B --episodez 20", "--episodez is not an option"),
        (("gen-scenes",), "graspnerf gen-scenes --set B --episodes=20 --splits train", "--splits is not an option"),
        (("gen-scenes",), "graspnerf gen-scenes --set B --episodes twenty", "twenty"),
        (("execute",), "graspnerf execute --data multi-B-test --scene 0 --grasp 0.5 0.1", "--grasp"),
        (("datasets", "list"), "graspnerf datasets lists", "no command 'datasets lists'"),
        (("report",), "graspnerf evaluate --model M --data multi-B-test", "calls 'evaluate'"),
        (("runs", "list"), "GRASPNERF_RUNS=x rerun runs list", "does not call graspnerf"),
    ],
)
def test_a_wrong_example_fails_the_check(shown_by, example, says) -> None:
    with pytest.raises((AssertionError, pytest.fail.Exception), match=re.escape(says)):
        check_example(shown_by, example)


def test_help_appended_still_rejects_a_made_up_option() -> None:
    result = RUNNER.invoke(app, ["gen-scenes", "--set", "B", "--episodez", "20", "--help"])
    assert result.exit_code == 2
    assert "--episodez" in result.output


def test_examples_are_found_in_the_help_and_parsed_as_a_shell_would() -> None:
    text = " Example: GRASPNERF_RUNS=out/runs graspnerf runs list --json   # every run\n Usage: graspnerf runs list"
    assert examples_in(text) == ["GRASPNERF_RUNS=out/runs graspnerf runs list --json   # every run"]
    assert parse_example(examples_in(text)[0]) == ({"GRASPNERF_RUNS": "out/runs"}, ("runs", "list"), ["--json"])
    view = "graspnerf view --data 'a b' --save s.rrd && rerun s.rrd --help"
    assert parse_example(view) == ({}, ("view",), ["--data", "a b", "--save", "s.rrd"])


def _is_markup(tag: str) -> bool:
    if tag.startswith("/"):
        return True
    try:
        Style.parse(tag)
    except StyleSyntaxError:
        return False
    return True


@pytest.mark.parametrize("path", sorted(COMMANDS), ids=" ".join)
def test_bracketed_help_text_is_printed_as_written(path: tuple[str, ...]) -> None:
    cmd = COMMANDS[path]
    raw = [cmd.help or "", cmd.epilog or "", *(getattr(p, "help", None) or "" for p in cmd.params)]
    literal = [m.group(1) for text in raw for m in re.finditer(r"\\?(\[([^\[\]\n]*)\])", text)
               if m.group(0).startswith("\\") or not _is_markup(m.group(2))]  # fmt: skip
    shown = _help(path)
    for text in literal:
        assert text in shown, f"{text} is lost from `graspnerf {' '.join(path)} --help` (escape it as \\{text})"
