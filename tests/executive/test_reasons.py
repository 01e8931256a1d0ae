"""The reason-code registries: every raise names a registered code, the tree loader refuses a code no registry
holds, and `executive show --nodes-model` lists them all."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from executive.cli import main
from executive.errors import REGISTRIES, tree_reasons
from hardware.errors import HardwareError
from motion.errors import PlanningError
from perception.errors import PerceptionError

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ("executive", "perception", "motion", "hardware")
# A reason given as a string literal where a registry member belongs.
LITERAL_REASON = re.compile(
    r"\b(?:PerceptionError|PlanningError|HardwareError|InstructionError|refuse|self\.fail|_fault|_finish)"
    r"\(\s*f?\"[a-z_]+\""
)


def test_no_raise_names_its_reason_as_a_bare_string():
    offenders = [f"{path.relative_to(REPO)}:{text[:60]}" for package in PACKAGES for path in (REPO / package).rglob("*.py")
                 for text in LITERAL_REASON.findall(path.read_text())]
    assert offenders == []


@pytest.mark.parametrize("error", [PerceptionError, PlanningError, HardwareError])
def test_an_unregistered_code_fails_where_it_is_raised(error):
    with pytest.raises(ValueError, match="not a valid"):
        error("no_such_code", "a typo")


def test_the_registries_do_not_give_one_code_two_meanings_in_the_tree():
    seen: dict[str, str] = {}
    for package, registry in REGISTRIES.items():
        for member in registry:
            assert re.fullmatch(r"[a-z][a-z_]*", member.value) and member.meaning
            seen.setdefault(member.value, package)
    assert set(seen) == set(tree_reasons())


def test_an_unknown_code_in_a_tree_is_refused_with_its_line(tmp_path, capsys):
    tree = (REPO / "trees" / "grasp_cycle.xml").read_text().replace("recover_on=\"unreachable,", "recover_on=\"unreachble,")
    path = tmp_path / "typo.xml"
    path.write_text(tree)
    assert main(["show", str(path)]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert re.search(rf"{re.escape(str(path))}:\d+: RecoveryNode: 'recover_on' names unknown reason code 'unreachble' "
                     r"\(did you mean unreachable\?\)", line), line


def test_the_nodes_model_lists_every_reason_code(capsys):
    assert main(["show", "--nodes-model"]) == 0
    out = capsys.readouterr().out
    for code, member in tree_reasons().items():
        assert re.search(rf"^\s+\w+\s+{code}\s+", out, re.M), code
