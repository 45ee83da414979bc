"""reloc/cli.py: every subcommand is reachable, documented by its module's HELP, and versioned."""

import subprocess
import sys

import pytest

from reloc import __version__
from reloc.cli import COMMANDS, build_parser, main


def test_every_command_has_help_from_its_module(capsys):
    parser = build_parser()
    for name, module in COMMANDS.items():
        with pytest.raises(SystemExit) as info:
            parser.parse_args([name, "--help"])
        assert info.value.code == 0
        assert module.HELP.split(" (")[0] in capsys.readouterr().out.replace("\n", " ")


def test_version_and_no_command(capsys):
    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.strip() == f"cvae-reloc {__version__}"
    assert main([]) == 2


def test_python_dash_m_reloc():
    r = subprocess.run([sys.executable, "-m", "reloc", "--version"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and r.stdout.strip() == f"cvae-reloc {__version__}"
