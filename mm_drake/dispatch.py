"""What pydrake does for a Python ``LeafSystem`` at every simulator step, and how the diagram
keeps it from costing more than it must.

After every step that ran an unrestricted update Drake's simulator asks every leaf system for
its active witness functions (``Simulator::RedetermineActiveWitnessFunctionsIfNecessary`` calls
``System::GetWitnessFunctions`` down the diagram), and the plant's step is one: a discrete
MultibodyPlant with sampled output ports advances its state in an unrestricted update, so
this happens at every plant step. For a Python ``LeafSystem`` pydrake's
C++ trampoline first looks for a Python override named ``DoGetWitnessFunctions``. pybind11
remembers a class whose attribute of that name turned out to be a C++ function ("not
overridden", a hash-set lookup from then on), but it remembers nothing when the attribute does
not exist at all: then every call repeats a failing ``getattr`` from C++, which builds and
clears an ``AttributeError`` (profiled with ``py-spy record --native``: the trampoline's
``PyObject_GetAttrString``). With the diagram's 13 Python systems and about 2,000 steps per
simulated second that lookup was 7 to 8 % of the whole diagram's wall time (measured by
building the diagram with and without :func:`skip_witness_lookup` in one process and advancing
both alternately; the logs were bitwise equal).

:func:`skip_witness_lookup` gives each such class pydrake's C++ binding
``LeafSystem.GetWitnessFunctions`` under the name ``DoGetWitnessFunctions``: pybind11 then
finds a C++ function, caches the class as not overriding, and calls Drake's own
``DoGetWitnessFunctions`` (which returns no witness functions), exactly what ran before,
without the lookup. A class that defines or inherits a Python ``DoGetWitnessFunctions`` is
left alone.
"""

from __future__ import annotations

from pydrake.systems.framework import Diagram, LeafSystem, System

WITNESS_OVERRIDE = "DoGetWitnessFunctions"
"""The name pydrake's trampoline looks up on a Python LeafSystem at every step."""


def python_leaf_classes(system: System) -> list[type]:
    """The Python ``LeafSystem`` subclasses of the leaves of ``system`` (recursively through
    diagrams), each once, in the order first met; pydrake's own classes (the C++ primitives,
    the plant) are not among them."""
    found: dict[type, None] = {}

    def visit(node: System) -> None:
        if isinstance(node, Diagram):
            for child in node.GetSystems():
                visit(child)
        elif isinstance(node, LeafSystem) and _is_python_class(type(node)):
            found.setdefault(type(node), None)

    visit(system)
    return list(found)


def _is_python_class(cls: type) -> bool:
    """Whether ``cls`` is defined outside pydrake (pydrake's bindings of C++ systems, and its
    few Python systems, are left as they are)."""
    return not cls.__module__.startswith("pydrake.")


def skip_witness_lookup(system: System) -> list[type]:
    """Stops pydrake's per-step lookup of a Python ``DoGetWitnessFunctions`` for every Python
    LeafSystem class in ``system`` that has none (module docstring); returns the classes
    changed now (none on a second call). What the systems compute is unchanged: they still
    have no witness functions."""
    changed = []
    for cls in python_leaf_classes(system):
        if getattr(cls, WITNESS_OVERRIDE, None) is None:
            setattr(cls, WITNESS_OVERRIDE, LeafSystem.GetWitnessFunctions)
            changed.append(cls)
    return changed
