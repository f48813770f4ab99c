"""Every law is one kernel: the code the operation counter counts is the code the diagram runs."""

import importlib
import pkgutil

import numba
import numpy as np
import pytest

import mm_drake
from mm_drake import jit
from mm_drake.compute.partition import default_tasks
from mm_drake.dynamics import impedance_law
from mm_drake.hardware import dac_amplifier, position_velocity_unit, strain_gauge_adc
from mm_drake.systems import (
    impedance_force,
    impedance_position,
    joint_servo,
    macro_ik,
    macro_state_estimator,
    macro_trajectory,
    safety_monitor,
)


def _package_kernels() -> dict[str, object]:
    kernels = {}
    for module_info in pkgutil.walk_packages(mm_drake.__path__, "mm_drake."):
        if module_info.name.endswith(".__main__"):
            continue  # a script: importing it runs it
        module = importlib.import_module(module_info.name)
        for name, value in vars(module).items():
            if jit.is_kernel(value) and value.py_func.__module__ == module.__name__:
                kernels[f"{module.__name__}.{name}"] = value
    return kernels


KERNELS = _package_kernels()


def test_the_package_has_its_kernels():
    assert len(KERNELS) >= 50


@pytest.mark.parametrize("name", sorted(KERNELS))
def test_the_interpreted_form_runs_the_compiled_kernels_own_code(name):
    kernel = KERNELS[name]
    python = jit.interpreted(kernel)
    assert python.__code__ is kernel.py_func.__code__
    for callee in python.__code__.co_names:
        value = kernel.py_func.__globals__.get(callee)
        if jit.is_kernel(value):
            assert python.__globals__[callee].__code__ is value.py_func.__code__


def test_interpreted_refuses_a_plain_function():
    with pytest.raises(TypeError, match="is not a kernel"):
        jit.interpreted(len)


def test_the_partition_counts_the_kernels_the_systems_run(monkeypatch):
    """The cost model's counts come from ``interpreted`` of the very kernels each system's
    event calls (the systems' modules hold the same dispatcher objects)."""
    counted = set()
    original = jit.interpreted

    def recording(kernel):
        counted.add(kernel)
        return original(kernel)

    monkeypatch.setattr(jit, "interpreted", recording)
    default_tasks()
    run_by_systems = {
        impedance_force.force_group,
        impedance_position.position_group,
        joint_servo.servo_tick,
        macro_state_estimator.estimate_state,
        strain_gauge_adc.gauge_reading,
        dac_amplifier.dac_write,
        macro_ik.closed_form_update,
        macro_trajectory.prepare,
        macro_trajectory.apply_move,
        safety_monitor.safety_update,
    }
    assert impedance_force.force_group is impedance_law.force_group
    assert position_velocity_unit.sensor_messages in KERNELS.values()
    assert run_by_systems <= counted


def test_bind_replaces_the_attribute_by_the_dispatchers_own_compiled_code():
    from mm_drake.physics.tool_wrench import add_contact

    class Owner:
        pass

    owner = Owner()
    jit.bind(owner, "add", add_contact)
    sums = np.zeros(6)
    owner.add(sums, np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.0, -1.0]), 1.0)
    signature = (numba.typeof(sums),) * 3 + (numba.float64,)
    assert owner.add is add_contact.overloads[signature].entry_point
    # The bound call and the dispatcher's agree to the bit: F = (1, 2, 3), p x F.
    again = np.zeros(6)
    add_contact(again, np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.0, -1.0]), 1.0)
    owner.add(sums, np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.0, -1.0]), -1.0)
    np.testing.assert_array_equal(sums, 0.0)
    np.testing.assert_array_equal(again, [1.0, 2.0, 3.0, 2.0, -2.5, 1.0])


def test_bind_of_a_plain_function_sets_the_function():
    class Owner:
        pass

    owner = Owner()
    jit.bind(owner, "length", len)
    assert owner.length is len
