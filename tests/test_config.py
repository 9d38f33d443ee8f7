import subprocess
import sys

import pytest
import yaml

from dualcross.config import ConfigError, load, resolve
from tests.conftest import REPO


def raw():
    return yaml.safe_load((REPO / "params.yaml").read_text())


def problems(mapping) -> list[str]:
    with pytest.raises(ConfigError) as err:
        resolve(mapping)
    return err.value.problems


def test_repo_params_are_valid_for_every_profile():
    for profile in raw()["profiles"]:
        r = raw()
        r["profile"] = profile
        assert resolve(r).profile == profile


def test_profile_overrides_apply():
    r = raw()
    r["profile"] = "smoke"
    p = resolve(r)
    assert p.world.image_scale == r["profiles"]["smoke"]["world"]["image_scale"]
    assert p.data.final_dim == tuple(r["profiles"]["smoke"]["data"]["final_dim"])


def test_unknown_key_is_named():
    r = raw()
    r["lambda_TT"] = 0.5                  # what `dvc exp run -S lambda_TT=0.5` would add
    r["world"]["sede"] = 3
    found = problems(r)
    assert any(p.startswith("lambda_TT: unknown key") for p in found)
    assert any(p.startswith("world.sede: unknown key") for p in found)


def test_missing_and_mistyped_keys_are_named():
    r = raw()
    del r["grid"]["stride"]
    r["world"]["samples_per_scene"] = "eight"
    r["data"]["augment"]["flip"] = 1
    found = problems(r)
    assert "grid.stride: missing key" in found
    assert any(p.startswith("world.samples_per_scene: expected an integer") for p in found)
    assert any(p.startswith("data.augment.flip: expected true/false") for p in found)


def test_negative_loss_weight_fails():
    r = raw()
    r["lambda_dp"] = -0.1
    assert any(p.startswith("lambda_dp: a loss weight must be >= 0") for p in problems(r))


def test_profile_override_of_unknown_key_fails():
    r = raw()
    r["profiles"]["smoke"]["world"]["colour"] = "red"
    r["profile"] = "smoke"
    assert any("profiles.smoke.world.colour" in p for p in problems(r))


def test_unknown_shift_and_profile():
    r = raw()
    r["shifts"] = ["day2night", "moon2mars"]
    assert any(p.startswith("shifts[1]: unknown shift 'moon2mars'") for p in problems(r))
    r = raw()
    r["profile"] = "huge"
    assert any(p.startswith("profile: 'huge'") for p in problems(r))


def test_cli_validates_without_running(tmp_path):
    good = subprocess.run([sys.executable, "-m", "dualcross.config", str(REPO / "params.yaml")],
                          capture_output=True, text=True)
    assert good.returncode == 0, good.stderr
    r = raw()
    r["lambda_T"] = "big"
    r["world"]["seed"] = 1.5
    bad_file = tmp_path / "bad.yaml"
    bad_file.write_text(yaml.safe_dump(r))
    bad = subprocess.run([sys.executable, "-m", "dualcross.config", str(bad_file)], capture_output=True, text=True)
    assert bad.returncode != 0
    lines = bad.stderr.strip().splitlines()
    assert any(line.startswith("lambda_T:") for line in lines)
    assert any(line.startswith("world.seed:") for line in lines)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(ConfigError, match="no such params file"):
        load(tmp_path / "nope.yaml")


def test_cross_section_checks():
    r = raw()
    r["methods"] = ["lss", "lidar_teacher"]
    r["depth_gt"]["nsweeps"] = 5
    r["world"]["sweeps_per_keyframe"] = 2
    found = problems(r)
    assert any(p.startswith("methods[1]: 'lidar_teacher' is a teacher") for p in found)
    assert any(p.startswith("depth_gt.nsweeps: 5 sweeps need world.sweeps_per_keyframe >= 4") for p in found)


def test_pos_weight_is_one_positive_weight_per_class():
    r = raw()
    r["profile"] = "smoke"                      # its train section does not override pos_weight
    r["train"]["pos_weight"] = [2.13, 2.13]
    assert any(p.startswith("train.pos_weight: one weight per class of labels.classes (3:")
               for p in problems(r))
    r["train"]["pos_weight"] = [2.13, -1.0, 2.13]
    assert "train.pos_weight[1]: must be > 0, got -1.0" in problems(r)
    r["train"]["pos_weight"] = 2.13
    assert any(p.startswith("train.pos_weight") for p in problems(r))


def test_non_finite_numbers_are_refused():
    """YAML's .nan and .inf parse as floats; a loss weight or learning rate must be finite."""
    r = yaml.safe_load((REPO / "params.yaml").read_text().replace("lambda_T: 1.0", "lambda_T: .nan"))
    r["profile"] = "smoke"                      # the default and paper profiles set their own lr
    r["train"]["lr"] = float("inf")
    found = problems(r)
    assert any(p.startswith("lambda_T: expected a finite number") for p in found)
    assert any(p.startswith("train.lr: expected a finite number") for p in found)


def test_seeds_are_a_list_of_distinct_seeds():
    r = raw()
    r["seeds"] = []
    assert "seeds: list at least one training seed" in problems(r)
    r["seeds"] = [0, 0]
    assert any(p.startswith("seeds: expected distinct") for p in problems(r))
    r = raw()
    r["seed"] = 0                                   # the old single seed key
    assert any(p.startswith("seed: unknown key") for p in problems(r))


def test_the_val_region_keeps_train_and_val_drives_apart():
    # the default grid's window (+-25 m) turns with the ego, so its corner reaches 35.4 m: a margin
    # of 30 m (above the half extent, which the check compared with before) lets windows overlap
    for margin in (20.0, 30.0):
        r = raw()
        r["world"]["region_margin_m"] = margin
        assert any(p.startswith(f"world.region_margin_m: {margin} m is less than the reach of the BEV grid's "
                                f"window from the ego (35.4 m") for p in problems(r))
    r = raw()
    r["world"]["region_margin_m"] = 35.4
    resolve(r)
    r = raw()
    r["world"]["map_size_m"] = 200.0
    assert any("region is x in" in p for p in problems(r))
