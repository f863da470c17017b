"""Curriculum files: the shipped ones load; bad input fails with a message naming the file and the field."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from marl_evo.curriculum import curriculum_names, load_curriculum, make_curriculum

REPO = Path(__file__).resolve().parents[2]
SHIPPED = ["uniform", "fixed_hardest", "ect", "population", "learnability"]


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_files_load(name):
    config = load_curriculum(REPO / "curricula" / f"{name}.toml")
    assert config.name == name
    assert Path(config.ranges_path) == (REPO / "envs" / "paper_training.toml").resolve()
    assert sorted(curriculum_names()) == sorted(SHIPPED)


def write(tmp_path: Path, text: str, name: str = "c.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


RANGES = f'ranges = "{REPO / "envs" / "paper_training.toml"}"\n'


@pytest.mark.parametrize("text, field", [
    ('name = "ect"\nranking = "paper"\ngates = 0.7\n', "gates"),
    ('name = "ectt"\n', "name"),
    ('name = "ect"\nranking = "paper"\ngate = 1.5\n', "gate"),
    ('name = "ect"\nranking = "paper"\ngate = -inf\n', "gate"),
    ('name = "ect"\nranking = "paper"\ngate = nan\n', "gate"),
    ('name = "population"\nranking = "paper"\nsize = 1\n', "size"),
    ('name = "population"\nranking = "paper"\nuniform_fraction = 1.0\n', "uniform_fraction"),
    ('name = "ect"\nranking = "paper"\nsteps = { room_count = 3 }\n', "room_count"),
    ('name = "ect"\nranking = "paper"\nlevel_order = "measured"\n', "level_order"),
    ('name = "ect"\nranking = "missing.json"\n', "ranking"),
    ('name = "uniform"\nranges = "missing.toml"\n', "ranges"),
    ('name = "learnability"\ntop_k = 50\ncandidates = 10\n', "top_k"),
])
def test_bad_input_names_the_field(tmp_path, text, field):
    path = write(tmp_path, (RANGES if "ranges" not in text else "") + text)
    with pytest.raises(ValueError) as info:
        load_curriculum(path)
    message = str(info.value)
    assert str(path) in message and field in message, message


def test_a_ranking_for_other_variables_is_refused(tmp_path):
    data = json.loads((REPO / "docs" / "sensitivity-ga3c-cadrl.json").read_text())
    renamed = json.loads(json.dumps(data))
    renamed["variables"][0]["name"] = "room_count"
    (tmp_path / "renamed.json").write_text(json.dumps(renamed))
    wider = json.loads(json.dumps(data))
    wider["variables"][0]["hardest"]["value"] = 9.0  # room_number measured up to 9 rooms
    (tmp_path / "wider.json").write_text(json.dumps(wider))
    for name, words in (("renamed", "room_count"), ("wider", "other variables")):
        path = write(tmp_path, RANGES + f'name = "ect"\nranking = "{name}.json"\n')
        with pytest.raises(ValueError) as info:
            load_curriculum(path)
        assert "ranking" in str(info.value) and words in str(info.value), str(info.value)


def test_missing_curriculum_file():
    with pytest.raises(ValueError, match="not found"):
        load_curriculum("no/such/curriculum.toml")


def test_relative_paths_start_from_the_curriculum_file(tmp_path):
    folder = tmp_path / "sub"
    folder.mkdir()
    (folder / "rank.json").write_text((REPO / "docs" / "sensitivity-ga3c-cadrl.json").read_text())
    path = write(folder, RANGES + 'name = "ect"\nranking = "rank.json"\n')
    cur = make_curriculum(path, seed=0)
    assert cur.ranking.source == str((folder / "rank.json").resolve())
