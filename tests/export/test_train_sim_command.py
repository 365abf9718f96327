"""`navrun train-sim` end to end, on a recipe cut down to two courses, every 400th frame, one epoch
and a DAgger round on one course."""

import argparse
import json
import os
from pathlib import Path

import pytest

from export.command_train_sim import RECIPES, Recipe, add_arguments, run
from export.sim_dataset import read_provenance
from profiles import load_profile
from runtime.contract import ModelContract
from runtime.infer import ModelRunner


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return parser.parse_args(["--profile", "spherical", *argv])


@pytest.fixture
def tiny_recipe(monkeypatch):
    monkeypatch.setitem(RECIPES, "spherical", Recipe(arch="model2", seeds="300..301", epochs=(1, 1),
                                                     every=400, dagger_seeds=("302",), warm_start=True))  # fmt: skip
    monkeypatch.setattr("export.onnx_export.PARITY_SAMPLES", 10)  # the exporter's parity is test_onnx_export's


def _contract(model: Path) -> ModelContract:
    return ModelRunner(model, load_profile("spherical")).contract


def test_it_trains_in_the_style_it_is_given_each_model_on_from_the_one_before(tmp_path, tiny_recipe):
    assert run(_args("--out", str(tmp_path), "--style", "alt")) == 0
    assert read_provenance(tmp_path / "data-expert")["style"] == "alt"
    data = _contract(tmp_path / "model.onnx").provenance.data
    assert [folder["style"] for folder in data["folders"]] == ["alt", "alt"]
    first = _contract(tmp_path / "model-0" / "model.onnx").provenance
    assert data["started_from"] == {"dataset_sha256": first.dataset_sha256, "epochs": 1}
    summary = json.loads((tmp_path / "recipe.json").read_text())
    assert summary["machine"]["cpus"] == len(os.sched_getaffinity(0)) and summary["machine"]["cpu"]
    assert set(summary["seconds"]) == {"expert data", "model 0", "DAgger data 1", "model 1", "total"}


def test_a_bad_style_file_stops_it_before_anything_is_recorded(tmp_path, tiny_recipe):
    with pytest.raises(ValueError, match="does not exist"):
        run(_args("--out", str(tmp_path / "run"), "--style", str(tmp_path / "site.toml")))
    assert not (tmp_path / "run").exists()
