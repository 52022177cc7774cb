"""One convention across commands: --quiet on every long command, errors that name the subcommand, one help."""

from __future__ import annotations

import pytest

from unograsp import cli
from unograsp.errors import install_hint, require


def _help(capsys, *argv: str) -> str:
    try:
        code = cli.main([*argv, "--help"])
    except SystemExit as exc:  # argparse's own --help exits 0
        code = exc.code
    assert code in (0, None)
    return capsys.readouterr().out


@pytest.mark.parametrize("argv", [
    ("generate",), ("build",), ("infer",), ("eval",), ("report",),  # the long commands of the flow
    ("robot", "run"),                                                # the robot experiment
    ("train", "learned"),                                            # the learned reasoner's training
])
def test_every_long_command_takes_quiet(capsys, argv):
    assert "--quiet" in _help(capsys, *argv)


def test_infer_keeps_no_progress_as_an_alias(capsys):
    # the older name stays in the help, beside --quiet
    text = _help(capsys, "infer")
    assert "--quiet" in text and "--no-progress" in text


def test_top_help_lists_every_command_and_subcommand(capsys):
    text = _help(capsys)
    for line in ("unograsp train learned", "unograsp train sft", "unograsp robot scenarios", "unograsp robot run",
                 *(f"unograsp {name}" for name in cli.COMMANDS)):
        assert line in text, line


@pytest.mark.parametrize("argv, prog", [
    # an unknown flag is said by the subcommand that did not take it
    (["build", "--scenes", "a", "--out", "b", "--bogus"], "unograsp build: error: unrecognized arguments: --bogus"),
    (["eval", "--pred", "p", "--gt", "g", "--nope"], "unograsp eval: error: unrecognized arguments: --nope"),
    # a missing required flag: argparse's own message, with the full subcommand
    (["robot", "run"], "unograsp robot run: error:"),
])
def test_argument_errors_name_the_subcommand(capsys, argv, prog):
    try:
        code = cli.main(argv)
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and err.startswith(prog), err


def test_one_install_hint():
    # the set-up script, or pip with the pinned versions: never a bare `pip install 'unograsp[x]'`
    hint = install_hint("plots")
    assert "bash scripts/setup.sh --dev" in hint and "-c scripts/constraints.txt" in hint and "'.[plots]'" in hint
    with pytest.raises(Exception) as exc:
        require("unograsp_no_such_module_for_the_test", "plots")
    assert hint in str(exc.value)


def test_smoke_script_says_a_missing_extra_in_one_line(tmp_path):
    import subprocess
    import sys

    # tokenizers made unimportable (as where the hf extra is not installed): one line and exit 2, no traceback.
    # In a child process: a half-imported transformers would otherwise stay broken for every later test.
    code = ("import sys; sys.modules['tokenizers'] = None\n"
            "from unograsp.train import smoke\n"
            f"sys.exit(smoke.main([{str(tmp_path / 'smoke')!r}]))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    err = proc.stderr.strip()
    assert proc.returncode == 2, err
    assert len(err.splitlines()) == 1 and "tokenizers is not installed" in err and install_hint("hf") in err


@pytest.mark.parametrize("old, new, want", [
    # the option a user changed, with both values
    ({"reasoner": "geometric"}, {"reasoner": "learned"}, 'reasoner "geometric" before, "learned" now differs'),
    # the top-level change first; the settings it brings along follow by name only
    ({"seed": 1, "s": {"a": 1, "b": 2, "c": 3, "d": 4}}, {"seed": 2, "s": {"a": 0, "b": 0, "c": 0, "d": 0}},
     "seed 1 before, 2 now; s.a 1 before, 0 now"),
    # a key on one side only
    ({"x": 1}, {"x": 1, "y": 2}, "y added differs"),
])
def test_resume_refusals_name_the_option_and_its_values(old, new, want):
    from unograsp.runs import check_resume

    with pytest.raises(Exception) as exc:
        check_resume(old, new, "--out X")
    text = str(exc.value)
    assert want.split(";")[0] in text and "--restart" in text
    if len(new.get("s", {})) == 4:
        assert "also s.c, s.d differ" in text  # beyond three, by name only
