"""`navrun train-sim --profile P --out DIR`: the one command that rebuilds a bundled model from its world.

The recipe, with every number fixed here so the model card can name it:
1. record the training courses with the expert and its perturbations (`navrun dataset sim`);
2. train a first model on them;
3. DAgger, once per entry of `dagger_seeds`: the latest model drives those courses while the
   expert labels every frame, so the data covers the states the model itself gets into; then a
   new model is trained on all the data so far, with the recipe's augmentation for it, from
   scratch or, with `warm_start`, from the model before. The last one is the result. A later
   round drives new courses: the model's mistakes on courses it has not seen are the ones left
   to correct.
Evaluation seeds (0..19 in the model cards) are never among the training seeds.
"""

import argparse
import json
import os
import platform
import shutil
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from export.augment import NO_AUGMENTATION, Augmentation
from export.data import read_dataset
from export.event_train import EventTrainOptions, train_event_pipeline
from export.goal_data import Pairs, roll_out, sample_pairs
from export.goal_train import GoalTrainOptions, train_goal_model
from export.models import ARCHITECTURES, SphericalConfig, config_for, takes_previous_command
from export.sim_dataset import make_sim_dataset, read_provenance
from export.train import TrainOptions, train
from profiles import Profile, load_profile
from profiles.schema import ImagePreprocess, Standardise
from sim.seeds import parse_seeds
from sim.style import STYLE_CHOICES, Style, load_style

HELP = "rebuild a profile's model from its simulated world: data, a first model, DAgger data, the final model"


@dataclass(frozen=True)
class Recipe:
    arch: str
    seeds: str  # the expert's courses
    # How many epochs each model trains: model 0, then one per DAgger round. The best epoch's
    # weights are kept, so an epoch after the last best one only costs time.
    epochs: tuple[int, ...]
    dagger_seeds: tuple[str, ...] = ()  # the courses of each DAgger round
    every: int | None = None  # keep every Nth frame; None: 10 per second of course
    batch_size: int = 64  # "Uncalibrated Spherical Images"'s 10 is four times slower per sample on two cores
    lr: float = 0.01  # Adagrad; the papers' 1e-4 and 1e-5 do not converge in these epochs at batch 64
    # How each model trains: model 0, then one per DAgger round; none given, none augmented. Each
    # model but the last drives the next round, so its augmentation shapes the data after it too.
    augmentations: tuple[Augmentation, ...] = ()
    # Each model after a DAgger round trains on from the one before instead of from scratch, so
    # `epochs` can be fewer: most of what it learns is already learnt.
    warm_start: bool = False

    def __post_init__(self) -> None:
        models, given = 1 + len(self.dagger_seeds), len(self.augmentations)
        if given and given != models:
            raise ValueError(f"a recipe with {models} models needs {models} augmentations, not {given}")
        if len(self.epochs) != models:
            raise ValueError(f"a recipe with {models} models needs {models} epoch counts, not {len(self.epochs)}")

    def augmentation_of(self, model: int) -> Augmentation:
        """How model N (0 the first, then one per DAgger round) trains."""
        return self.augmentations[model] if self.augmentations else NO_AUGMENTATION

    def for_arch(self, arch: str) -> "Recipe":
        """The same recipe for another network; one that takes no previous command has none to hide."""
        augmentations = self.augmentations
        if not takes_previous_command(config_for(arch)):
            augmentations = tuple(replace(a, hide_command=0.0) for a in augmentations)
        return replace(self, arch=arch, augmentations=augmentations)

    def training_seeds(self) -> set[int]:
        """Every course the recipe records, for the expert or for DAgger."""
        return {seed for seeds in (self.seeds, *self.dagger_seeds) for seed in parse_seeds(seeds)}


RECIPES = {
    "scooter": Recipe(arch="scooter", seeds="100..139", epochs=(30, 20, 20), dagger_seeds=("100..139", "140..179")),
    # Many courses, few frames each: at 1 m/s, frames 10 cm apart are near copies, and one look
    # (lighting, colours) per course is what a model overfits to when courses are few.
    # Two DAgger rounds on 20 new trails each: the model must see every frame it drives on, 100 a
    # second, so a round costs about 1.1 s of rendering and inference per metre of trail on one core.
    # The models after the first also train on mirrored frames (export/augment.py), with the
    # mirrored class: after one round, mean completion 0.948 against 0.927 without; after the
    # second, 0.984 (profiles/spherical.md). They train on from the model before: from scratch, 4
    # epochs each took the recipe to 43 minutes. The epochs are where each model's validation loss
    # was least: model 0's after its third of 5, model 1's after its first of 2, the last model's
    # after its second of 2; model 0's fourth and fifth took 2.3 minutes.
    "spherical": Recipe(
        arch="model2",
        seeds="200..259",
        epochs=(3, 1, 2),
        every=40,
        dagger_seeds=("260..279", "280..299"),
        augmentations=(NO_AUGMENTATION, Augmentation(mirror=True), Augmentation(mirror=True)),
        warm_start=True,
    ),
    # The "wandering" data of "Navigation in Simulation": the expert drives every maze and now
    # and then turns the wrong way for a moment; two DAgger rounds then add the states the model
    # itself gets into, with its own previous commands (the second raised 40 validation mazes
    # finished from 38 to 40, and 100 evaluation mazes from 90 to 96). The frames are not
    # mirrored: an arrow mirrored points the other way, and the previous command would have to follow.
    # Half the frames train with no previous command, so the frame decides and the command only
    # helps (profiles/maze.md: fed on every frame, the command was copied into side openings).
    "maze": Recipe(
        arch="maze_command",
        seeds="100..159",
        epochs=(10, 8, 8),
        every=4,  # 5 frames a second of maze: at 0.5 m/s, 10 cm apart
        dagger_seeds=("160..189", "190..219"),
        lr=0.002,
        augmentations=(Augmentation(hide_command=0.5),) * 3,
    ),
}


@dataclass(frozen=True)
class EventRecipe:
    """Teach and repeat: the expert, with perturbations, drives repeats of the profile's taught
    route (world.site), each with its own start pose, look and sensor noise; both stages train on
    every tick of them (export/event_train.py). Repeats never trained on measure them."""

    seeds: str  # the taught drives
    held_out_seeds: str  # drives for depth RMSE and accuracy while training, never trained on
    options: EventTrainOptions

    def training_seeds(self) -> set[int]:
        return set(parse_seeds(self.seeds)) | set(parse_seeds(self.held_out_seeds))


# No DAgger round: one, driven by this recipe's pipeline on repeats 110..119, lowered completion
# from 0.803 to 0.579 and path selection from 1.000 to 0.970 (profiles/event.md).
EVENT_RECIPES = {"event": EventRecipe(seeds="100..109", held_out_seeds="190..191", options=EventTrainOptions())}


@dataclass(frozen=True)
class GoalRecipe:
    """Views sampled around goals in the training rooms, labelled by the expert; a first model;
    then DAgger rounds, each the latest model driving from the starts of new rooms, every view it
    got to labelled by the expert, and the model trained on, on all of it."""

    rooms: str
    goals_per_room: int
    per_goal: int
    held_out_rooms: str  # pairs for the held-out accuracy and confusion while training
    first: GoalTrainOptions
    later: GoalTrainOptions = field(default_factory=lambda: GoalTrainOptions(epochs=2, lr=3e-4))  # after a DAgger round
    dagger_rooms: tuple[str, ...] = ()
    # Keep every Nth view of a rollout: 2 a second. Every second view, with the heading expert,
    # made the failing rooms' repeated views a fifth of the pairs, and the round lowered rooms
    # 0..19 reached from 13 to 5 (profiles/goal.md).
    dagger_every: int = 10

    def training_seeds(self) -> set[int]:
        seeds = (self.rooms, self.held_out_rooms, *self.dagger_rooms)
        return {seed for text in seeds for seed in parse_seeds(text)}


GOAL_RECIPES = {
    "goal": GoalRecipe(
        rooms="100..339",
        goals_per_room=4,
        per_goal=25,
        held_out_rooms="900..919",
        first=GoalTrainOptions(epochs=6),
        # No DAgger round: with the centre crop of before, one on rooms 400..479 added 1 room of
        # 100; with the whole frame it is not tried yet (profiles/goal.md).
    )
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--profile",
        required=True,
        choices=sorted({*RECIPES, *EVENT_RECIPES, *GOAL_RECIPES}),
        help="the bundled profile to rebuild",
    )
    parser.add_argument("--out", type=Path, required=True, help="folder for the datasets, the runs and model.onnx")
    parser.add_argument("--seed", type=int, default=0, help="seed of the perturbations and of training")
    parser.add_argument(
        "--style",
        default="default",
        help=f"the look to train in (default: default, as the bundled models): {STYLE_CHOICES}, such as your site's",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=len(os.sched_getaffinity(0)),
        help="courses recorded at once (default: one per CPU); the frames are the same",
    )
    parser.add_argument(
        "--ray",
        nargs="?",
        const="",
        metavar="ADDRESS",
        help="record the courses as tasks on a Ray cluster: its head's ADDRESS, or none for the cluster this "
        "machine is part of (training stays here); not for goal, whose views and rollouts are made here",
    )
    parser.add_argument(
        "--arch",
        choices=ARCHITECTURES,
        help="train this architecture with the profile's recipe instead of its own (maze: maze, image only)",
    )


def run(args: argparse.Namespace) -> int:
    style = load_style(args.style)  # before anything is recorded: a bad style file costs one error line
    if args.profile in EVENT_RECIPES or args.profile in GOAL_RECIPES:
        if args.arch:
            raise ValueError(f"--arch: profile {args.profile} trains its own networks, not one of {ARCHITECTURES}")
        if args.profile in GOAL_RECIPES:
            if args.ray is not None:
                raise ValueError(f"--ray: profile {args.profile} records no courses; it makes its views here")
            return _run_goal(GOAL_RECIPES[args.profile], style, args)
        return _run_event(EVENT_RECIPES[args.profile], style, args)
    recipe = RECIPES[args.profile]
    if args.arch:
        recipe = recipe.for_arch(args.arch)
    profile = load_profile(args.profile)
    out: Path = args.out
    steps = StepTimer()
    folders = [out / "data-expert"]
    make_sim_dataset(
        profile,
        style,
        parse_seeds(recipe.seeds),
        folders[0],
        every=recipe.every,
        seed=args.seed,
        jobs=args.jobs,
        ray_address=args.ray,
    )
    steps.done("expert data")
    model = _train(recipe, profile, folders, out / "model-0", recipe.epochs[0], args.seed, recipe.augmentation_of(0))
    steps.done("model 0")
    for round_, round_seeds in enumerate(recipe.dagger_seeds, start=1):
        folders.append(out / f"data-dagger-{round_}")
        make_sim_dataset(
            profile,
            style,
            parse_seeds(round_seeds),
            folders[-1],
            every=recipe.every,
            seed=args.seed,
            driver=[model],
            jobs=args.jobs,
            ray_address=args.ray,
        )
        steps.done(f"DAgger data {round_}")
        augmentation = recipe.augmentation_of(round_)
        start = model.with_name("checkpoint.pt") if recipe.warm_start else None
        epochs = recipe.epochs[round_]
        model = _train(recipe, profile, folders, out / f"model-{round_}", epochs, args.seed, augmentation, start)
        steps.done(f"model {round_}")
    shutil.copyfile(model, out / "model.onnx")
    timings = steps.with_total()
    summary = {"recipe": asdict(recipe), "seconds": timings, "machine": machine()}
    (out / "recipe.json").write_text(json.dumps(summary, indent=2))
    print(f"wrote {out / 'model.onnx'} in {timings['total'] / 60:.1f} min; copy it to profiles/{args.profile}.onnx")
    return 0


def machine() -> dict[str, Any]:
    """The CPU a recipe's seconds were measured on: between two machine types of the same size
    they have differed by more than a change to the recipe does."""
    cpu = platform.processor() or platform.machine()
    try:
        names = [line for line in Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("model name")]
    except OSError:  # not Linux
        names = []
    if names:
        cpu = names[0].split(":", 1)[1].strip()
    return {"cpu": cpu, "cpus": len(os.sched_getaffinity(0))}


class StepTimer:
    """The seconds each step of a recipe took, each said on stderr as it ends."""

    def __init__(self) -> None:
        self.began = self._last = time.monotonic()
        self.seconds: dict[str, float] = {}

    def done(self, name: str) -> None:
        now = time.monotonic()
        self.seconds[name] = round(now - self._last, 1)
        self._last = now
        print(f"train-sim: {name} took {self.seconds[name] / 60:.1f} min", file=sys.stderr)

    def with_total(self) -> dict[str, float]:
        return {**self.seconds, "total": round(time.monotonic() - self.began, 1)}


def _run_event(recipe: EventRecipe, style: Style, args: argparse.Namespace) -> int:
    profile = load_profile(args.profile)
    out: Path = args.out
    options = replace(recipe.options, seed=args.seed)
    timings: dict[str, float] = {}
    began = start = time.monotonic()
    folders = {"teach": out / "data-teach", "held_out": out / "data-held-out"}
    for name, seeds in (("teach", recipe.seeds), ("held_out", recipe.held_out_seeds)):
        make_sim_dataset(profile, style, parse_seeds(seeds), folders[name], every=1, seed=args.seed, jobs=args.jobs,
                         ray_address=args.ray)  # fmt: skip
    timings["drives"] = round(time.monotonic() - start, 1)
    start = time.monotonic()
    models = train_event_pipeline([folders["teach"]], [folders["held_out"]], profile, options, out / "models")
    timings["training"] = round(time.monotonic() - start, 1)
    stages = {stage.name: stage.path for stage in profile.model.stages}
    for made, name in ((models.depth, "depth"), (models.path, "path")):
        shutil.copyfile(made, out / stages[name])
    timings["total"] = round(time.monotonic() - began, 1)
    summary = {
        "recipe": asdict(recipe),
        "seconds": timings,
        "machine": machine(),
        "depth": models.depth_metrics,
        "path": models.path_metrics,
    }
    print("train-sim: " + ", ".join(f"{step} {seconds / 60:.1f} min" for step, seconds in timings.items()),
          file=sys.stderr)  # fmt: skip
    (out / "recipe.json").write_text(json.dumps(summary, indent=2))
    print(
        f"held-out depth RMSE {models.depth_metrics['held_out_rmse_m']:.3f} m, "
        f"tick accuracy {models.path_metrics['held_out_accuracy']:.3f}"
    )
    names = " and ".join(stages.values())
    print(f"wrote {names} in {out} in {timings['total'] / 60:.1f} min; copy them to profiles/")
    return 0


def _run_goal(recipe: GoalRecipe, style: Style, args: argparse.Namespace) -> int:
    profile = load_profile(args.profile)
    out: Path = args.out
    steps = StepTimer()
    rooms, held_out_rooms = parse_seeds(recipe.rooms), parse_seeds(recipe.held_out_rooms)
    parts = [sample_pairs(profile, style, rooms, recipe.goals_per_room, recipe.per_goal, args.seed)]
    held_out = sample_pairs(profile, style, held_out_rooms, 2, recipe.per_goal, args.seed + 1)
    steps.done("sampled pairs")
    data: dict[str, Any] = {"rooms": recipe.rooms, "held_out_rooms": recipe.held_out_rooms, "dagger_rooms": []}
    model = train_goal_model(parts[0], held_out, profile, replace(recipe.first, seed=args.seed), out / "model-0", data)
    steps.done("model 0")
    rollouts: list[dict[str, int]] = []
    for round_, round_rooms in enumerate(recipe.dagger_rooms, start=1):
        rolled = roll_out(profile, style, parse_seeds(round_rooms), model.path, recipe.dagger_every)
        parts.append(rolled.pairs)
        rollouts.append({result: rolled.results.count(result) for result in sorted(set(rolled.results))})
        print(f"train-sim: DAgger round {round_}: {rollouts[-1]}", file=sys.stderr)
        steps.done(f"DAgger rollouts {round_}")
        options = replace(recipe.later, seed=args.seed)
        data = {**data, "dagger_rooms": [*data["dagger_rooms"], round_rooms]}  # what this model trains on
        model = train_goal_model(
            Pairs.join(parts), held_out, profile, options, out / f"model-{round_}", data, start=model.weights
        )
        steps.done(f"model {round_}")
    shutil.copyfile(model.path, out / "model.onnx")
    timings = steps.with_total()
    summary = {
        "recipe": asdict(recipe),
        "seconds": timings,
        "machine": machine(),
        "metrics": model.metrics,
        "rollouts": rollouts,
    }
    (out / "recipe.json").write_text(json.dumps(summary, indent=2))
    print(f"held-out accuracy {model.metrics['held_out_accuracy']:.3f}; confusion (rows: the expert's move):")
    for row in model.metrics["confusion"]:
        print("  " + " ".join(f"{n:5d}" for n in row))
    print(f"wrote {out / 'model.onnx'} in {timings['total'] / 60:.1f} min; copy it to profiles/{args.profile}.onnx")
    return 0


def _train(
    recipe: Recipe,
    profile: Profile,
    folders: list[Path],
    out: Path,
    epochs: int,
    seed: int,
    augmentation: Augmentation,
    start: Path | None = None,
) -> Path:
    """Train on every folder so far, preprocessing as the profile says its model must, so the model
    drives the next round and ships without a second place that says how; from the checkpoint
    `start` if given."""
    samples = [sample for folder in folders for sample in read_dataset(folder)]
    info = {"folders": [read_provenance(f) for f in folders]}
    preprocess = profile.preprocess
    standardise: Standardise = "dataset"
    mask_radius_px: int | None = None
    lens_radius_px: int | None = None
    if isinstance(preprocess, ImagePreprocess):
        standardise = preprocess.standardise
        if isinstance(config_for(recipe.arch), SphericalConfig):
            mask_radius_px, lens_radius_px = preprocess.mask_radius_px, preprocess.lens_radius_px
    options = TrainOptions(
        recipe.arch,
        epochs=epochs,
        batch_size=recipe.batch_size,
        lr=recipe.lr,
        seed=seed,
        augmentation=augmentation,
        standardise=standardise,
        mask_radius_px=mask_radius_px,
        lens_radius_px=lens_radius_px,
    )
    train(samples, options, out, dataset_info=info, start=start)
    return out / "model.onnx"
