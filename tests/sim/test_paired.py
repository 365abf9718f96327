"""Two evaluations compared course by course: the exact McNemar test on the courses only one finished."""

import pytest

from sim.paired import format_comparison, mcnemar_exact_p, paired_comparison


def test_the_exact_mcnemar_p_value_is_twice_the_binomial_tail():
    assert mcnemar_exact_p(0, 0) == 1.0  # nothing tells the two apart
    assert mcnemar_exact_p(1, 0) == 1.0  # one course is a coin's toss: 2 * 1/2
    assert mcnemar_exact_p(0, 6) == 2 / 64  # all six the same way: 2 * (1/2)^6
    assert mcnemar_exact_p(7, 3) == mcnemar_exact_p(3, 7) == 2 * (1 + 10 + 45 + 120) / 1024
    assert mcnemar_exact_p(10, 10) == 1.0  # capped: the two tails overlap at the middle
    with pytest.raises(ValueError):
        mcnemar_exact_p(-1, 2)


def _summary(label: str, results: dict[int, tuple[str, float]]) -> dict:
    courses = [{"seed": seed, "result": result, "completion": completion}
               for seed, (result, completion) in results.items()]  # fmt: skip
    finished = sum(c["result"] == "finished" for c in courses)
    return {"label": label, "courses": courses, "finished": finished, "collisions": 0,
            "mean_completion": sum(c["completion"] for c in courses) / len(courses),
            "mean_completion_95": [0.0, 1.0], "finish_rate_95": [0.0, 1.0]}  # fmt: skip


def test_courses_are_paired_by_seed_and_each_discordant_course_is_named():
    first = _summary("a", {0: ("finished", 1.0), 1: ("collision", 0.5), 2: ("finished", 1.0), 3: ("timeout", 0.2)})
    # The same seeds in another order: pairs are made by seed, not by position.
    second = _summary("b", {3: ("finished", 1.0), 2: ("finished", 1.0), 1: ("collision", 0.4), 0: ("off_course", 0.6)})
    comparison = paired_comparison(first, second)
    assert comparison["both_finished"] == 1 and comparison["neither_finished"] == 1
    assert comparison["only_first"] == [0] and comparison["only_second"] == [3]
    assert comparison["mcnemar_exact_p"] == 1.0
    assert comparison["mean_completion_difference"] == pytest.approx((0.4 + 0.1 - 0.8) / 4, abs=1e-4)
    low, high = comparison["mean_completion_difference_95"]
    assert low <= comparison["mean_completion_difference"] <= high
    text = format_comparison(comparison, first, second)
    assert "both finished 1, only a 1, only b 1, neither 1; exact McNemar p = 1 (two-sided)" in text
    assert "the courses do not tell them apart at 0.05" in text
    assert "Finished only by a: seeds 0." in text and "Finished only by b: seeds 3." in text


def test_two_evaluations_of_different_seeds_are_not_compared():
    with pytest.raises(ValueError, match="different seeds"):
        paired_comparison(_summary("a", {0: ("finished", 1.0)}), _summary("b", {1: ("finished", 1.0)}))
