"""`jawgauge batch` on a real Dask LocalCluster (worker processes), with real inputs and a bad one among them.

One cluster serves the module (its start-up costs seconds); the CLI reaches it
with ``--scheduler``, the same code path as a remote cluster. The done-when
command (``batch import mrd ... --workers 2``) starts its own local cluster.
Every batch output is compared with what the single command's library
function writes for the same input.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import sys
from pathlib import Path

import pytest

from jawgauge.cli import main
from jawgauge.io import InputError
from jawgauge.pipeline import batch
from jawgauge.pipeline.batch import (
    EvaluateStep,
    ImportMrdStep,
    MeasureStep,
    make_items,
    open_engine,
    read_batch_csv,
    run_batch,
    run_item,
)
from jawgauge.pipeline.simulate import SimulationSpec, simulate_recording
from jawgauge.recording import load_recording

distributed = pytest.importorskip("distributed", reason="jawgauge batch needs the `batch` extra (dask[distributed])")

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
MRD = DATA / "mrd-davinci-tool4-left"
RUNS = ("00", "09", "22", "41")


def _mrd_files():
    files = [MRD / f"{r}.TXT" for r in RUNS]
    if not all(f.is_file() for f in files):
        pytest.skip(f"the MRD bench files of {MRD} are absent (shared data not present)")
    return files


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                  env={"JAWGAUGE_PROGRESS": "0"}) as c:
        yield c


@pytest.fixture(scope="module")
def engine(cluster):
    with open_engine(cluster.scheduler_address) as e:
        yield e


@pytest.fixture(scope="module")
def sims(tmp_path_factory):
    """Two recordings with PNG frames (2 s, 40 frames) and two without frames (4 s), all simulated with known truth."""
    root = tmp_path_factory.mktemp("sims")
    out = {}
    for name, spec in {
        "v1": SimulationSpec(duration_s=2.0, seed=1),
        "v2": SimulationSpec(duration_s=2.0, seed=2, profile="uniform"),
        "n1": SimulationSpec(duration_s=4.0, seed=3, video=False),
        "n2": SimulationSpec(duration_s=4.0, seed=4, video=False, effects=("coulomb_friction=0.05",)),
    }.items():
        simulate_recording(root / name, spec)
        out[name] = root / name
    return out


def _rows(out_dir):
    return {Path(r["input"]).name.removesuffix(".TXT"): r for r in read_batch_csv(Path(out_dir) / "batch.csv")}


def _snapshot(folder):
    """Every file under ``folder`` with its size and modification time (to show what a run did not touch)."""
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(Path(folder).rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def mrd_batch(tmp_path_factory):
    """The done-when command: the four shared MRD runs of one session, a truncated file and a missing one, --workers 2."""
    files = _mrd_files()
    root = tmp_path_factory.mktemp("mrd")
    bad = root / "bad" / "99.TXT"
    bad.parent.mkdir()
    bad.write_text("".join(files[0].read_text().splitlines(keepends=True)[:40]) + "0.039,1,2\n")  # cut mid-row
    out = root / "D"
    rc = main(["batch", "import", "mrd", *map(str, files), str(bad), str(root / "nothere.TXT"), "--out", str(out), "--workers", "2", "--dashboard-address", ":0"])
    return files, out, rc


def test_import_mrd_batch_isolates_the_bad_inputs(mrd_batch, tmp_path, capsys):
    files, out, rc = mrd_batch
    assert rc == 3  # ran to the end, some inputs failed
    rows = _rows(out)
    assert [rows[r]["status"] for r in RUNS] == ["ok"] * 4
    assert rows["99"]["status"] == "failed" and "99.TXT, line 41" in rows["99"]["message"] and "Fix:" in rows["99"]["message"]
    assert rows["nothere"]["status"] == "failed" and "does not exist" in rows["nothere"]["message"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["format"] == "jawgauge-batch/1" and summary["step"] == "import mrd"
    assert (summary["inputs"], summary["ok"], summary["failed"], summary["skipped"]) == (6, 4, 2, 0)
    assert summary["engine"]["local_cluster"] and summary["engine"]["workers"] == 2
    assert len(summary["workers"]) == 2  # both worker processes took inputs
    assert not (out / "99").exists()  # a failed input leaves no output
    # the same library function as `jawgauge import mrd`: byte-identical recordings
    from jawgauge.importers.mrd import import_mrd

    import_mrd(files[2], tmp_path / "single")
    for name in ("drive.csv", "jaw.csv", "meta.json"):
        assert (out / "22" / name).read_bytes() == (tmp_path / "single" / name).read_bytes()


def test_resume_skips_valid_outputs_and_redoes_the_rest(mrd_batch, cluster, capsys):
    files, out, _ = mrd_batch
    addr = ["--scheduler", cluster.scheduler_address]
    before = _snapshot(out / "00")
    assert main(["batch", "import", "mrd", *map(str, files), "--out", str(out), *addr]) == 0
    printed = capsys.readouterr().out
    assert f"on the cluster at {cluster.scheduler_address}" in printed and "dashboard http://" in printed
    rows = _rows(out)
    assert [rows[r]["status"] for r in RUNS] == ["skipped"] * 4
    assert _snapshot(out / "00") == before  # a skipped output is not rewritten

    # a truncated output, a lost provenance record: both done again; the others skipped
    drive = out / "22" / "drive.csv"
    drive.write_bytes(drive.read_bytes()[: drive.stat().st_size // 2])
    (out / ".batch" / "41.json").unlink()
    # an output of an older import (no torque columns), its record intact: done again, not kept
    old = out / "09" / "drive.csv"
    old.write_text("\n".join(",".join(ln.split(",")[:-2]) for ln in old.read_text().splitlines()) + "\n")
    assert main(["batch", "import", "mrd", *map(str, files), "--out", str(out), *addr]) == 0
    rows = _rows(out)
    assert rows["00"]["status"] == "skipped"
    assert rows["09"]["status"] == "ok" and "no torque columns" in rows["09"]["message"]
    assert load_recording(out / "09").drive.load_torque_Nm is not None
    assert rows["22"]["status"] == "ok" and "does not validate" in rows["22"]["message"] and "drive.csv" in rows["22"]["message"]
    assert rows["41"]["status"] == "ok" and "no readable record" in rows["41"]["message"]

    # other options make another output: done again; --force redoes a valid one
    assert main(["batch", "import", "mrd", str(files[0]), "--gain", "-0.89", "--out", str(out), *addr]) == 0
    assert "other options" in _rows(out)["00"]["message"]
    assert json.loads((out / "00" / "meta.json").read_text())["transmission"]["jaw_per_motor"] == pytest.approx(-0.89)
    assert main(["batch", "import", "mrd", str(files[0]), "--gain", "-0.89", "--out", str(out), "--force", *addr]) == 0
    assert _rows(out)["00"]["status"] == "ok"


def test_measure_then_sync_batches_match_the_single_commands(engine, sims, tmp_path):
    from jawgauge.angles import read_angles_csv
    from jawgauge.calibration.timesync import SyncConfig
    from jawgauge.pipeline.measure import measure_input
    from jawgauge.pipeline.sync import sync_recording
    from jawgauge.vision.measure import MeasureConfig

    bad = tmp_path / "vbad"
    shutil.copytree(sims["v1"], bad)
    (bad / "frames" / "000007.png").write_bytes(b"not a png")
    untouched = {k: _snapshot(sims[k]) for k in ("v1", "v2")}
    inputs = [str(sims["v1"]), str(sims["v2"]), str(bad)]
    step = MeasureStep(config=MeasureConfig())
    res = run_batch(engine, step, make_items(step, inputs, tmp_path / "M"), tmp_path / "M", show_progress=False)
    status = {Path(r.input).name: r for r in res.rows}
    assert status["v1"].status == status["v2"].status == "ok"
    # a frame that cannot be decoded costs that frame (ok = 0, counted in the summary), not the input
    assert status["vbad"].status == "ok" and "1 unreadable (frame 7)" in status["vbad"].message
    bad_rows = read_angles_csv(tmp_path / "M" / "vbad_angles.csv")
    assert bad_rows["ok"][bad_rows["frame"] == 7].tolist() == [0]
    measure_input(sims["v2"], MeasureConfig(), out=tmp_path / "single.csv")
    assert (tmp_path / "M" / "v2_angles.csv").read_bytes() == (tmp_path / "single.csv").read_bytes()

    # sync from the measured angles, into the batch folder: the recordings stay as they were
    assert main(["batch", "sync", str(sims["v1"]), str(sims["v2"]), "--angles-dir", str(tmp_path / "M"), "--out", str(tmp_path / "S"),
                 "--scheduler", engine.scheduler]) == 0
    assert {k: _snapshot(sims[k]) for k in ("v1", "v2")} == untouched
    single = sync_recording(sims["v1"], out_path=tmp_path / "single", angles=tmp_path / "M" / "v1_angles.csv", config=SyncConfig())
    assert (tmp_path / "S" / "v1" / "jaw.csv").read_bytes() == (tmp_path / "single" / "jaw.csv").read_bytes()
    doc = json.loads((tmp_path / "S" / "v1" / "sync.json").read_text())
    assert doc["offset_s"] == json.loads((tmp_path / "single" / "sync.json").read_text())["offset_s"]
    # no trigger: the row says what the single command's summary line says of the offset's trust
    warning = single.trust_warning()
    assert warning.startswith(("NOT TRUSTED", "OFFSET NOT ASSURED"))
    assert " ".join(warning.split()) in _rows(tmp_path / "S")["v1"]["message"]


def test_diagnose_batch(engine, sims, tmp_path):
    from jawgauge.pipeline.diagnose import run_diagnosis

    empty = tmp_path / "not-a-recording"
    empty.mkdir()
    rc = main(["batch", "diagnose", str(sims["n1"]), str(sims["n2"]), str(empty), "--out", str(tmp_path / "G"), "--scheduler", engine.scheduler])
    assert rc == 3
    rows = {Path(r["input"]).name: r for r in read_batch_csv(tmp_path / "G" / "batch.csv")}
    assert rows["n1"]["status"] == rows["n2"]["status"] == "ok"
    assert rows["not-a-recording"]["status"] == "failed" and "meta.json is missing" in rows["not-a-recording"]["message"]
    # the seed instrument's backlash, and the friction that was added to a clean one, are named
    assert "verdict backlash" in rows["n1"]["message"] and "verdict coulomb_friction" in rows["n2"]["message"]
    run_diagnosis(sims["n2"], tmp_path / "single")
    assert (tmp_path / "G" / "n2" / "diagnosis.json").read_bytes() == (tmp_path / "single" / "diagnosis.json").read_bytes()
    assert not (sims["n2"] / "diagnosis.json").exists()


def test_evaluate_sweep(engine, tmp_path, capsys):
    from jawgauge.pipeline.evaluate import ClosedLoopConfig, evaluate_closed_loop

    # none and the classic inverse need no trained model: the sweep stays quick
    config = ClosedLoopConfig(cycles=3, measured_by="truth", compensators=("none", "inverse"), inverse_width_deg=5.8)
    step = EvaluateStep(config=config)
    cases = ["sine:0", "uniform:1", "nosuch:2", "sine"]
    res = run_batch(engine, step, make_items(step, cases, tmp_path / "E"), tmp_path / "E", show_progress=False)
    by = {r.input: r for r in res.rows}
    assert by["sine:0"].status == by["uniform:1"].status == "ok"
    assert by["nosuch:2"].status == "failed" and "unknown profiles" in by["nosuch:2"].message
    assert by["sine"].status == "failed" and "PROFILE:SEED" in by["sine"].message
    got = json.loads((tmp_path / "E" / "uniform-seed1" / "evaluation.json").read_text())
    single = evaluate_closed_loop(None, dataclasses.replace(config, profiles=("uniform",), seed=1))
    for name in ("none", "inverse"):
        assert got[name]["mae_deg"]["per_cycle"] == pytest.approx(single[name]["mae_deg"]["per_cycle"], rel=1e-12)
    # widening the sweep keeps the finished cases; a progress bar counts the inputs
    capsys.readouterr()
    res = run_batch(engine, step, make_items(step, ["sine:0", "uniform:1", "sine:2"], tmp_path / "E"), tmp_path / "E", show_progress=True)
    assert [r.status for r in res.rows] == ["skipped", "skipped", "ok"]
    bar = capsys.readouterr().err
    assert "batch evaluate" in bar and "/3" in bar


def test_evaluate_cli_checks_the_sweep_before_it_starts(tmp_path, capsys):
    assert main(["batch", "evaluate", "--simulate", "--profile", "zigzag", "--out", str(tmp_path / "E")]) == 2
    assert "unknown --profile 'zigzag'" in capsys.readouterr().err and not (tmp_path / "E").exists()
    assert main(["batch", "evaluate", "--simulate", "--seed", "5-2", "--out", str(tmp_path / "E")]) == 2


def test_an_unexpected_error_is_a_failed_row_with_its_traceback(tmp_path):
    @dataclasses.dataclass(frozen=True)
    class Broken(ImportMrdStep):
        def run(self, item):
            raise RuntimeError("boom")

    src = tmp_path / "x.TXT"
    src.write_text("")
    (item,) = make_items(Broken(), [src], tmp_path / "out")
    r = run_item(Broken(), item)
    assert r.status == "failed" and "unexpected RuntimeError: boom" in r.message and "raise RuntimeError" in r.traceback
    assert r.worker == "local" and r.worker_peak_rss_MiB > 10


def test_a_frame_the_roi_cannot_measure_is_a_failed_row_naming_the_flag(tmp_path):
    import numpy as np

    from jawgauge.frames import write_image_folder
    from jawgauge.io import ParameterError
    from jawgauge.vision.measure import MeasureConfig, measure_frames

    config = MeasureConfig(roi_px=(1000, 1000, 5, 5))  # outside the 80x60 frames
    frame = np.full((60, 80), 100, np.uint8)
    with pytest.raises(ParameterError, match="outside the 80x60 image") as e:  # from Python: the library's words
        measure_frames([(0, 0.0, frame)], config, show_progress=False)
    assert e.value.parameter == "roi" and "--" not in str(e.value)
    write_image_folder(tmp_path / "frames", [frame] * 2, [0, 1], show_progress=False)
    (item,) = make_items(MeasureStep(config=config), [tmp_path / "frames"], tmp_path / "out")
    r = run_item(MeasureStep(config=config), item)
    assert r.status == "failed" and r.traceback is None  # a bad option, not a bug
    assert "frame 0 cannot be measured" in r.message and "Fix: check the frame source and --roi" in r.message


def test_output_names_and_refusals(tmp_path):
    a, b = tmp_path / "tool4" / "00.TXT", tmp_path / "tool5" / "00.TXT"
    assert [i.name for i in make_items(ImportMrdStep(), [a, b], tmp_path / "o")] == ["tool4_00", "tool5_00"]
    with pytest.raises(InputError, match="given twice"):
        make_items(ImportMrdStep(), [a, a], tmp_path / "o")
    rec = tmp_path / "rec"
    rec.mkdir()
    with pytest.raises(InputError, match="inside the input"):
        make_items(MeasureStep(), [rec], rec / "out")
    with pytest.raises(InputError, match="no inputs"):
        make_items(MeasureStep(), [], tmp_path / "o")
    assert [i.name for i in make_items(EvaluateStep(), ["sine:007", "uniform:1"], tmp_path / "o")] == ["sine-seed7", "uniform-seed1"]
    with pytest.raises(InputError, match="given twice"):
        make_items(EvaluateStep(), ["sine:0", "sine:00"], tmp_path / "o")


def test_without_dask_the_message_names_the_install(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` now raises ImportError
    src = tmp_path / "00.TXT"
    src.write_text("")
    assert main(["batch", "import", "mrd", str(src), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "Dask distributed, which is not installed" in err and "pip install 'jawgauge[batch]'" in err


def test_a_scheduler_and_a_local_cluster_size_conflict(cluster):
    with pytest.raises(InputError, match="--workers sets the size of a local cluster"):
        with open_engine(cluster.scheduler_address, workers=4):
            pass


def test_a_scheduler_without_workers_is_named():
    with distributed.LocalCluster(n_workers=0, processes=True, dashboard_address=":0") as empty:
        with pytest.raises(InputError, match="has had no worker for 1 s"):
            with open_engine(empty.scheduler_address, timeout_s=1.0):
                pass


def test_an_unreachable_scheduler_is_named():
    with pytest.raises(InputError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        with open_engine("tcp://127.0.0.1:9", timeout_s=1.0):
            pass


def test_workers_keep_progress_bars_off(engine):
    # the local cluster's workers inherit the user's terminal: only the batch's own bar may draw there
    assert set(engine.client.run(os.getenv, "JAWGAUGE_PROGRESS").values()) == {"0"}
    assert batch.BATCH_COLUMNS[:5] == ("input", "status", "output", "seconds", "message")
