"""The command line: every command explains itself, writes what it says, and rejects bad input clearly."""

import subprocess
import sys

import pytest

from marl_evo.cli import build_parser, main
from marl_evo.config import EnvConfig


def _commands():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    return sorted(sub.choices)


@pytest.mark.parametrize("command", _commands())
def test_help(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "usage: marl-evo " + command in out and len(out) > 200


def test_console_script_runs():
    result = subprocess.run([sys.executable, "-m", "marl_evo.cli", "--help"], capture_output=True, text=True, check=False)
    assert result.returncode == 0 and "maps" in result.stdout and "render" in result.stdout


def test_map_and_render(tmp_path, capsys):
    cfg = tmp_path / "env.toml"
    EnvConfig(room_number=2, pedestrian_number=3, lidar_beams=32).to_toml(cfg)
    assert main(["map", "--config", str(cfg), "--seed", "1", "--out", str(tmp_path / "m.png")]) == 0
    assert (tmp_path / "m.png").stat().st_size > 1000
    assert main(["render", "--config", str(cfg), "--seed", "1", "--steps", "4", "--size", "160",
                 "--out", str(tmp_path / "e.gif")]) == 0
    gif = (tmp_path / "e.gif").read_bytes()
    assert gif[:6] in (b"GIF87a", b"GIF89a")
    assert "5 frames" in capsys.readouterr().out


def test_bad_config_is_a_clear_error(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("room_number = -1\n")
    assert main(["map", "--config", str(cfg), "--out", str(tmp_path / "m.png")]) == 2
    err = capsys.readouterr().err
    assert "room_number = -1" in err and "Traceback" not in err


def test_closed_pipe_ends_quietly():
    # `marl-evo ... | head -1`: a command writing far more than a pipe holds, its reader gone after one line
    script = ("import sys\n"
              "from marl_evo import cli\n"
              "cli.cmd_bench = lambda args: [print('row', i) for i in range(200_000)] and 0\n"
              "sys.exit(cli.main(['bench']))\n")
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout.readline() == b"row 0\n"
    proc.stdout.close()
    stderr = proc.stderr.read().decode()
    assert proc.wait(timeout=30) == 141, stderr
    assert "Traceback" not in stderr and "BrokenPipeError" not in stderr, stderr
