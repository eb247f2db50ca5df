"""The one validator every TOML file goes through (registry and claims alike)."""

from dataclasses import dataclass, field
from pathlib import Path

import pytest

from suites.definition.schema import DefinitionError, Place, read_fields, rule


@dataclass(frozen=True)
class Thing:
    name: str = field(metadata=rule(read=False))
    count: int = field(metadata=rule(minimum=1))
    kind: str = field(metadata=rule(default="plain"))  # required by the dataclass, optional in the file
    rate: float = 0.5
    mode: str = field(default="a", metadata=rule(choices=("a", "b")))
    flag: bool = False
    tags: tuple[str, ...] = ()
    inner: str = field(default="x", metadata=rule(key="sub.inner", choices=("x", "y")))
    limit: int | None = None


PLACE = Place(Path("f.toml"), "things.t")


def error(table) -> str:
    with pytest.raises(DefinitionError) as info:
        read_fields(Thing, PLACE, table, given={"name": "t"})
    return str(info.value)


def test_a_good_table_with_defaults_filled_in():
    values = read_fields(Thing, PLACE, {"count": 2, "rate": 1, "tags": ["u", "v"], "sub": {"inner": "y"}},
                         given={"name": "t"})
    assert Thing(**values) == Thing("t", 2, "plain", 1.0, "a", False, ("u", "v"), "y", None)
    assert isinstance(values["rate"], float)  # an integer is a number


@pytest.mark.parametrize("table,expect", [
    ({}, "field 'things.t.count': required field is missing"),
    ({"count": 0}, "field 'things.t.count': must be >= 1, got 0"),
    ({"count": 2.5}, "must be an integer, got 2.5"),
    ({"count": True}, "must be an integer, got True"),  # a boolean is not a number
    ({"count": 1, "rate": False}, "field 'things.t.rate': must be a number, got False"),
    ({"count": 1, "mode": "c"}, "'c' is not allowed; allowed: a, b"),
    ({"count": 1, "tags": "u"}, "field 'things.t.tags': must be a list"),
    ({"count": 1, "tags": ["u", 3]}, "field 'things.t.tags[1]': must be a string, got 3"),
    ({"count": 1, "sub": {"inner": "z"}}, "field 'things.t.sub.inner': 'z' is not allowed; allowed: x, y"),
    ({"count": 1, "sub": {"other": 1}}, "field 'things.t.sub.other': unknown field; allowed: inner"),
    ({"count": 1, "sub": 3}, "field 'things.t.sub': must be a table"),
    ({"count": 1, "cuont": 1}, "field 'things.t.cuont': unknown field; allowed: count, kind, rate, mode, flag, tags, sub, limit"),
])
def test_mistakes_are_one_line_naming_file_field_and_what_is_allowed(table, expect):
    msg = error(table)
    assert msg.startswith("f.toml: ") and expect in msg and "\n" not in msg


def test_only_present_reads_just_the_given_keys():
    assert read_fields(Thing, PLACE, {"rate": 2}, only_present=True) == {"rate": 2.0}
