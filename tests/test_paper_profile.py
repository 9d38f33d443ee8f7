"""The `paper` profile, the table of the paper's settings and the trunk-weights check."""
from __future__ import annotations

import dataclasses

import pytest
import yaml

from dualcross import config, paper_settings
from dualcross.config import resolve
from dualcross.paper_settings import ALWAYS, DEPARTURES, NOT_RECORDED, PAPER, departures, lookup
from stages import params as params_stage
from tests.conftest import REPO


def raw(profile: str = "default") -> dict:
    """params.yaml as a tree, with ``profile`` chosen."""
    r = yaml.safe_load((REPO / "params.yaml").read_text())
    r["profile"] = profile
    return r


def test_every_value_of_the_paper_block_names_its_source():
    """Each line of params.yaml's profiles.paper that sets a value carries a comment (the
    source), or continues a flow mapping whose line does."""
    text = (REPO / "params.yaml").read_text()
    block = text[text.index("\n  paper:\n") + 1:].splitlines()[1:]
    setting = [line for line in block if ":" in line.split("#")[0] and not line.split("#")[0].rstrip().endswith(":")]
    bare = [line for line in setting if "#" not in line and "{}" not in line]
    assert setting and not bare, f"values without a source comment: {bare}"


def write(tmp_path, r: dict, name: str = "params.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(r, sort_keys=False))
    return path


def cli(capsys, *argv) -> tuple[int, str]:
    rc = config.main([str(a) for a in argv])
    return rc, capsys.readouterr().out


def row_of(out: str, key: str) -> str:
    """The table line of ``key`` in the CLI's output."""
    lines = [line for line in out.splitlines() if line.split()[:1] == [key]]
    assert len(lines) == 1, f"{key}: expected one line in\n{out}"
    return lines[0]


def test_paper_profile_resolves_to_the_papers_values():
    p = resolve(raw("paper"))
    assert p.profile == "paper"
    assert p.grid.xbound == (-50.0, 50.0, 0.5) and p.grid.dbound == (4.0, 45.0, 1.0)
    assert p.data.final_dim == (128, 352)
    assert (p.model.encoder, p.model.bev_decoder, p.model.pooling) == ("efficientnet_b0", "resnet18", "mean")
    assert (p.train.teacher_steps, p.train.student_steps, p.train.lr) == (50000, 200000, 1.0e-3)
    assert p.split.hold_out_source_val is False
    # Every value of the table but the one the paper does not record.
    assert [d.key for d in departures(p) if not d.same_value] == ["wide_aug.resize_lim"]


def test_paper_profile_sets_every_value_explicitly_and_not_the_data():
    block = raw("paper")["profiles"]["paper"]
    missing = []
    for key in PAPER:
        try:
            lookup(block, key)
        except KeyError:
            missing.append(key)
    assert missing == []
    assert "source" not in block                 # real nuScenes / Lyft is the user's choice


def test_every_table_key_is_a_params_key():
    tree = dataclasses.asdict(resolve(raw("paper")))
    keys = set(PAPER) | set(ALWAYS) | {k for reasons in DEPARTURES.values() for k in reasons}
    for key in sorted(keys):
        lookup(tree, key)                        # KeyError names a misspelt key
    assert set(ALWAYS) <= set(PAPER)
    assert all(key in PAPER for reasons in DEPARTURES.values() for key in reasons)


def test_cli_lists_no_undocumented_departure_for_the_paper_profile(tmp_path, capsys):
    path = write(tmp_path, raw("paper"))
    rc, out = cli(capsys, path)
    assert rc == 0
    assert out.splitlines()[0] == f"{path}: valid (profile paper)"
    assert "UNDOCUMENTED" not in out
    for key in ALWAYS:                           # departures in use, listed even at the paper's value
        assert ALWAYS[key] in row_of(out, key)
    assert "grid.xbound" not in out
    assert cli(capsys, path, "--strict")[0] == 0


def test_cli_lists_the_default_profiles_departures_all_documented(capsys):
    rc, out = cli(capsys, REPO / "params.yaml")
    assert rc == 0
    assert "valid (profile default)" in out.splitlines()[0]
    assert "UNDOCUMENTED" not in out
    rows = departures(config.load(REPO / "params.yaml"))
    for key in ("grid.xbound", "data.final_dim", "model.encoder", "model.pooling", "train.lr",
                "train.pos_weight", "train.lr_schedule.name", "train.teacher_steps"):
        assert key in {r.key for r in rows}
        assert DEPARTURES["default"][key] in row_of(out, key)
    line = row_of(out, "train.lr")
    assert "0.003" in line and "0.001" in line
    assert len([r for r in rows if r.reason is None]) == 0


def test_an_undocumented_departure_is_flagged(tmp_path, capsys):
    r = raw("paper")
    r["profiles"]["paper"]["train"]["lr"] = 0.01
    path = write(tmp_path, r)
    rc, out = cli(capsys, path)
    assert rc == 0                               # valid params: the check only reports
    line = row_of(out, "train.lr")
    assert "UNDOCUMENTED" in line and "0.01" in line and "0.001" in line
    assert "1 UNDOCUMENTED" in out
    assert cli(capsys, path, "--strict")[0] == 1


def test_a_profile_reason_documents_only_that_profile(tmp_path, capsys):
    """The default profile's documented lr does not document the same value in the paper profile."""
    r = raw("paper")
    r["profiles"]["paper"]["train"]["lr"] = r["profiles"]["default"]["train"]["lr"]
    rc, out = cli(capsys, write(tmp_path, r))
    assert "UNDOCUMENTED" in row_of(out, "train.lr")


def stage(tmp_path, capsys, r: dict) -> tuple[int, str]:
    rc = params_stage.main(["--params", str(write(tmp_path, r)), "--out", str(tmp_path / "out")])
    return rc, capsys.readouterr().err


def test_params_stage_refuses_the_paper_profile_without_weights(tmp_path, capsys):
    r = raw("paper")
    r["profiles"]["paper"]["model"]["encoder_weights"] = ""
    rc, err = stage(tmp_path, capsys, r)
    assert rc == 1
    assert "model.encoder_weights: the paper profile needs ImageNet efficientnet_b0 weights" in err
    where = paper_settings.WEIGHTS_SUGGESTION.format(encoder="efficientnet_b0")
    assert where == "weights/efficientnet_b0.pth"
    assert f"put a torchvision state-dict file at {where}" in err
    assert "model.encoder_weights: random" in err
    assert not (tmp_path / "out").exists()       # nothing was written


def test_params_stage_accepts_random_init_on_purpose(tmp_path, capsys):
    r = raw("paper")
    r["profiles"]["paper"]["model"]["encoder_weights"] = "random"
    rc, err = stage(tmp_path, capsys, r)
    assert rc == 0, err
    assert (tmp_path / "out" / "teacher.json").is_file()


def test_params_stage_refuses_a_missing_weights_file_naming_it(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)                  # stages resolve a relative path from where they run
    r = raw("paper")
    relative = r["profiles"]["paper"]["model"]["encoder_weights"]
    rc, err = stage(tmp_path, capsys, r)
    assert rc == 1
    assert f"model.encoder_weights: the weights file {relative} does not exist" in err
    (tmp_path / relative).parent.mkdir(parents=True)
    (tmp_path / relative).write_bytes(b"")       # the stage checks existence; the model reads it
    assert stage(tmp_path, capsys, r)[0] == 0


@pytest.mark.parametrize("profile", ["default", "smoke"])
def test_other_profiles_need_no_weights_file_but_a_named_one_must_exist(tmp_path, capsys, profile):
    r = raw(profile)
    assert stage(tmp_path, capsys, r)[0] == 0    # '' is their random init
    r["model"]["encoder_weights"] = str(tmp_path / "nope.pth")
    rc, err = stage(tmp_path, capsys, r)
    assert rc == 1 and f"the weights file {tmp_path / 'nope.pth'} does not exist" in err


def test_the_not_recorded_marker_always_departs():
    assert not paper_settings.matches([0.75, 1.33], NOT_RECORDED)
    assert paper_settings.matches("weights/x.pth", paper_settings.IMAGENET)
    assert not paper_settings.matches("", paper_settings.IMAGENET)
    assert not paper_settings.matches("random", paper_settings.IMAGENET)
