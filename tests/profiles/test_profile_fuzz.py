"""The profile loader under arbitrary overrides: a valid profile, or one ProfileError line, never a crash."""

from hypothesis import example, given, settings
from hypothesis import strategies as st

from profiles import ProfileError, load_profile
from profiles.loader import PROFILE_DIR
from profiles.toml import loads


def _keys(table: dict, prefix: str = "") -> list[str]:
    keys = []
    for name, value in table.items():
        keys += _keys(value, f"{prefix}{name}.") if isinstance(value, dict) else [f"{prefix}{name}"]
    return keys


KEYS = sorted(set(_keys(loads((PROFILE_DIR / "spherical.toml").read_text()))))
scalars = st.one_of(
    st.integers(-(2**40), 2**40).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(
        lambda x: {"nan": "nan", "inf": "inf", "-inf": "-inf"}.get(str(x), repr(x))
    ),
    st.booleans().map(lambda b: str(b).lower()),
    st.text(max_size=12).map(lambda t: '"' + t.replace("\\", "\\\\").replace('"', '\\"') + '"'),
)
values = st.one_of(
    scalars, st.lists(scalars, max_size=8).map(lambda xs: "[" + ", ".join(xs) + "]"), st.text(max_size=20)
)
assignments = st.lists(
    st.tuples(st.one_of(st.sampled_from(KEYS), st.text(max_size=16)), values).map(lambda kv: f"{kv[0]}={kv[1]}"),
    max_size=4,
)


@settings(max_examples=400, deadline=None)
@given(assignments)
@example(['actuation.max_speed_mps="\n"'])  # found here: the error echoed the newline, two lines
@example(["preprocess.kind=[]"])  # found here: a list where a variant's kind goes did not hash (TypeError)
def test_any_overrides_give_a_profile_or_one_error_line(sets):
    try:
        profile = load_profile("spherical", sets=sets, system_dir=None)
    except ProfileError as exc:
        assert "\n" not in str(exc) and str(exc)
        return
    assert profile.rate_hz > 0 and profile.period_ns > 0 and profile.steering.classes_deg


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=400))
def test_any_layer_file_gives_a_profile_or_one_error_line(tmp_path_factory, text):
    layer = tmp_path_factory.mktemp("layer") / "layer.toml"
    layer.write_text(text, encoding="utf-8")
    try:
        load_profile("spherical", [layer], system_dir=None)
    except ProfileError as exc:
        assert "\n" not in str(exc) and str(exc)
