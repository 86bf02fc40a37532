"""`mousepose COMMAND ...` builds only COMMAND's parser (the others' modules stay unimported),
and says exactly what the parser of every command says: the same help, the same refusals."""

from __future__ import annotations

import subprocess
import sys

import pytest

from mousepose.cli import COMMANDS, build_parser, main


def _said(parser, argv, capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        parser.parse_args(argv)
    out, err = capsys.readouterr()
    return exc.value.code, out, err


@pytest.mark.parametrize("command", COMMANDS)
def test_one_commands_parser_says_what_the_whole_one_says(command, capsys):
    for argv in ([command, "--help"], [command, "--no-such-option"]):
        assert _said(build_parser(command), argv, capsys) == _said(build_parser(), argv, capsys)


def test_a_line_naming_its_command_imports_no_other_command():
    code = ("import sys; from mousepose.cli import main; main(['flash', '--help']); "
            "print(sorted(m for m in sys.modules if m.startswith('mousepose.commands.')))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)

    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "['mousepose.commands.flash']"


def test_no_command_or_an_unknown_one_still_names_every_command(capsys):
    assert main(["no-such-command"]) == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'no-such-command'" in err and all(f"'{c}'" in err for c in COMMANDS)
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert all(c in out for c in COMMANDS)
