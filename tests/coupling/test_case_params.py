"""The case parameter system: overrides by dotted key, typed parsing, errors that name the key."""
from dataclasses import dataclass, field

import pytest

from coupling.case import CaseArgumentError, apply_overrides, parse_case_args, require, require_each, require_positive


@dataclass(frozen=True)
class Box:
    size_m: tuple[float, float, float] = (0.1, 0.1, 0.16)
    cells: int = 8

    def __post_init__(self):
        require(all(s > 0 for s in self.size_m), "size_m", "must be positive", self.size_m)


@dataclass(frozen=True)
class Flow:
    depth_m: float = 0.1
    discharge_m3_s: float = 0.5
    steps: int = 2

    def __post_init__(self):
        require_positive(self, "depth_m", "discharge_m3_s")
        require_each(self, ("steps",), lambda n: n >= 1, "must be >= 1")


@dataclass(frozen=True)
class Case:
    box: Box = field(default_factory=Box)
    flow: Flow = field(default_factory=Flow)
    viscous: bool = True
    label: str = "a"


def test_nested_override_parses_by_type():
    p = apply_overrides(Case(), ["box.size_m=0.2,0.3,0.4", "box.cells=16", "viscous=false", "label=run 1"])
    assert p.box.size_m == (0.2, 0.3, 0.4) and p.box.cells == 16
    assert p.viscous is False and p.label == "run 1"
    assert Case().box.cells == 8, "defaults are never modified"


@pytest.mark.parametrize("assignment, words", [
    ("box.colour=red", "unknown parameter 'box.colour'"),
    ("boxx.cells=3", "unknown parameter 'boxx.cells'"),
    ("box.cells=3.5", "box.cells=3.5: expected an integer"),
    ("box.size_m=1,2", "expected 3 comma-separated values"),
    ("box.size_m=1,-2,3", "box.size_m must be positive"),
    ("viscous=maybe", "expected true or false"),
    ("box=3", "is a section"),
    ("flow.discharge_m3_s=0", "flow.discharge_m3_s must be finite and > 0"),
    ("flow.depth_m=-1", "flow.depth_m must be finite and > 0"),
    ("flow.steps=0", "flow.steps must be >= 1"),
    ("cells", "expected key=value"),
])
def test_bad_override_names_the_key(assignment, words):
    with pytest.raises(CaseArgumentError, match=words.replace("(", r"\(").replace(".", r"\.")):
        apply_overrides(Case(), [assignment])


def test_command_line_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exit_info:
        parse_case_args(Case(), ["--set", "box.cells=x", "--out", str(out)], "test case")
    assert exit_info.value.code == 2
    assert "box.cells=x" in capsys.readouterr().err
    assert not out.exists()


def test_command_line_returns_params_and_out(tmp_path):
    params, out, resume = parse_case_args(Case(), ["--set", "box.cells=4", "--out", str(tmp_path / "o")], "test case")
    assert params.box.cells == 4 and out == tmp_path / "o" and resume is False
