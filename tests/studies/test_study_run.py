"""A short run of the partition study writes its JSON and PNG, with the figures of each case."""

import dataclasses
import json
import os
import time

import matplotlib.image
import pytest

from mm_drake.cli import main
from mm_drake.studies.partition import QUICK_DURATION, StudyConfig, run_study


def _check_outputs(out, result):
    data = json.loads((out / "partition_study.json").read_text())
    assert data == json.loads(json.dumps(result))
    image = matplotlib.image.imread(out / "partition_study.png")
    assert image.shape[0] > 300 and image.shape[1] > 600
    return data


def test_short_study_writes_json_and_png(tmp_path):
    config = dataclasses.replace(
        StudyConfig.quick(), rates=(500.0,), latencies=(2e-3,), duration=QUICK_DURATION
    )
    result = run_study(config, tmp_path, progress=False)
    data = _check_outputs(tmp_path, result)
    cases = data["cases"]
    # 500 Hz ideal + partitioned; 2 ms on both partitions at 2 kHz.
    assert [(c["case"]["sweep"], c["case"]["compute"], c["case"]["partition"]) for c in cases] == [
        ("rate", "ideal", "paper"),
        ("rate", "partition", "paper"),
        ("latency", "partition", "paper"),
        ("latency", "partition", "gauges_remote"),
    ]
    for record in cases:
        figures = record["figures"]
        # 10 N pressed on the plate: the slide's mean normal force is near it, within the RMS.
        assert figures["mean_normal_force_N"] == pytest.approx(10.0, abs=1.0)
        assert 0.0 < figures["normal_force_rms_error_N"] <= figures["normal_force_max_error_N"]
        assert record["stable"] == (not record["reasons"])
        assert record["partition"]["feasible"]
    remote = cases[3]["partition"]["latency_into_force_group_s"]["adc_read"]
    assert remote > 2e-3
    assert set(data["boundaries"]) == {
        "rate_ideal",
        "rate_partition",
        "latency_paper",
        "latency_gauges_remote",
    }


@pytest.mark.slow
def test_quick_cli(tmp_path, capsys):
    assert main(["study", "rates", "--quick", "--quiet", "--out", str(tmp_path)]) == 0
    assert "boundary latency_paper" in capsys.readouterr().out
    data = json.loads((tmp_path / "partition_study.json").read_text())
    assert len(data["cases"]) == 8
    assert (tmp_path / "partition_study.png").stat().st_size > 10_000


def _fake_run_case(case):
    """A record without a simulation: the worker's pid; the 1 ms latency case kills its worker."""
    if case.extra_latency == 1e-3:
        os._exit(3)
    time.sleep(0.5)
    return {"label": case.label, "pid": os.getpid(), "stable": True}


def test_workers_are_honoured_and_a_crashed_case_is_recorded(monkeypatch, tmp_path):
    """``--workers N`` runs N cases at once, also above two; a case whose worker dies is
    recorded as unstable and the others go on, each record saved as it finishes."""
    import mm_drake.studies.partition as study

    monkeypatch.setattr(study, "run_case", _fake_run_case)
    cases = [study.make_case("latency", 2000.0, extra_latency=k * 1e-3) for k in (0, 2, 3, 4, 5)]
    records = study.run_cases(cases, out_dir=tmp_path, workers=5, progress=False)
    assert len({r["pid"] for r in records}) == 5
    assert [r["label"] for r in records] == [c.label for c in cases]
    crashed = study.make_case("latency", 2000.0, extra_latency=1e-3)
    records = study.run_cases([cases[0], crashed], out_dir=tmp_path, workers=2, progress=False)
    assert records[0]["stable"] and records[0]["label"] == cases[0].label
    assert not records[1]["stable"]
    assert records[1]["reasons"] == ["crash: the worker died (exit code 3)"]
    assert records[1]["case"]["extra_latency"] == 1e-3
    saved = json.loads((tmp_path / "cases" / cases[0].name / "record.json").read_text())
    assert saved == records[0]
    with pytest.raises(ValueError, match="workers = 0"):
        study.run_cases(cases, out_dir=tmp_path, workers=0, progress=False)


def test_an_interrupted_study_resumes_without_rerunning_its_cases(monkeypatch, tmp_path):
    """The study's records are kept per case: with resume, a second run of the same config
    simulates nothing again and writes the same JSON; another config is refused."""
    import mm_drake.studies.partition as study

    started = tmp_path / "started.txt"

    def fake_run_case(case):
        with open(started, "a") as stream:
            stream.write(case.name + "\n")
        record = dict(case=dataclasses.asdict(case), label=case.label, reasons=[], wall_s=0.0)
        record["case"]["overrides"] = list(case.overrides)
        # Stable above about 1.7 kHz and below about 1.5 ms: the refinement round adds cases.
        rms = 20.0 / case.force_rate + case.extra_latency
        figures = dict.fromkeys(study._FIGURE_KEYS, rms)
        return dict(record, stable=rms < 0.0115, figures=figures)

    monkeypatch.setattr(study, "run_case", fake_run_case)
    config = dataclasses.replace(
        StudyConfig.quick(), rates=(2000.0, 500.0), latencies=(0.0, 2e-3), refine=1
    )
    out = tmp_path / "study"
    first = run_study(config, out, progress=False)
    names = started.read_text().split()
    assert len(names) == len(set(names)) == len(first["cases"])
    refined = {c["case"]["force_rate"] for c in first["cases"]} - {2000.0, 500.0}
    assert sorted(refined) == pytest.approx([2000.0 / 3.0, 1000.0])
    started.write_text("")
    again = run_study(config, out, progress=False, resume=True)
    assert started.read_text() == ""
    assert again == first
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + len(names)
    with pytest.raises(ValueError, match="different sweep"):
        run_study(dataclasses.replace(config, duration=1.0), out, progress=False, resume=True)
