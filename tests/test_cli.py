"""The CLI as a whole: every subcommand parses --help, and docs/cli.md is current."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from takigi.cli import main

ROOT = Path(__file__).resolve().parents[1]


def test_cli_docs_are_current():
    env = dict(os.environ, COLUMNS="100")
    out = subprocess.run([sys.executable, "-m", "takigi.cli_docs"], capture_output=True, text=True,
                         env=env, check=True).stdout
    assert (ROOT / "docs" / "cli.md").read_text() == out, \
        "docs/cli.md is stale: run `python -m takigi.cli_docs > docs/cli.md`"


def test_every_subcommand_has_help(capsys):
    from takigi.cli_docs import _walk
    from takigi.cli import build_parser

    for path, _ in _walk(build_parser(), []):
        with pytest.raises(SystemExit) as exc:
            main(path + ["--help"])
        assert exc.value.code == 0, path
    assert "usage:" in capsys.readouterr().out


def test_user_error_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    import argparse

    import takigi.cli as cli
    from takigi.errors import InputError

    def boom(args):
        raise InputError("exposure missing; add 'exposure_s'", path=tmp_path / "m.json", entry="images[3]")

    parser = argparse.ArgumentParser(prog="takigi")
    parser.add_subparsers(required=True).add_parser("boom").set_defaults(func=boom)
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    assert cli.main(["boom"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"takigi: error: {tmp_path / 'm.json'}: images[3]: exposure missing; add 'exposure_s'"
