"""Two models driven on the same courses, compared course by course.

Both drive the same seeds, so the courses are pairs, and what tells the models apart is only the
courses one finished and the other did not. The exact McNemar test asks whether those split
unevenly by more than chance: under "the models are as good", each such course is a fair coin's
toss, so the two-sided p-value is a binomial tail. The difference in mean completion gets a
percentile bootstrap over the pairs, drawn as `sim/intervals.py` draws.
"""

import math
from fractions import Fraction
from typing import Any

from sim.intervals import bootstrap_mean_interval

DECIDED_AT = 0.05  # the p-value below which the table says the courses tell the models apart


def mcnemar_exact_p(only_first: int, only_second: int) -> float:
    """The two-sided exact McNemar p-value of `only_first` and `only_second` discordant pairs: twice
    the binomial(n, 1/2) tail at the smaller count, at most 1; 1 with no discordant pair."""
    if only_first < 0 or only_second < 0:
        raise ValueError(f"discordant counts must not be negative, got {only_first} and {only_second}")
    total = only_first + only_second
    if total == 0:
        return 1.0
    tail = Fraction(sum(math.comb(total, k) for k in range(min(only_first, only_second) + 1)), 2**total)
    return float(min(Fraction(1), 2 * tail))


def paired_comparison(first: dict[str, Any], second: dict[str, Any]) -> dict[str, Any]:
    """The paired result of two `navrun eval` summaries over the same seeds."""
    by_seed = {c["seed"]: c for c in second["courses"]}
    if sorted(by_seed) != sorted(c["seed"] for c in first["courses"]):
        raise ValueError("the two evaluations drove different seeds")
    pairs = [(c, by_seed[c["seed"]]) for c in first["courses"]]
    done = [(a["result"] == "finished", b["result"] == "finished") for a, b in pairs]
    only_first = [a["seed"] for (a, _), (x, y) in zip(pairs, done, strict=True) if x and not y]
    only_second = [a["seed"] for (a, _), (x, y) in zip(pairs, done, strict=True) if y and not x]
    differences = [a["completion"] - b["completion"] for a, b in pairs]
    return {
        "first": first["label"],
        "second": second["label"],
        "courses": len(pairs),
        "both_finished": sum(x and y for x, y in done),
        "neither_finished": sum(not x and not y for x, y in done),
        "only_first": only_first,
        "only_second": only_second,
        "mcnemar_exact_p": round(mcnemar_exact_p(len(only_first), len(only_second)), 6),
        "mean_completion_difference": round(sum(differences) / len(differences), 4),
        "mean_completion_difference_95": [round(v, 4) for v in bootstrap_mean_interval(differences)],
    }


def format_comparison(comparison: dict[str, Any], first: dict[str, Any], second: dict[str, Any]) -> str:
    """The paired result as Markdown: a row per model, then what the test says."""
    one, other = comparison["first"], comparison["second"]
    p = comparison["mcnemar_exact_p"]
    low, high = comparison["mean_completion_difference_95"]
    if comparison["only_first"] or comparison["only_second"]:
        verdict = (
            f"the courses tell them apart at {DECIDED_AT}" if p < DECIDED_AT
            else f"the courses do not tell them apart at {DECIDED_AT}"
        )  # fmt: skip
    else:
        verdict = "no course was finished by one and not the other"
    lines = ["| model | mean completion (95 %) | finished (95 %) | collisions |", "|---|---:|---:|---:|"]
    for summary in (first, second):
        c_low, c_high = summary["mean_completion_95"]
        f_low, f_high = summary["finish_rate_95"]
        lines.append(
            f"| {summary['label']} | {summary['mean_completion']:.3f} ({c_low:.3f} to {c_high:.3f}) | "
            f"{summary['finished']}/{len(summary['courses'])} ({f_low:.3f} to {f_high:.3f}) | {summary['collisions']} |"
        )
    lines += [
        "",
        f"On the same {comparison['courses']} courses: both finished {comparison['both_finished']}, "
        f"only {one} {len(comparison['only_first'])}, only {other} {len(comparison['only_second'])}, "
        f"neither {comparison['neither_finished']}; exact McNemar p = {p:.4g} (two-sided): {verdict}.",
        f"Mean completion, {one} less {other}: {comparison['mean_completion_difference']:+.3f} "
        f"(95 %: {low:+.3f} to {high:+.3f}, paired bootstrap).",
    ]
    for label, seeds in ((one, comparison["only_first"]), (other, comparison["only_second"])):
        if seeds:
            lines.append(f"Finished only by {label}: seeds {', '.join(map(str, seeds))}.")
    return "\n".join(lines)
