"""Every command's --out and file options (--json, --markdown, --png, --trajectories) that cannot be
written, and a checkpoint that is not one: a one-line error naming the path, exit code 2, before any work
starts."""

from __future__ import annotations

import os

import pytest

from marl_evo.cli import main

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
FOLDER_COMMANDS = {
    "train": ["--config", "policies/ppo_rooms.toml"],
    "evaluate": ["--policy", "straight"],
    "sensitivity": ["--policy", "straight"],
    "sensitivity-compare": ["a.json", "b.json"],
    "matrix": [],
    "demo": [],
    "experiment": ["static"],
    "study": [],
}
FILE_COMMANDS = {"maps": [], "map": [], "render": [], "curriculum-plot": ["runs/x"]}


def _run(capsys, argv):
    code = main(argv)
    err = capsys.readouterr().err.strip()
    return code, err


@pytest.mark.parametrize("command", sorted(FOLDER_COMMANDS))
def test_a_folder_output_that_is_a_file_or_inside_one(command, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(REPO)
    existing = tmp_path / "results.txt"
    existing.write_text("keep me")
    for out, says in ((existing, "is an existing file"), (existing / "sub", "is a file, so nothing can be written")):
        code, err = _run(capsys, [command, *FOLDER_COMMANDS[command], "--out", str(out)])
        assert code == 2 and len(err.splitlines()) == 1
        assert err.startswith(f"marl-evo {command}: error: --out {out}") and says in err
    assert existing.read_text() == "keep me"


@pytest.mark.parametrize("command", sorted(FILE_COMMANDS))
def test_a_file_output_that_is_a_folder(command, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(REPO)
    code, err = _run(capsys, [command, *FILE_COMMANDS[command], "--out", str(tmp_path)])
    assert code == 2 and len(err.splitlines()) == 1 and "is an existing folder" in err and str(tmp_path) in err


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into any folder")
def test_an_unwritable_folder(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        code, err = _run(capsys, ["matrix", "--out", str(locked / "m")])
        assert code == 2 and "is not writable" in err
    finally:
        locked.chmod(0o700)


def test_ceiling_json_inside_a_file(tmp_path, capsys):
    existing = tmp_path / "f"
    existing.write_text("")
    code, err = _run(capsys, ["ceiling", "--json", str(existing / "c.json")])
    assert code == 2 and err.startswith("marl-evo ceiling: error: --json") and len(err.splitlines()) == 1


@pytest.mark.parametrize("content", [b"not a torch file", None])
def test_a_checkpoint_that_is_not_one(content, tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    src = os.path.join(REPO, "policies", "ppo_open_arena.pt")
    bad.write_bytes(content if content is not None else open(src, "rb").read()[:100])  # noqa: SIM115
    code, err = _run(capsys, ["evaluate", "--policy", str(bad), "--episodes", "1"])
    assert code == 2 and len(err.splitlines()) == 1
    assert f"'{bad}' is not a marl-evo checkpoint" in err and "it was not loaded" in err
    assert "weights_only" not in err and "will likely succeed" not in err


def test_file_options_are_checked_first_and_get_their_folders(tmp_path, capsys):
    """--json, --markdown, --png, --trajectories: a path inside a file is a one-line error before any work;
    a path in folders that do not exist yet gets them, so the report written after the work is not lost."""
    existing = tmp_path / "f"
    existing.write_text("")
    for option in ("--json", "--markdown", "--trajectories"):
        code, err = _run(capsys, ["evaluate", "--policy", "straight", "--episodes", "1", option, str(existing / "x")])
        assert code == 2 and err.startswith(f"marl-evo evaluate: error: {option} {existing / 'x'}"), err
    code, err = _run(capsys, ["breakdown", "r.json", "--by", "room_number", "--png", str(existing / "b.png")])
    assert code == 2 and err.startswith("marl-evo breakdown: error: --png") and len(err.splitlines()) == 1
    report = tmp_path / "new" / "deeper" / "report.json"
    code, _ = _run(capsys, ["evaluate", "--no-progress", "--policy", "straight", "--episodes", "1", "--json", str(report)])
    assert code == 0 and report.is_file()
