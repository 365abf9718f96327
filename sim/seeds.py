"""Course seed ranges as people write them: `7`, `0..19` (inclusive), or `0..9,20..29`."""

MAX_SEEDS = 10_000


def parse_seeds(text: str) -> list[int]:
    """Raises ValueError naming the bad part."""
    seeds: list[int] = []
    for part in text.split(","):
        first, dots, last = part.strip().partition("..")
        try:
            low = int(first)
            high = int(last) if dots else low
        except ValueError:
            raise ValueError(f"seeds {text!r}: {part!r} is not N or A..B with whole numbers") from None
        if low < 0 or high < low:
            raise ValueError(f"seeds {text!r}: {part!r} must count up from 0 or more")
        seeds += range(low, high + 1)
    if len(seeds) > MAX_SEEDS or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds {text!r}: at most {MAX_SEEDS} seeds, none twice")
    return seeds
