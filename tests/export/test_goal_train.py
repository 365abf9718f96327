"""The goal network's data and training: view pairs through the runtime's preprocessing, labelled
by the expert; a model exported with a trained contract that the runtime runs towards a goal."""

import numpy as np
import pytest

from export.goal_data import GreyViews, Pairs, roll_out, sample_pairs
from export.goal_train import GoalTrainOptions, mirrored_moves, train_goal_model
from profiles import load_profile
from runtime.infer import ModelRunner
from sim.expert import GoalExpert
from sim.scene import scene_for
from sim.style import load_style

PROFILE = load_profile("goal")
STYLE = load_style("default")


@pytest.fixture(scope="module")
def pairs():
    return sample_pairs(PROFILE, STYLE, [100, 101], goals_per_room=2, per_goal=6, seed=0)


@pytest.fixture(scope="module")
def trained(pairs, tmp_path_factory):
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr("export.onnx_export.PARITY_SAMPLES", 100)  # test_onnx_export.py checks 1000
        out = tmp_path_factory.mktemp("goal")
        return train_goal_model(pairs, pairs, PROFILE, GoalTrainOptions(epochs=1, base=4), out, {"rooms": "100..101"})


def test_pairs_are_grey_views_with_the_goal_they_pair_with_and_the_expert_s_move(pairs):
    assert pairs.views.shape == (24, 224, 224) and pairs.views.dtype == np.uint8
    assert pairs.goals.shape == (4, 224, 224)
    assert list(pairs.goal_of) == [g for g in range(4) for _ in range(6)]
    scene = scene_for(PROFILE, 100, STYLE)
    assert np.array_equal(GreyViews(PROFILE)(scene.render(*scene.start)).shape, (224, 224))
    assert set(pairs.labels.tolist()) <= set(range(6))


def test_pairs_join_with_their_goal_indices_moved(pairs, tmp_path):
    joined = Pairs.join([pairs, pairs])
    assert len(joined.labels) == 48 and joined.goal_of[24] == len(pairs.goals)
    joined.save(tmp_path)
    loaded = Pairs.load(tmp_path)
    assert np.array_equal(loaded.views, joined.views) and np.array_equal(loaded.goal_of, joined.goal_of)


def test_a_mirrored_move_is_the_same_move_the_other_way_round():
    assert list(mirrored_moves(PROFILE)) == [0, 1, 3, 2, 5, 4]  # strafes and turns swap


def test_the_exported_model_steers_towards_a_goal_image_in_the_runtime(trained):
    runner = ModelRunner(trained.path, PROFILE)
    contract = runner.contract
    assert contract.provenance.trained and contract.arch == "goal" and runner.needs_goal
    assert contract.output.speed_shares == PROFILE.steering.speed_shares
    assert contract.preprocess.crop == PROFILE.preprocess.crop  # as the pairs were made
    assert len(trained.metrics["confusion"]) == 6 and trained.parity.ok
    zeros = np.zeros((1, 1, 224, 224), np.float32)
    runner.set_goal(zeros)
    assert runner.run(zeros).shape == (1, 6)


def test_a_rollout_labels_every_other_view_it_drove_through(trained):
    rolled = roll_out(PROFILE, STYLE, [400], trained.path, every=2)
    assert len(rolled.results) == 1 and rolled.results[0] in ("finished", "collision", "timeout")
    assert len(rolled.pairs.goals) == 1 and len(rolled.pairs.labels) == len(rolled.pairs.views) > 0
    scene = scene_for(PROFILE, 400, STYLE)
    assert rolled.pairs.labels[0] == GoalExpert(PROFILE).class_at(scene.start, scene.goal, scene.obstacles)
