"""Tasks on a Ray cluster, each driven again where its worker died, and counted.

Ray's own retries are off: a task whose worker dies (killed, out of memory, its machine gone) is
submitted again here, up to MAX_ATTEMPTS times, so its outcome counts the attempts. A task lost
every time comes back as lost, with why; the caller decides what a lost one means (an evaluation
reports the course as lost, a dataset refuses to be built without it). Nothing is dropped.

The code travels as Ray's `py_modules`: this checkout's own packages, so every worker runs the
code of the machine that asked, whatever is installed there. An exception the task itself raises
is not a lost worker: it is raised here.
"""

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

MAX_ATTEMPTS = 3
RAY_HELP = (
    "run the courses as tasks on a Ray cluster (pip install 'navrun[cluster]'): its head's ADDRESS, or none for "
    "the cluster this machine is part of, else a Ray started here"
)


@dataclass(frozen=True)
class Outcome:
    index: int  # the task's place in the list given
    value: Any  # what the task returned; None if lost
    attempts: int
    lost: str = ""  # why the last attempt's worker died, if every attempt's did


def ray_map(
    function: Callable[..., Any], arguments: Sequence[tuple[Any, ...]], address: str, packages: Sequence[ModuleType]
) -> Iterator[Outcome]:
    """function(*each) as Ray tasks on the cluster at address ("": the one this machine belongs
    to, else a Ray started here), yielding each outcome as it comes in. An argument that several
    tasks share (the same object: a model's bytes, a recording plan) goes into Ray's object
    store once, not once per task."""
    try:
        import ray  # here, not above: importing Ray takes a second that no other command should pay
    except ImportError:
        raise ValueError("--ray needs Ray: pip install 'navrun[cluster]'") from None
    ray.init(address=address or None, runtime_env={"py_modules": list(packages)}, log_to_driver=False,
             logging_level="warning")  # fmt: skip
    try:
        remote = ray.remote(max_retries=0)(function)
        stored: dict[int, Any] = {}  # id() of an argument (alive in arguments throughout) -> its reference

        def by_reference(value: Any) -> Any:
            if id(value) not in stored:
                stored[id(value)] = ray.put(value)
            return stored[id(value)]

        # A task's arguments that are references reach it as their values.
        referenced = [tuple(by_reference(value) for value in each) for each in arguments]
        attempts = [1] * len(arguments)
        pending = {remote.remote(*each): index for index, each in enumerate(referenced)}
        while pending:
            [ref], _ = ray.wait(list(pending), num_returns=1)
            index = pending.pop(ref)
            try:
                value = ray.get(ref)
            except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                    ray.exceptions.ObjectLostError) as exc:  # fmt: skip
                if attempts[index] < MAX_ATTEMPTS:
                    attempts[index] += 1
                    pending[remote.remote(*referenced[index])] = index
                    continue
                yield Outcome(index, None, attempts[index], f"{type(exc).__name__}: {exc}")
                continue
            yield Outcome(index, value, attempts[index])
    finally:
        ray.shutdown()


def write_files(folder: Path, files: dict[str, bytes]) -> None:
    """Files that came by value, each at its relative path under folder."""
    for name, data in files.items():
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)


def in_order(outcomes: Iterator[Outcome], count: int) -> Iterator[Outcome]:
    """The outcomes in the order of their tasks, each as soon as those before it are in."""
    waiting: dict[int, Outcome] = {}
    following = 0
    for outcome in outcomes:
        waiting[outcome.index] = outcome
        while following in waiting:
            yield waiting.pop(following)
            following += 1
    if following != count:
        raise RuntimeError(f"Ray gave {following} of {count} outcomes")
