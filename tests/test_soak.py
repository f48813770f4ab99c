"""Soak: polishing the flat plate back and forth for 600 simulated seconds.

Checks that nothing drifts over a long run: the normal force's RMS in the last minute of the
slide is within 10 % of the first minute's (and so is its error's, within a stated floor), the
micro stays centred (its arm angles within a stated band of the centred configuration), and
the process's resident memory is flat (minute 2 against minute 10 of simulated time, read from
/proc/self/statm). The logger's samples are taken out and cleared every chunk, so the log does
not grow with the run and any growth is the diagram's own.

The 600 s run takes about ten minutes: ``make test-slow``. ``soak(60.0, window=10.0)`` is the
same test on a short horizon.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from mm_drake.diagram import LOG_PERIOD, build_diagram
from mm_drake.plan import SLIDE
from mm_drake.scenario import load_scenario

RASTER = [[-0.06, -0.03], [0.06, -0.03], [0.06, 0.0], [-0.06, 0.0], [-0.06, 0.03], [0.06, 0.03]]
"""polish_plate's raster; the soak runs it forth and back again and again."""
PASS_S = 8.0
"""A lower bound on one pass over the raster, s (0.42 m at 60 mm/s and the legs' ramps: 8.5 s)."""
CHUNK_S = 5.0
"""Simulated time between readings of the log (which is then cleared), s."""
FORCE_RMS_TOLERANCE = 0.10
"""Last minute's normal-force RMS against the first minute's, relative."""
ERROR_RMS_FLOOR_N = 0.02
"""Allowed growth of the normal-force error's RMS besides 10 % of the first minute's, N: the
gauges' quantisation (12 mN) and noise make minute-to-minute differences of this order."""
THETA_BAND_RAD = 0.05
"""Largest |theta - theta_centre| of any micro arm over the slide, rad: 5 mm at the 0.1 m arm,
a sixth of the ~30 mm half-workspace; the macro trajectory generator keeps the micro centred to
a few mm while sliding at 60 mm/s."""
MEMORY_MARGIN_BYTES = 30 * 2**20
"""Allowed growth of the resident memory from minute 2 to minute 10, bytes (30 MiB: allocator
noise and Python's caches, far below what a per-tick leak of even 10 bytes a sample would add
over the 480 s: a 2 kHz diagram with ~40 systems ticks ~10^8 times)."""


def resident_bytes() -> int:
    """The process's resident set size, bytes (/proc/self/statm: pages)."""
    with open("/proc/self/statm") as stream:
        pages = int(stream.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE")


def soak_scenario(duration: float):
    passes = int(np.ceil(duration / PASS_S)) + 1  # the slide lasts the whole run
    path = []
    for k in range(passes):
        path += RASTER if k % 2 == 0 else RASTER[::-1]
    return load_scenario(
        "polish_plate", [f"duration_s={duration}", f"task.path_uv={path}", "task.leave_s=0.6"]
    )


def soak(duration: float, window: float, memory_at: tuple[float, float] | None = None) -> dict:
    """Runs the soak for ``duration`` s; returns its figures (first and last ``window`` s of
    the slide; resident memory at the two instants ``memory_at``, s)."""
    scenario = soak_scenario(duration)
    robot = build_diagram(scenario)
    simulator = Simulator(robot.diagram)
    context = simulator.get_mutable_context()
    robot.initialize(context)
    simulator.Initialize()
    handles = robot.station.robot
    nq = handles.plant.num_positions()
    samples = int(round(duration / LOG_PERIOD)) + 2
    # Allocated and touched up front, so that filling them adds no resident memory.
    t_all = np.full(samples, np.nan)
    normal = np.full(samples, np.nan)
    desired = np.full(samples, np.nan)
    theta = np.full((samples, 3), np.nan)
    phase = np.full(samples, np.nan)
    filled = 0
    memory = {}
    log = robot.logger.FindMutableLog(context)
    layout = robot.log_layout
    chunks = int(np.ceil(duration / CHUNK_S))
    for k in range(1, chunks + 1):
        simulator.AdvanceTo(min(k * CHUNK_S, duration))
        rows = log.data()
        n = rows.shape[1]
        force = rows[layout.slice("contact_force_W")].T
        axis = rows[layout.slice("o_d")].T
        state = rows[layout.slice("state")].T
        t_all[filled : filled + n] = log.sample_times()
        normal[filled : filled + n] = -np.einsum("ij,ij->i", force, axis)
        desired[filled : filled + n] = -np.einsum(
            "ij,ij->i", rows[layout.slice("desired_force_W")].T, axis
        )
        theta[filled : filled + n] = state[:, :nq][:, handles.theta_q]
        phase[filled : filled + n] = rows[layout.slice("phase")][0]
        filled += n
        log.Clear()
        if memory_at is not None:
            for at in memory_at:
                if at not in memory and context.get_time() >= at - 1e-9:
                    memory[at] = resident_bytes()
    t_all, normal, desired = t_all[:filled], normal[:filled], desired[:filled]
    theta, phase = theta[:filled], phase[:filled]
    sliding = np.flatnonzero(phase == SLIDE)
    start, end = t_all[sliding[0]] + 0.2, t_all[sliding[-1]]
    first = (phase == SLIDE) & (t_all >= start) & (t_all < start + window)
    last = (phase == SLIDE) & (t_all > end - window) & (t_all <= end)
    error = normal - desired
    centre = theta[0]
    return dict(
        slide_s=(float(start), float(end)),
        force_rms_first_N=float(np.sqrt(np.mean(normal[first] ** 2))),
        force_rms_last_N=float(np.sqrt(np.mean(normal[last] ** 2))),
        error_rms_first_N=float(np.sqrt(np.mean(error[first] ** 2))),
        error_rms_last_N=float(np.sqrt(np.mean(error[last] ** 2))),
        theta_deviation_rad=float(np.abs(theta[phase == SLIDE] - centre).max()),
        memory_bytes=memory,
        finite=bool(np.all(np.isfinite(normal)) and np.all(np.isfinite(theta))),
    )


def check(figures: dict) -> None:
    first, last = figures["force_rms_first_N"], figures["force_rms_last_N"]
    assert figures["finite"]
    assert abs(last - first) <= FORCE_RMS_TOLERANCE * first, figures
    error_first, error_last = figures["error_rms_first_N"], figures["error_rms_last_N"]
    assert error_last <= (1.0 + FORCE_RMS_TOLERANCE) * error_first + ERROR_RMS_FLOOR_N, figures
    assert figures["theta_deviation_rad"] <= THETA_BAND_RAD, figures


@pytest.mark.slow
def test_soak_polishing_600_s():
    figures = soak(600.0, window=60.0, memory_at=(120.0, 600.0))
    print(figures)
    check(figures)
    memory = figures["memory_bytes"]
    assert memory[600.0] - memory[120.0] <= MEMORY_MARGIN_BYTES, figures
