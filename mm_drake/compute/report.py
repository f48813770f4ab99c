"""The partition report: a text table, a JSON summary and the timeline of one major cycle."""

import math
from pathlib import Path

from mm_drake.compute.apply import WireDelay, wire_delays
from mm_drake.compute.balance import Balance
from mm_drake.compute.partition import PartitionReport, hyperperiod, simulate_schedule
from mm_drake.params.compute import ComputeConfig


def _us(seconds: float) -> str:
    return f"{seconds * 1e6:9.1f}" if math.isfinite(seconds) else "      inf"


def _hold(delay: WireDelay | None) -> str:
    if delay is None:
        return "-"
    if not math.isfinite(delay.latency):
        return "?"
    return "built" if delay.observable else f"elided (L < gcd {delay.grid * 1e6:g} us)"


def _hold_latency(delay: WireDelay | None) -> float | None:
    if delay is None or not math.isfinite(delay.latency) or not delay.observable:
        return None
    return delay.hold_latency


def table(report: PartitionReport, config: ComputeConfig) -> str:
    """Units x tasks (period, flops, C, R), load and slack per unit, latency per connection."""
    w = config.flop_weights
    lines = [f"{'unit':6} {'task':34} {'period us':>9} {'flop-eq':>9} {'C us':>9} {'R us':>9}"]
    by_name = {t.name: t for t in report.tasks}
    for unit in report.units:
        for job in unit.jobs:
            task = by_name.get(job.name)
            flops = (
                f"{task.cost.ops.weighted(w.divide, w.sqrt, w.trig, w.compare):9.0f}"
                if task
                else f"{'-':>9}"
            )
            lines.append(
                f"{unit.name:6} {job.name:34} {_us(job.period)} {flops} "
                f"{_us(job.execution)} {_us(job.response)}"
            )
        lines.append(
            f"{unit.name:6} load {100 * unit.utilisation:6.1f} %   slack {100 * unit.slack:6.1f} %"
        )
        lines.append("")
    lines.append(
        f"{'connection':40} {'port':15} {'words':>5} {'units':>12} {'latency us':>10} "
        f"{'age us':>9}  hold"
    )
    holds = wire_delays(report)
    for c in report.connections:
        units = f"{c.sender_unit}>{c.receiver_unit}" if c.crosses_units else c.sender_unit
        lines.append(
            f"{c.sender + ' -> ' + c.receiver:40} {c.port:15} {c.words:5d} {units:>12} "
            f"{_us(c.latency):>10} {_us(c.age)}  {_hold(holds.get((c.sender, c.receiver)))}"
        )
    lines.append("")
    lines.append("feasible" if report.feasible else "INFEASIBLE: " + "; ".join(report.violations))
    return "\n".join(lines)


def summary(report: PartitionReport, config: ComputeConfig, balance: Balance | None = None) -> dict:
    """JSON-ready summary: ``units`` [{name, utilisation (0..1, capped), demand (uncapped),
    slack, tasks}], ``tasks`` [{name, unit, period_s, ops, flop_equivalents, execution_s,
    response_s, method}], ``connections`` [{sender, receiver, port, words, latency_s, age_s,
    hold: "built", "elided" or "-" (same unit), hold_latency_s: where the built hold samples
    (``compute.apply.WireDelay.hold_latency``) or None}],
    ``feasible``, ``violations`` and, when given, the balancer's result."""
    w = config.flop_weights
    responses = {j.name: j.response for u in report.units for j in u.jobs}
    holds = wire_delays(report)

    def finite(x: float):
        return x if math.isfinite(x) else None

    out = dict(
        feasible=report.feasible,
        violations=list(report.violations),
        max_utilisation_allowed=config.max_utilisation,
        units=[
            dict(
                name=u.name,
                utilisation=min(1.0, u.utilisation),
                demand=u.utilisation,
                slack=max(0.0, u.slack),
                tasks=[j.name for j in u.jobs if not j.is_interrupt],
            )
            for u in report.units
        ],
        tasks=[
            dict(
                name=t.name,
                unit=report.assignment[t.name],
                period_s=t.period,
                ops=t.cost.ops.as_dict(),
                flop_equivalents=t.cost.ops.weighted(w.divide, w.sqrt, w.trig, w.compare),
                io_s=t.cost.io_time,
                sample_age_s=t.sample_age,
                execution_s=report.execution[t.name],
                response_s=finite(responses[t.name]),
                method=t.cost.method,
            )
            for t in report.tasks
        ],
        connections=[
            dict(
                sender=c.sender,
                receiver=c.receiver,
                port=c.port,
                words=c.words,
                sender_unit=c.sender_unit,
                receiver_unit=c.receiver_unit,
                latency_s=finite(c.latency),
                age_s=finite(c.age),
                hold=_hold(holds.get((c.sender, c.receiver))).split(" ")[0],
                hold_latency_s=_hold_latency(holds.get((c.sender, c.receiver))),
            )
            for c in report.connections
        ],
    )
    if balance is not None:
        out["balanced"] = dict(
            max_utilisation=balance.max_utilisation,
            words_crossing=balance.words_crossing,
            assignment={a.task: a.unit for a in balance.assignment},
        )
    return out


def plot_timeline(report: PartitionReport, path: Path) -> Path:
    """One major cycle (the hyperperiod of all jobs) per unit, preemptive fixed priority, all
    jobs released at 0; an overloaded unit is drawn as far as its jobs run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cycle = hyperperiod([j.period for u in report.units for j in u.jobs])
    names = sorted({j.name for u in report.units for j in u.jobs if not j.is_interrupt})
    colours = {n: plt.get_cmap("tab20")(k % 20) for k, n in enumerate(names)}
    fig, ax = plt.subplots(figsize=(12, 1.0 + 0.8 * len(report.units)))
    for row, unit in enumerate(report.units):
        for name, start, end in simulate_schedule(list(unit.jobs), cycle):
            colour = "black" if name.endswith("(isr)") else colours[name]
            ax.broken_barh([(start * 1e3, (end - start) * 1e3)], (row - 0.4, 0.8), color=colour)
    ax.set_yticks(range(len(report.units)), [u.name for u in report.units])
    ax.set_xlabel("time in the major cycle, ms")
    ax.set_xlim(0.0, cycle * 1e3)
    handles = [plt.Rectangle((0, 0), 1, 1, color=colours[n]) for n in names]
    handles.append(plt.Rectangle((0, 0), 1, 1, color="black"))
    ax.legend(
        handles, names + ["mailbox reads"], loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=7
    )
    ax.set_title("Compute partition: one major cycle (rate-monotonic, preemptive)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
