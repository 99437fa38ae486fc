"""Feature names, their target slots and kinds (hfa_marl/features.py)."""

from __future__ import annotations

import string

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hfa_marl import DONE, Feature, FeatureKind, ValidationError
from hfa_marl.features import KINDS, format_feature, is_valid_name, parse_feature

#: names as the features module defines them: a letter or '_', then letters,
#: digits, '_' and '-'
FIRST = string.ascii_letters + "_"
REST = FIRST + string.digits + "-"
names = st.builds(str.__add__, st.sampled_from(FIRST), st.text(REST, max_size=12))


@given(names, st.lists(names, max_size=4))
def test_format_then_parse_is_the_identity(base, args):
    text = format_feature(base, tuple(args))
    assert parse_feature(text) == (base, tuple(args))
    assert format_feature(*parse_feature(text)) == text


@given(names, st.lists(names, min_size=1, max_size=4), st.sampled_from(["", " ", "  "]))
def test_parse_ignores_spaces_around_names_and_formats_canonically(base, args, pad):
    text = f"{pad}{base}({pad}{f'{pad},{pad}'.join(args)}{pad}){pad}"
    assert parse_feature(text) == (base, tuple(args))
    assert format_feature(*parse_feature(text)) == f"{base}({', '.join(args)})"


def test_parse_examples():
    assert parse_feature("food-below-me") == ("food-below-me", ())
    assert parse_feature("distance-to(A)") == ("distance-to", ("A",))
    assert parse_feature("between(A, food)") == ("between", ("A", "food"))
    assert format_feature("distance-to", ()) == "distance-to"
    assert format_feature("between", ("A", "B")) == "between(A, B)"


@pytest.mark.parametrize(
    "bad",
    [
        "",
        "   ",
        "1st",
        "-x",
        "two words",
        "dist((",
        "dist(A",
        "dist A)",
        "dist()",
        "dist(A,)",
        "dist(,A)",
        "dist(A B)",
        "dist(1A)",
        "dist(A)(B)",
        "dist(A)x",
        "a.b",
        "a/b",
        "dist\n(A)",
    ],
)
def test_bad_feature_names_are_rejected(bad):
    with pytest.raises(ValidationError, match="bad feature name") as info:
        parse_feature(bad)
    assert repr(bad) in str(info.value)
    with pytest.raises(ValidationError):
        Feature(bad, "continuous")


@pytest.mark.parametrize("bad", [None, 3, ("x",), b"x"])
def test_a_feature_name_must_be_a_string(bad):
    with pytest.raises(ValidationError, match="must be a string"):
        parse_feature(bad)


def test_ground_replaces_bound_slots_only():
    f = Feature("distance-to(A)", "continuous")
    assert f.ground({"A": "station"}) == "distance-to(station)"
    assert f.ground({}) == "distance-to(A)"  # an unbound slot stays a slot
    assert f.ground({"B": "station"}) == "distance-to(A)"
    two = Feature("between(A, B)", "continuous")
    assert two.ground({"B": "nearest-food"}) == "between(A, nearest-food)"
    assert two.ground({"A": "B", "B": "A"}) == "between(B, A)"  # simultaneous
    # the base name is never a slot, and a feature without slots grounds to itself
    assert Feature("A", "continuous").ground({"A": "station"}) == "A"


@given(names, st.lists(names, min_size=1, max_size=3, unique=True), names)
def test_ground_of_a_slot_is_the_target_it_is_bound_to(base, args, target):
    f = Feature(format_feature(base, tuple(args)), "toroidal")
    grounded = f.ground({args[0]: target})
    assert parse_feature(grounded) == (base, (target, *args[1:]))


def test_feature_parts_kind_and_json():
    f = Feature("angle-to(A)", "toroidal")
    assert f.base == "angle-to"
    assert f.targets == ("A",)
    assert f.kind is FeatureKind.TOROIDAL
    assert f.to_json() == {"name": "angle-to(A)", "kind": "toroidal"}
    assert Feature("x", FeatureKind.CATEGORICAL) == Feature("x", "categorical")
    assert Feature("x", "continuous") != Feature("x", "categorical")
    assert hash(Feature("x", "continuous")) == hash(Feature("x", "continuous"))


def test_kind_parse_accepts_kinds_and_their_names():
    for kind in FeatureKind:
        assert FeatureKind.parse(kind) is kind
        assert FeatureKind.parse(kind.value) is kind
        assert kind == kind.value  # the str mixin: kinds compare to strings
    assert KINDS == ("categorical", "continuous", "toroidal")


@pytest.mark.parametrize("bad", ["angular", "Continuous", "", None, 3])
def test_kind_parse_errors_list_the_known_kinds(bad):
    with pytest.raises(ValidationError) as info:
        FeatureKind.parse(bad, where="features[2].kind")
    message = str(info.value)
    assert message.startswith("features[2].kind: unknown feature kind")
    assert repr(bad) in message
    for kind in KINDS:
        assert repr(kind) in message


def test_a_feature_with_a_bad_kind_names_the_feature():
    with pytest.raises(ValidationError, match=r"^distance-to\(A\): unknown feature"):
        Feature("distance-to(A)", "angular")


@pytest.mark.parametrize(
    "name", ["A", "a", "_", "_x", "go-to", "nearest-food", "x1", "a-1_b", DONE]
)
def test_valid_names(name):
    assert is_valid_name(name)


@pytest.mark.parametrize(
    "name",
    ["", "1a", "-a", "a b", " a", "a ", "a\n", "go-to(A)", "a.b", "a,b", "é", None, 3,
     ("a",)],
)
def test_invalid_names(name):
    assert not is_valid_name(name)


@given(names)
def test_every_valid_name_is_a_feature_name_without_slots(name):
    assert is_valid_name(name)
    assert parse_feature(name) == (name, ())
