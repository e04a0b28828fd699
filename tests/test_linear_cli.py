"""`cosim linear`'s outputs (issue 12 §4): linear.json always, the plots only when asked for."""
from __future__ import annotations

from pathlib import Path

import pytest

from cosim.cli import build_parser
from cosim.linear.cli import DEFAULT_OUT, output_folder


@pytest.mark.parametrize("argv, folder, plots", [
    ([], DEFAULT_OUT, False),
    (["--plots"], DEFAULT_OUT, True),
    (["--out", "somewhere"], "somewhere", True),
    (["--out", "somewhere", "--plots", "--quiet"], "somewhere", True),
    (["--json", "--quiet"], DEFAULT_OUT, False),
])
def test_plots_only_with_plots_or_an_explicit_out(argv, folder, plots):
    args = build_parser().parse_args(["linear", *argv])
    assert output_folder(args) == (Path(folder), plots)


def test_no_plots_is_gone_and_every_option_has_help(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["linear", "--no-plots"])
    assert "unrecognized arguments: --no-plots" in capsys.readouterr().err
    linear = build_parser()._subparsers._group_actions[0].choices["linear"]
    for action in linear._actions:
        assert action.help, action.option_strings
