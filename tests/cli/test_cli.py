"""The `unograsp` dispatcher: help, unknown commands and flags, one-line errors."""

import pytest

from unograsp import cli


def test_top_level_help_lists_the_commands(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for name in ("eval", "generate", "build", "infer", "demo"):
        assert name in out


@pytest.mark.parametrize("argv", [
    ["no-such-command"],         # an unknown subcommand
    ["eval", "--no-such-flag"],  # an unknown flag of a real subcommand
])
def test_bad_usage_is_one_line_and_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "error" in err


def test_usage_error_from_a_command_is_one_line(tmp_path, capsys):
    code = cli.main(["eval", "--pred", str(tmp_path / "missing.jsonl"), "--gt", str(tmp_path / "missing.json")])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "missing" in err


@pytest.mark.parametrize("name", sorted(cli.COMMANDS))
def test_every_registered_command_has_help(name, capsys):
    # every subcommand module imports without heavy extras and documents its options
    with pytest.raises(SystemExit) as exc:
        cli.main([name, "--help"])
    assert exc.value.code == 0
    assert "usage: unograsp " + name in capsys.readouterr().out
