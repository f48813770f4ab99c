"""Sweeps: many closed-loop runs, each in its own folder, on local processes or on Ray.

The engine is ``run_cases(cases, run_one, *, out_dir, ...)``: every ``Case`` (a folder name,
the values that set it apart, and any plain data ``run_one`` needs) is run as
``run_one(case, folder)``, which writes what it likes into ``folder`` and returns a mapping of
figures (plain JSON data). The engine keeps, in ``out_dir``:

    sweep.json     what the sweep is (the caller's ``spec``: for mm-drake sweep the grid or
                   cases and the base scenario), the commands run on the folder, and its
                   cases with their values
    results.csv    one row per case: ``case``, the values, ``status`` (``ok``, or the kind of
                   error: ``ValueError``, ``crash`` for a worker that died), ``error`` (its
                   message), ``wall_s``, then the result's scalar entries (nested mappings
                   flattened as ``key.sub``; lists only in results.json)
    results.json   the same records in full (the whole result, the files written per case)
    cases/NAME/    the folder of each case

A failing case is recorded and the others go on; a worker that dies (a crash in compiled
code, a kill) is recorded as ``crash`` and replaced. results.json and then results.csv are
rewritten after every finished case (each atomically, a Ctrl-C or SIGTERM held until both are
written, so the two always list the same cases after a stop by signal), so stopping a sweep
(Ctrl-C, SIGTERM, a lost machine) loses only the cases that were running; with
``resume=True`` a case whose record is ``ok`` and whose folder still holds every file it wrote
is not run again. A folder made for another ``spec``, or whose cases of the same name have
other values, is refused.

Backends:

* ``local``: ``workers`` processes forked from the caller (so ``run_one`` and the cases need
  not be importable by name); each takes one case at a time; a worker that dies is replaced.
* ``ray``: one Ray task per case (``num_cpus=1``, no retries) on a Ray started here with
  ``workers`` CPUs, or on the existing cluster at ``address`` (``ray.init(address=...)``,
  e.g. ``auto`` or ``HOST:6379``; every node needs mm_drake installed). The task runs
  ``run_one`` into a temporary folder on its node and sends the folder back, so no shared file
  system is needed. The figures are those of the local backend (same code, same inputs).

``mm-drake sweep SCENARIO --grid KEY=VALUES ... --out DIR`` (``sweep_command``) runs a
scenario over a product grid of ``--set`` overrides (or an explicit list, ``--cases``) with
``run_scenario_case``, which writes each case's folder as ``mm-drake run --no-html`` does.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import functools
import io
import itertools
import json
import logging
import math
import multiprocessing
import multiprocessing.connection
import os
import re
import shlex
import shutil
import signal
import sys
import tarfile
import tempfile
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml
from tqdm import tqdm

logger = logging.getLogger("mm_drake.sweep")

BACKENDS = ("local", "ray")
SWEEP_FILE = "sweep.json"
RESULTS_CSV = "results.csv"
RESULTS_JSON = "results.json"
CASES_DIR = "cases"
CRASH = "crash"
"""The status of a case whose worker died (signal, os._exit, a crash in compiled code)."""
FIXED_COLUMNS = ("case", "status", "error", "wall_s")
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+=-]*")


@dataclasses.dataclass(frozen=True)
class Case:
    """One run of a sweep.

    Attributes:
      name: its folder's name under ``out_dir/cases/`` and its ``case`` column (letters,
        digits and ``._+=-``, unique in the sweep).
      params: the values that set this case apart (plain JSON data): the columns of
        results.csv after ``case``, and what ``resume`` compares.
      data: anything else ``run_one`` needs for this case (picklable; not recorded).
    """

    name: str
    params: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    data: Any = None


@dataclasses.dataclass
class CaseResult:
    """The record of one finished case.

    Attributes:
      name: the case's name.
      params: its values (as recorded in sweep.json).
      status: ``ok``, the error's kind (its exception class name) or ``crash``.
      error: the error's message (None when ok).
      result: what ``run_one`` returned (None unless ok).
      wall_s: wall time of the case, s.
      files: every file of the case's folder and its size in bytes (None unless ok).
    """

    name: str
    params: dict
    status: str
    error: str | None = None
    result: dict | None = None
    wall_s: float | None = None
    files: dict[str, int] | None = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"


RunOne = Callable[[Case, Path], Mapping[str, Any]]


def _plain(value):
    """``value`` as JSON data (tuples become lists), the form it is compared in on resume."""
    return json.loads(json.dumps(value))


def _write_atomic(path: Path, text: str) -> None:
    temporary = path.with_name(f".{path.name}.partial")
    try:
        temporary.write_text(text)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def _folder_files(folder: Path) -> dict[str, int]:
    if not folder.is_dir():
        return {}
    return {
        path.relative_to(folder).as_posix(): path.stat().st_size
        for path in sorted(folder.rglob("*"))
        if path.is_file()
    }


def _complete(out_dir: Path, record: CaseResult) -> bool:
    """Whether ``record`` is ok and its folder still holds every file it wrote."""
    if not record.ok or record.files is None:
        return False
    return _folder_files(out_dir / CASES_DIR / record.name) == record.files


def _run_guarded(run_one: RunOne, case: Case, folder: Path) -> tuple:
    """Runs one case; ("ok", result, None, wall) or (kind, None, message, wall)."""
    start = time.perf_counter()
    try:
        result = run_one(case, folder)
        result = _plain(dict(result))
    except (Exception, SystemExit) as error:
        logger.debug("case %s failed:\n%s", case.name, traceback.format_exc())
        message = " ".join(str(error).split()) or type(error).__name__
        return type(error).__name__, None, message, time.perf_counter() - start
    return "ok", result, None, time.perf_counter() - start


# --- the records on disk ---------------------------------------------------------------------


def _scalar(value) -> bool:
    return value is None or isinstance(value, bool | int | float | str)


def _flatten(result: Mapping | None, prefix: str = "") -> dict:
    """The scalar entries of ``result``, nested mappings as ``key.sub``."""
    out = {}
    for key, value in (result or {}).items():
        if isinstance(value, Mapping):
            out.update(_flatten(value, f"{prefix}{key}."))
        elif _scalar(value):
            out[f"{prefix}{key}"] = value
    return out


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if _scalar(value):
        return str(value)
    return json.dumps(value)


def results_table(records: Sequence[CaseResult]) -> tuple[list[str], list[list[str]]]:
    """The header and rows of results.csv for ``records``."""
    params, figures = {}, {}
    for record in records:
        params.update(dict.fromkeys(record.params))
        figures.update(dict.fromkeys(_flatten(record.result)))
    params = [key for key in params if key not in FIXED_COLUMNS]
    figures = [key for key in figures if key not in FIXED_COLUMNS and key not in params]
    header = ["case", *params, "status", "error", "wall_s", *figures]
    rows = []
    for record in records:
        flat = _flatten(record.result)
        row = [record.name, *(_cell(record.params.get(k)) for k in params)]
        row += [record.status, _cell(record.error), _cell(record.wall_s)]
        rows.append(row + [_cell(flat.get(k)) for k in figures])
    return header, rows


def _save(out_dir: Path, records: Sequence[CaseResult]) -> None:
    """Rewrites results.json (the records ``resume`` reads) and then results.csv, each
    atomically. A Ctrl-C or SIGTERM arriving meanwhile is held until both are written
    (``_INTERRUPTS``), so a sweep stopped by a signal leaves the two files listing the same
    cases; after a hard kill between the two, results.csv lags by the last case until the
    resume's first write."""
    header, rows = results_table(records)
    stream = io.StringIO()
    writer = csv.writer(stream, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    data = [dataclasses.asdict(record) for record in records]
    with _INTERRUPTS.held():
        _write_atomic(out_dir / RESULTS_JSON, json.dumps(data, indent=1) + "\n")
        _write_atomic(out_dir / RESULTS_CSV, stream.getvalue())


def load_results(out_dir: Path) -> list[CaseResult]:
    """The case records of a sweep folder (empty if it has none yet)."""
    path = Path(out_dir) / RESULTS_JSON
    if not path.is_file():
        return []
    return [CaseResult(**entry) for entry in json.loads(path.read_text())]


def _prepare(
    out_dir: Path, spec: dict, cases: Sequence[Case], resume: bool
) -> tuple[dict[str, CaseResult], list[str]]:
    """Checks ``out_dir`` against ``spec`` and ``cases``; returns the stored records by name
    to keep and the commands run on the folder (none unless ``resume``), after clearing an
    earlier sweep's files otherwise.

    Raises:
      ValueError: for a folder of another sweep (with ``resume``), or holding case folders
        but no sweep.json.
    """
    sweep_file = out_dir / SWEEP_FILE
    if not sweep_file.is_file():
        if (out_dir / CASES_DIR).exists():
            raise ValueError(
                f"out = {out_dir}: holds {CASES_DIR}/ but no {SWEEP_FILE}; choose a new folder"
            )
        return {}, []
    stored = json.loads(sweep_file.read_text())
    if not resume:
        logger.info("replacing the earlier sweep in %s", out_dir)
        shutil.rmtree(out_dir / CASES_DIR, ignore_errors=True)
        for name in (SWEEP_FILE, RESULTS_CSV, RESULTS_JSON):
            (out_dir / name).unlink(missing_ok=True)
        return {}, []
    old_spec = stored.get("spec", {})
    if old_spec != spec:
        keys = sorted(k for k in set(old_spec) | set(spec) if old_spec.get(k) != spec.get(k))
        raise ValueError(
            f"out = {out_dir}: --resume: this folder holds a different sweep "
            f"({', '.join(keys)} differ); choose a new --out or drop --resume"
        )
    old_params = {entry["name"]: entry["params"] for entry in stored.get("cases", [])}
    for case in cases:
        if case.name in old_params and old_params[case.name] != _plain(case.params):
            raise ValueError(
                f"out = {out_dir}: --resume: case {case.name} has other values there "
                f"({old_params[case.name]} against {_plain(case.params)}); choose a new --out"
            )
    kept = {record.name: record for record in load_results(out_dir)}
    return kept, list(stored.get("commands", []))


def _write_sweep_file(
    out_dir: Path, spec: dict, names: list[str], params: dict, commands: list[str]
) -> None:
    cases = [dict(name=n, params=params[n]) for n in names]
    data = dict(spec=spec, commands=commands, cases=cases)
    _write_atomic(out_dir / SWEEP_FILE, json.dumps(data, indent=1) + "\n")


# --- the local backend: a pool of forked workers that survives a dead one ---------------------


def _die_with_parent() -> None:
    """Asks Linux to SIGTERM this worker when the sweep's process dies (prctl PDEATHSIG)."""
    with contextlib.suppress(OSError, AttributeError):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)


def _worker_main(connection, run_one: RunOne) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent()
    while True:
        try:
            job = connection.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        case, folder = job
        connection.send(_run_guarded(run_one, case, folder))


class _Worker:
    def __init__(self, context, run_one: RunOne):
        self.connection, child = context.Pipe()
        self.process = context.Process(
            target=_worker_main, args=(child, run_one), daemon=True, name="mm_drake-sweep"
        )
        self.process.start()
        child.close()
        self.case: Case | None = None
        self.started = 0.0

    def stop(self) -> None:
        with contextlib.suppress(OSError):
            self.connection.close()
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(5.0)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()


def _run_local(todo, run_one, out_dir, workers, finish) -> None:
    context = multiprocessing.get_context("fork")
    queue = list(todo)
    pool = [_Worker(context, run_one) for _ in range(min(workers, len(queue)))]
    try:
        while queue or any(w.case is not None for w in pool):
            for worker in pool:
                if worker.case is None and queue:
                    worker.case = queue.pop(0)
                    worker.started = time.perf_counter()
                    worker.connection.send((worker.case, out_dir / CASES_DIR / worker.case.name))
            busy = [w for w in pool if w.case is not None]
            waitables = [w.connection for w in busy] + [w.process.sentinel for w in busy]
            ready = set(multiprocessing.connection.wait(waitables))
            for k, worker in enumerate(pool):
                if worker.case is None:
                    continue
                if worker.connection in ready or worker.connection.poll():
                    message = _receive(worker.connection)
                    if message is not None:
                        case, worker.case = worker.case, None
                        finish(case, *message, None)
                        continue
                if worker.process.sentinel in ready or not worker.process.is_alive():
                    worker.process.join()
                    case, code = worker.case, worker.process.exitcode
                    wall = time.perf_counter() - worker.started
                    worker.stop()
                    finish(case, CRASH, None, _death(code), wall, None)
                    pool[k] = _Worker(context, run_one)
    finally:
        for worker in pool:
            if worker.case is None:
                with contextlib.suppress(OSError):
                    worker.connection.send(None)
        for worker in pool:
            if worker.case is None:
                worker.process.join(5.0)
            worker.stop()


def _receive(connection):
    """A worker's (status, result, error, wall) message, or None when its pipe broke (the
    worker died; its sentinel says how)."""
    try:
        return connection.recv()
    except (EOFError, OSError):
        return None


def _death(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        with contextlib.suppress(ValueError):
            return f"the worker died of {signal.Signals(-exitcode).name}"
    return f"the worker died (exit code {exitcode})"


# --- the Ray backend --------------------------------------------------------------------------


def _pack(folder: Path) -> bytes:
    stream = io.BytesIO()
    with tarfile.open(fileobj=stream, mode="w") as archive:
        if folder.is_dir():
            for path in sorted(folder.rglob("*")):
                archive.add(path, arcname=path.relative_to(folder).as_posix(), recursive=False)
    return stream.getvalue()


def _unpack(data: bytes, folder: Path) -> None:
    """Writes a packed case folder to ``folder``, replacing it as a whole."""
    staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    umask = os.umask(0)
    os.umask(umask)
    staging.chmod(0o777 & ~umask)
    try:
        with tarfile.open(fileobj=io.BytesIO(data), mode="r") as archive:
            archive.extractall(staging, filter="data")
        shutil.rmtree(folder, ignore_errors=True)
        os.replace(staging, folder)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _ray_task(run_one: RunOne, case: Case) -> tuple:
    """A case on a Ray worker: run into a temporary folder there, send the folder back."""
    with tempfile.TemporaryDirectory(prefix="mm_drake-sweep-") as scratch:
        folder = Path(scratch) / case.name
        status, result, error, wall = _run_guarded(run_one, case, folder)
        packed = _pack(folder) if status == "ok" else None
    return status, result, error, wall, packed


def _run_ray(todo, run_one, out_dir, workers, address, finish) -> None:
    try:
        import ray
        import ray.exceptions
    except ImportError as error:
        raise ValueError(
            "backend = ray: Ray is not installed (pip install 'mm_drake[ray]')"
        ) from error
    started = not ray.is_initialized()
    if started:
        options = dict(address=address, logging_level=logging.WARNING)
        if address is None:
            options.update(num_cpus=workers, include_dashboard=False)
        try:
            ray.init(**options)
        except ConnectionError as error:
            message = " ".join(str(error).split())
            raise ValueError(f"address = {address!r}: no Ray cluster reached ({message})") from None
    try:
        cpus = int(ray.cluster_resources().get("CPU", 0))
        logger.info("Ray: %d CPUs in the cluster", cpus)
        task = ray.remote(num_cpus=1, max_retries=0)(_ray_task)
        limit = workers or len(todo)
        queue, running = list(todo), {}
        while queue or running:
            while queue and len(running) < limit:
                case = queue.pop(0)
                running[task.remote(run_one, case)] = (case, time.perf_counter())
            (ref,), _ = ray.wait(list(running), num_returns=1)
            case, start = running.pop(ref)
            try:
                status, result, error, wall, packed = ray.get(ref)
            except ray.exceptions.RayError as failure:
                crashed = isinstance(failure, ray.exceptions.WorkerCrashedError)
                kind = CRASH if crashed else type(failure).__name__
                message = " ".join(str(failure).split())
                finish(case, kind, None, message, time.perf_counter() - start, None)
                continue
            finish(case, status, result, error, wall, packed)
    finally:
        if started:
            ray.shutdown()


# --- the engine -------------------------------------------------------------------------------


def _check(cases: Sequence[Case], workers, backend: str) -> None:
    if backend not in BACKENDS:
        raise ValueError(f"backend = {backend!r}: must be one of {BACKENDS}")
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise ValueError(f"workers = {workers!r}: must be an integer >= 1")
    seen = set()
    for case in cases:
        if not isinstance(case.name, str) or not _NAME.fullmatch(case.name):
            raise ValueError(
                f"case name {case.name!r}: letters, digits and ._+=- only (a folder name)"
            )
        if case.name in seen:
            raise ValueError(f"case name {case.name!r}: given twice")
        seen.add(case.name)


class _Interrupts:
    """Ctrl-C and SIGTERM as KeyboardInterrupt in the sweep's process, held back while
    ``held`` (the results files being written) and raised when it ends."""

    def __init__(self) -> None:
        self._holding = 0
        self._pending: int | None = None

    def handler(self, signum, frame) -> None:
        """The signal handler: raises KeyboardInterrupt, or notes the signal while held."""
        if self._holding:
            self._pending = signum
            return
        raise self._interrupt(signum)

    @staticmethod
    def _interrupt(signum: int) -> KeyboardInterrupt:
        return KeyboardInterrupt(f"signal {signal.Signals(signum).name}")

    @contextlib.contextmanager
    def held(self):
        """No KeyboardInterrupt from ``handler`` inside; one noted meanwhile is raised after."""
        self._holding += 1
        try:
            yield
        finally:
            self._holding -= 1
            if not self._holding and self._pending is not None:
                signum, self._pending = self._pending, None
                raise self._interrupt(signum)

    @contextlib.contextmanager
    def installed(self):
        """``handler`` on SIGINT and SIGTERM inside, when called from the main thread (where
        Python runs signal handlers); the previous handlers after."""
        import threading

        if threading.current_thread() is not threading.main_thread():
            yield
            return
        previous = {number: signal.signal(number, self.handler) for number in _STOP_SIGNALS}
        try:
            yield
        finally:
            for number, handler in previous.items():
                signal.signal(number, handler)


_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_INTERRUPTS = _Interrupts()


def run_cases(
    cases: Sequence[Case],
    run_one: RunOne,
    *,
    out_dir: Path,
    workers: int | None = None,
    backend: str = "local",
    address: str | None = None,
    resume: bool = False,
    progress: bool = True,
    spec: Mapping[str, Any] | None = None,
    command: str | None = None,
) -> list[CaseResult]:
    """Runs ``run_one(case, out_dir/cases/<case.name>)`` for every case and records the results
    in ``out_dir`` (module docstring); returns the records in the order of ``cases``.

    Args:
      cases: the cases (unique names).
      run_one: writes the case's outputs into the folder it is given (which does not exist
        yet) and returns its figures, a mapping of plain JSON data. A module-level function
        (or a functools.partial of one) for the Ray backend; any callable for ``local``.
        An exception it raises is the case's status (its class name), and the others go on.
      out_dir: the sweep folder.
      workers: cases at once (default: every core, ``os.cpu_count()``); with the Ray backend
        the CPUs of the Ray it starts, or, with ``address``, a cap on the tasks in flight
        (default: as many as the cluster takes).
      backend: ``local`` or ``ray``.
      address: an existing Ray cluster (``ray.init(address=...)``); Ray backend only.
      resume: keep the cases already finished in ``out_dir`` (status ok, every file still
        there) and run the rest; without it an earlier sweep in ``out_dir`` is replaced.
      progress: a progress bar on stderr counting the cases.
      spec: what the sweep is (plain JSON data, written to sweep.json); ``resume`` refuses a
        folder made with another spec.
      command: the command line to record in sweep.json's ``commands`` (one entry per run
        on the folder; default: this process's ``sys.argv``).

    Raises:
      ValueError: bad arguments, a folder of another sweep with ``resume``, Ray missing.
      KeyboardInterrupt: on Ctrl-C or SIGTERM, after stopping the workers (the finished
        cases are recorded).
    """
    cases = list(cases)
    _check(cases, workers, backend)
    if address is not None and backend != "ray":
        raise ValueError(f"address = {address!r}: only with backend = 'ray'")
    out_dir = Path(out_dir)
    spec = _plain(dict(spec or {}))
    kept, commands = _prepare(out_dir, spec, cases, resume)
    commands.append(shlex.join(sys.argv) if command is None else command)
    (out_dir / CASES_DIR).mkdir(parents=True, exist_ok=True)
    records = dict(kept)
    params = {name: record.params for name, record in kept.items()}
    names = list(kept)
    for case in cases:
        params[case.name] = _plain(dict(case.params))
        if case.name not in records:
            names.append(case.name)
    _write_sweep_file(out_dir, spec, names, params, commands)
    todo = [
        case for case in cases if not (case.name in kept and _complete(out_dir, kept[case.name]))
    ]
    for case in todo:
        records.pop(case.name, None)
        shutil.rmtree(out_dir / CASES_DIR / case.name, ignore_errors=True)
    _save(out_dir, [records[n] for n in names if n in records])
    cores = os.cpu_count() or 1
    if workers is None and not (backend == "ray" and address is not None):
        workers = cores
    done = len(cases) - len(todo)
    if backend == "local":
        where = f"{min(workers, len(todo))} local worker processes"
        if workers > len(todo):
            where += f" (workers = {workers}, but only {len(todo)} cases to run)"
    elif address is None:
        where = f"a local Ray of {workers} CPUs"
    else:
        where = f"the Ray cluster at {address}" + (f", {workers} tasks at once" if workers else "")
    logger.info(
        "sweep %s: %d cases, %d finished before, %d to run on %s (%d cores here)",
        out_dir,
        len(cases),
        done,
        len(todo),
        where,
        cores,
    )
    bar = tqdm(
        total=len(cases),
        initial=done,
        disable=not progress,
        desc="sweep",
        unit="case",
        file=sys.stderr,
    )

    def finish(case: Case, status, result, error, wall, packed) -> None:
        folder = out_dir / CASES_DIR / case.name
        if packed is not None:
            _unpack(packed, folder)
        files = _folder_files(folder) if status == "ok" else None
        records[case.name] = CaseResult(
            case.name, params[case.name], status, error, result, wall, files
        )
        _save(out_dir, [records[n] for n in names if n in records])
        if status != "ok":
            logger.warning("case %s: %s: %s", case.name, status, error)
        bar.update()
        bar.set_postfix_str(f"{case.name} {status}", refresh=True)

    try:
        with _INTERRUPTS.installed():
            if todo and backend == "local":
                _run_local(todo, run_one, out_dir, workers, finish)
            elif todo:
                _run_ray(todo, run_one, out_dir, workers, address, finish)
    finally:
        bar.close()
    return [records[case.name] for case in cases]


# --- mm-drake sweep ---------------------------------------------------------------------------


def parse_grid(texts: Sequence[str]) -> dict[str, list]:
    """The grid of ``--grid KEY=VALUES`` flags: each VALUES a non-empty YAML list.

    Raises:
      ValueError: naming the flag, for a missing ``=``, an empty key, a value that is not a
        non-empty YAML list, or a key given twice.
    """
    grid = {}
    for text in texts:
        key, sep, values = text.partition("=")
        key = key.strip()
        usage = "expected KEY.PATH=[v1, v2, ...] (VALUES a YAML list)"
        if not sep or not key or not all(key.split(".")):
            raise ValueError(f"--grid {text!r}: {usage}")
        try:
            parsed = yaml.safe_load(values)
        except yaml.YAMLError as error:
            problem = getattr(error, "problem", None) or "not YAML"
            raise ValueError(f"--grid {text!r}: {usage}; {problem}") from None
        if not isinstance(parsed, list) or not parsed:
            raise ValueError(f"--grid {text!r}: {usage}")
        if key in grid:
            raise ValueError(f"--grid {key}: given twice")
        grid[key] = parsed
    return grid


def grid_cases(grid: Mapping[str, Sequence]) -> list[dict]:
    """The product of the grid, the last key varying fastest: one override dict per case."""
    keys = list(grid)
    return [dict(zip(keys, values, strict=True)) for values in itertools.product(*grid.values())]


def load_cases_file(path: Path) -> list[dict]:
    """The cases of a ``--cases`` file: a YAML list of mappings of dotted keys to values.

    Raises:
      ValueError: naming the file, for a missing file or anything else.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"--cases {path}: no such file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise ValueError(f"--cases {path}: not YAML ({error.__class__.__name__})") from None
    if not isinstance(data, list) or not data:
        raise ValueError(f"--cases {path}: must be a non-empty YAML list of mappings")
    for k, entry in enumerate(data):
        if not isinstance(entry, dict) or not entry:
            raise ValueError(f"--cases {path}: entry {k} must be a non-empty mapping KEY: VALUE")
        for key in entry:
            if not isinstance(key, str) or not key or not all(key.split(".")):
                raise ValueError(f"--cases {path}: entry {k}: key {key!r} is not a dotted path")
    return data


def override(key: str, value) -> str:
    """The ``--set`` text setting ``key`` to ``value`` (JSON, which YAML reads back as is)."""
    return f"{key}={json.dumps(value)}"


def case_names(count: int) -> list[str]:
    """``case000``, ``case001``, ... (at least three digits)."""
    width = max(3, len(str(count - 1)))
    return [f"case{k:0{width}d}" for k in range(count)]


def run_scenario_case(
    case: Case,
    folder: Path,
    *,
    scenario: str,
    overrides: Sequence[str] = (),
    html: bool = False,
    scenario_yaml: str | None = None,
) -> dict:
    """``run_one`` of ``mm-drake sweep``: runs ``scenario`` (a bundled name, or the name of the
    scenario file whose text is ``scenario_yaml``, so that a Ray node needs no copy of it) with
    ``overrides`` then the case's values (``case.params``, dotted keys), and writes ``folder``
    as ``mm-drake run --no-html`` does (``run_scenario``); returns summary.json's figures."""
    from mm_drake.run import run_scenario
    from mm_drake.scenario import load_scenario

    sets = list(overrides) + [override(key, value) for key, value in case.params.items()]
    with tempfile.TemporaryDirectory(prefix="mm_drake-scenario-") as scratch:
        source = scenario
        if scenario_yaml is not None:
            source = str(Path(scratch) / Path(scenario).name)
            Path(source).write_text(scenario_yaml)
        resolved = load_scenario(source, sets)
    summary = run_scenario(resolved, Path(folder), html=html, progress=False)
    return summary["figures"]


def sweep_command(args) -> int:
    """``mm-drake sweep``: returns 0 when every case ran, 1 when some failed (the table says
    which), 130 when interrupted."""
    from mm_drake.run import scenario_dict
    from mm_drake.scenario import load_scenario

    if bool(args.grid) == bool(args.cases):
        raise ValueError("--grid or --cases: give one of them (--grid may be repeated)")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers {args.workers}: must be >= 1")
    if args.address is not None and args.backend != "ray":
        raise ValueError("--address: only with --backend ray")
    if args.grid:
        grid = parse_grid(args.grid)
        values = grid_cases(grid)
    else:
        grid = None
        values = load_cases_file(Path(args.cases))
    overrides = list(args.set)
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise ValueError(f"--duration {args.duration}: must be a finite number > 0 s")
        overrides.append(f"duration_s={args.duration!r}")
    base = load_scenario(args.scenario, overrides)
    out = Path(args.out or f"out/sweep_{base.name}")
    if out.exists() and (
        not out.is_dir() or (any(out.iterdir()) and not (out / SWEEP_FILE).is_file())
    ):
        raise ValueError(
            f"--out {out}: exists and is not a sweep folder (no {SWEEP_FILE}); "
            "choose a new or empty folder"
        )
    spec = dict(
        scenario=args.scenario,
        overrides=overrides,
        html=args.html,
        grid=grid,
        cases=values,
        base_scenario=scenario_dict(base),
    )
    cases = [
        Case(name, params) for name, params in zip(case_names(len(values)), values, strict=True)
    ]
    path = Path(args.scenario)
    run_one = functools.partial(
        run_scenario_case,
        scenario=args.scenario,
        overrides=tuple(overrides),
        html=args.html,
        scenario_yaml=path.read_text() if path.suffix in (".yaml", ".yml") else None,
    )
    command = getattr(args, "command_line", None)
    try:
        records = run_cases(
            cases,
            run_one,
            out_dir=out,
            workers=args.workers,
            backend=args.backend,
            address=args.address,
            resume=args.resume,
            progress=args.verbosity >= 0,
            spec=spec,
            command=command,
        )
    except KeyboardInterrupt:
        finished = sum(r.ok for r in load_results(out))
        logger.error(
            "interrupted: %d of %d cases finished in %s; rerun with --resume to finish",
            finished,
            len(cases),
            out,
        )
        return 130
    failed = [r for r in records if not r.ok]
    for record in records:
        figure = (record.result or {}).get("normal_force_rms_error_N")
        shown = "" if figure is None else f"  normal_force_rms_error_N {figure:.4g}"
        values_text = " ".join(f"{k}={json.dumps(v)}" for k, v in record.params.items())
        status = record.status if record.ok else f"{record.status}: {record.error}"
        print(f"{record.name}  {values_text}  {status}{shown}")
    print(f"wrote {out}/{RESULTS_CSV}, {SWEEP_FILE}, {CASES_DIR}/ ({len(records)} cases)")
    if failed:
        print(
            f"mm-drake: {len(failed)} of {len(records)} cases failed: "
            + ", ".join(r.name for r in failed),
            file=sys.stderr,
        )
        return 1
    return 0
