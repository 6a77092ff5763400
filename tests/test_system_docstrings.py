"""Every LeafSystem of the package opens with its docstring, which names each of its ports
under "Input ports" / "Output ports" (Drake's convention; ``systems/ds_source.py``)."""

from __future__ import annotations

import importlib
import inspect
import re
from pathlib import Path

import pytest
from pydrake.systems.framework import LeafSystem

import handover_drake

PACKAGE = Path(handover_drake.__file__).parent
#: A port declaration with its name as the first argument.
DECLARED = re.compile(r'Declare(?:Vector|Abstract|State)(Input|Output)Port\(\s*"(\w+)"')


def leaf_systems():
    """``(module name, class)`` of every LeafSystem class defined in the package."""
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if "LeafSystem" not in path.read_text():
            continue
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        module = importlib.import_module(name)
        found += [(name, c) for c in vars(module).values()
                  if inspect.isclass(c) and issubclass(c, LeafSystem)
                  and c.__module__ == name]
    return found


SYSTEMS = leaf_systems()


def test_the_package_has_leaf_systems_to_check():
    names = {c.__name__ for _, c in SYSTEMS}
    assert {"ReleaseLogic", "ReceiverGraspLogic", "JointGraspDetection", "Watchdog",
            "PerceivedJointGrasp", "FixedSiteTarget"} <= names


@pytest.mark.parametrize("system", [c for _, c in SYSTEMS], ids=lambda c: c.__name__)
def test_a_leaf_system_docstring_comes_first_and_names_its_ports(system):
    assert system.__doc__, f"{system.__name__}: no docstring (is it the first statement?)"
    docs = "".join(k.__doc__ or "" for k in system.__mro__
                   if k.__module__.startswith("handover_drake"))
    for kind, port in DECLARED.findall(inspect.getsource(system)):
        assert f"{kind} port" in docs, f"{system.__name__}: no '{kind} ports' section"
        assert re.search(rf"\b{port}\b", docs), f"{system.__name__}: port {port} undocumented"
