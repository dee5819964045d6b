"""The command line: subcommands listed, python -m works, errors print 'error:' and exit non-zero."""

import subprocess
import sys

from gearcan.cli import main
from gearcan.commands import COMMANDS


def test_help_lists_every_subcommand(capsys):
    try:
        main(["--help"])
    except SystemExit as exc:
        assert exc.code == 0
    out = capsys.readouterr().out
    for name in COMMANDS:
        assert name in out


def test_python_m_gearcan_works():
    r = subprocess.run([sys.executable, "-m", "gearcan", "--version"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "gearcan" in r.stdout


def test_errors_print_error_and_exit_nonzero(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("bus: [unclosed\n")
    code = main(["run", "--config", str(bad)])
    err = capsys.readouterr().err
    assert code != 0
    assert err.startswith("error: ")
    assert "Traceback" not in err
