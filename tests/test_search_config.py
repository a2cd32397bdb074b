"""SearchConfig: the digest covers the files a search reads, and the arm is parsed once."""
import shutil

import pytest

from flexarm_payload.results import ResultsStore
from flexarm_payload.search import SearchConfig
from flexarm_sim.params import resolve_arm_file


def _copy_arm(tmp_path, name="mlcc_table1"):
    path = tmp_path / f"{name}.yaml"
    shutil.copy(resolve_arm_file(name), path)
    return path


def test_digest_changes_when_the_arm_file_content_changes(tmp_path):
    arm = _copy_arm(tmp_path)
    before = SearchConfig(arm=str(arm)).digest()
    assert SearchConfig(arm=str(arm)).digest() == before          # deterministic
    arm.write_text(arm.read_text().replace("4.68", "4.7"))         # same name, new content
    assert SearchConfig(arm=str(arm)).digest() != before


def test_digest_covers_the_controller_arm_file(tmp_path):
    ctrl_arm = _copy_arm(tmp_path, "mlcc_table1")
    config = SearchConfig(controller={"arm": str(ctrl_arm)})
    before = config.digest()
    ctrl_arm.write_text(ctrl_arm.read_text().replace("4.68", "4.7"))
    assert SearchConfig(controller={"arm": str(ctrl_arm)}).digest() != before


def test_an_edited_arm_is_not_resumed_in_the_same_folder(tmp_path):
    arm = _copy_arm(tmp_path)
    ResultsStore(tmp_path / "out", SearchConfig(arm=str(arm))).write(status="running")
    arm.write_text(arm.read_text().replace("4.68", "4.7"))
    with pytest.raises(ValueError, match="another configuration"):
        ResultsStore(tmp_path / "out", SearchConfig(arm=str(arm)))


def test_plant_params_does_not_reread_the_arm_file(tmp_path):
    arm = _copy_arm(tmp_path)
    config = SearchConfig(arm=str(arm))
    first = config.plant_params(1.0)
    arm.unlink()                                                   # parsed once, at creation
    assert config.plant_params(1.0) == first
    assert config.plant_params(2.0).payload.mass == 2.0
