"""The recipes behind the bundled models, and what the bundled models say they were trained on."""

from dataclasses import asdict

import pytest

from export.augment import NO_AUGMENTATION, Augmentation
from export.command_train_sim import EVENT_RECIPES, GOAL_RECIPES, RECIPES, Recipe
from profiles import load_profile
from runtime.infer import ModelRunner, model_path
from runtime.pipeline import load_pipeline

EVAL_SEEDS = set(range(20))  # the model cards' held-out courses, and CI's seed 0


ALL_RECIPES = {**RECIPES, **EVENT_RECIPES, **GOAL_RECIPES}


@pytest.mark.parametrize("name", sorted(ALL_RECIPES))
def test_no_recipe_trains_on_an_evaluation_seed(name):
    assert not ALL_RECIPES[name].training_seeds() & EVAL_SEEDS


def test_the_bundled_event_pipeline_is_trained_on_its_recipe_s_drives_of_the_taught_route():
    recipe, profile = EVENT_RECIPES["event"], load_profile("event")
    for name, runner in load_pipeline(profile).models:
        made = runner.contract.provenance
        assert made.trained and made.dataset_sha256, name
        drives = {seed for folder in made.data["train"] for seed in folder["course_seeds"]}
        held_out = {seed for folder in made.data["held_out"] for seed in folder["course_seeds"]}
        assert drives | held_out == recipe.training_seeds() and not drives & held_out
        assert all(folder["profile"] == "event" and folder["style"] == "default" for folder in made.data["train"])
        assert made.data["options"] == asdict(recipe.options)


def test_the_bundled_goal_model_is_trained_on_its_recipe_s_rooms():
    recipe, profile = GOAL_RECIPES["goal"], load_profile("goal")
    made = ModelRunner(model_path(profile), profile).contract.provenance
    assert made.trained and made.dataset_sha256
    assert made.data["rooms"] == recipe.rooms and made.data["held_out_rooms"] == recipe.held_out_rooms
    assert made.data["dagger_rooms"] == list(recipe.dagger_rooms)
    confusion = made.metrics["confusion"]
    assert len(confusion) == len(confusion[0]) == len(profile.steering.classes_deg)


@pytest.mark.parametrize("name", ["spherical", "scooter", "maze"])
def test_the_bundled_model_is_trained_and_names_its_data(name):
    profile = load_profile(name)
    provenance = ModelRunner(model_path(profile), profile).contract.provenance
    assert provenance.trained and provenance.dataset_sha256
    folders = provenance.data["folders"]
    assert folders and all(folder["source"] == "navrun dataset sim" for folder in folders)
    assert all(folder["style"] == "default" for folder in folders)  # alt stays unseen
    trained_on = {seed for folder in folders for seed in folder["course_seeds"]}
    assert trained_on == RECIPES[name].training_seeds()
    assert not trained_on & EVAL_SEEDS
    last = RECIPES[name].augmentation_of(len(RECIPES[name].dagger_seeds))
    # Fields added since a model was trained were at their defaults then: the scooter model
    # predates augmentation, the spherical one the hidden command.
    assert {**asdict(NO_AUGMENTATION), **provenance.data.get("augmentation", {})} == asdict(last)


def test_each_model_of_a_recipe_trains_with_its_own_augmentation():
    mirror, both = Augmentation(mirror=True), Augmentation(mirror=True, colour_jitter=0.5)
    rounds = Recipe(
        "model2", "200..201", (1, 1, 1), ("202..203", "204..205"), augmentations=(NO_AUGMENTATION, mirror, both)
    )
    assert [rounds.augmentation_of(m) for m in range(3)] == [NO_AUGMENTATION, mirror, both]
    plain = Recipe("model2", "200..201", (1, 1), ("202..203",))
    assert [plain.augmentation_of(m) for m in range(2)] == [NO_AUGMENTATION, NO_AUGMENTATION]
    with pytest.raises(ValueError, match="2 models needs 2 augmentations, not 1"):
        Recipe("model2", "200..201", (1, 1), ("202..203",), augmentations=(mirror,))


def test_a_recipe_names_the_epochs_of_each_of_its_models():
    assert Recipe("model2", "200..201", (3, 1, 2), ("202..203", "204..205")).epochs[2] == 2
    with pytest.raises(ValueError, match="3 models needs 3 epoch counts, not 2"):
        Recipe("model2", "200..201", (3, 1), ("202..203", "204..205"))


def test_the_maze_recipe_for_the_image_only_network_hides_no_command():
    recipe = RECIPES["maze"]
    models = range(len(recipe.dagger_seeds) + 1)
    image_only = recipe.for_arch("maze")
    assert image_only.arch == "maze"
    assert all(image_only.augmentation_of(m).hide_command == 0.0 for m in models)
    assert all(recipe.augmentation_of(m).hide_command > 0 for m in models)  # the command network's own hide some
