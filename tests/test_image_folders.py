"""Image folders through ``jawgauge measure``: natural order, ``--order name``, the ``source`` column."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.special import erf

from jawgauge.angles import read_angles_csv
from jawgauge.cli import main as cli_main
from jawgauge.frames import natural_key, open_source
from jawgauge.io import InputError

SERVO = Path(os.environ.get("JAWGAUGE_DATA", "/work/shared/data")) / "servo-webcam"


def bar_image(angle_deg, *, h=240, w=320, blur_px=1.0):
    """A bright 160 × 40 px bar on a dark ground at ``angle_deg`` (CCW, screen y up), blurred."""
    y, x = np.mgrid[0:h, 0:w].astype(float)
    a = np.radians(angle_deg)
    t = (x - w / 2) * np.cos(a) - (y - h / 2) * np.sin(a)
    d = (x - w / 2) * np.sin(a) + (y - h / 2) * np.cos(a)
    phi = lambda z: 0.5 * (1 + erf(z / (blur_px * np.sqrt(2))))  # noqa: E731
    return (40 + 150 * phi(20 - d) * phi(20 + d) * phi(80 - t) * phi(80 + t)).astype(np.uint8)


def test_natural_key_orders_digit_runs_as_numbers():
    names = ["10_degree.jpg", "2_degree.jpg", "1_degree.jpg", "100_degree.jpg", "b.jpg", "a2.jpg", "a10.jpg"]
    assert sorted(names, key=natural_key) == ["1_degree.jpg", "2_degree.jpg", "10_degree.jpg", "100_degree.jpg", "a2.jpg", "a10.jpg", "b.jpg"]


def test_image_folder_natural_and_name_order(tmp_path):
    for n in (0, 1, 2, 10, 11, 100):
        cv2.imwrite(str(tmp_path / f"{n}_degree.png"), np.full((4, 6), n, np.uint8))
    natural = open_source(tmp_path)
    assert natural.file_names == tuple(f"{n}_degree.png" for n in (0, 1, 2, 10, 11, 100))
    # names that do not end in a frame number are counted in the order read; each image is its own
    assert [(n, int(im[0, 0])) for n, _, im in natural] == [(0, 0), (1, 1), (2, 2), (3, 10), (4, 11), (5, 100)]
    by_name = open_source(tmp_path, order="name")
    text_order = (0, 100, 10, 11, 1, 2)  # "0" < "_" in ASCII: 100_ before 10_ before 1_
    assert by_name.file_names == tuple(f"{n}_degree.png" for n in text_order)
    assert [int(im[0, 0]) for _, _, im in by_name] == list(text_order)
    with pytest.raises(InputError, match="order"):
        open_source(tmp_path, order="date")


def test_frame_numbered_names_keep_their_numbers(tmp_path):
    for n in (3, 20, 100):  # not zero-padded: text order would put 100 before 20 and 3
        cv2.imwrite(str(tmp_path / f"frame{n}.png"), np.full((4, 6), n, np.uint8))
    assert [n for n, _, _ in open_source(tmp_path, fps=10.0)] == [3, 20, 100]
    # in plain text order the numbers do not increase, so the frames are counted instead
    assert [(n, int(im[0, 0])) for n, _, im in open_source(tmp_path, order="name")] == [(0, 100), (1, 20), (2, 3)]


def _bar_folder(folder: Path, angles_deg) -> None:
    folder.mkdir()
    for a in angles_deg:
        cv2.imwrite(str(folder / f"{a}_degree.png"), bar_image(10.0 + 0.2 * a))  # small steps: the tracker follows


def test_cli_image_folder_csv_has_source_in_natural_order(tmp_path, capsys):
    d = tmp_path / "shots"
    _bar_folder(d, (0, 1, 2, 10))
    out = tmp_path / "a.csv"
    assert cli_main(["measure", str(d), "--edge", "lower", "--out", str(out)]) == 0
    header = out.read_text().splitlines()[0].split(",")
    assert header == ["frame", "time_s", "angle_deg", "theta_deg", "sigma_deg", "ok", "source"]
    c = read_angles_csv(out)
    assert c["source"].tolist() == ["0_degree.png", "1_degree.png", "2_degree.png", "10_degree.png"]
    assert c["frame"].tolist() == [0, 1, 2, 3] and c["ok"].tolist() == [1, 1, 1, 1]
    # every row is the image it names: the bar turned by a fifth of the number in its name
    np.testing.assert_allclose(c["theta_deg"], 0.2 * np.array([0, 1, 2, 10]), atol=0.01)
    assert np.isnan(c["time_s"]).all()  # no timestamps and no --fps
    by_name = tmp_path / "b.csv"
    assert cli_main(["measure", str(d), "--edge", "lower", "--order", "name", "--fps", "5", "--out", str(by_name)]) == 0
    c = read_angles_csv(by_name)
    assert c["source"].tolist() == sorted(["0_degree.png", "10_degree.png", "1_degree.png", "2_degree.png"])
    np.testing.assert_allclose(c["theta_deg"], 0.2 * np.array([0, 10, 1, 2]), atol=0.01)
    np.testing.assert_allclose(c["time_s"], [0.0, 0.2, 0.4, 0.6])
    with pytest.raises(SystemExit):
        cli_main(["measure", str(d), "--order", "date", "--out", str(tmp_path / "c.csv")])
    assert "invalid choice: 'date'" in capsys.readouterr().err


def test_source_column_round_trips_a_comma_in_a_name(tmp_path):
    d = tmp_path / "odd names"
    d.mkdir()
    names = ["a,1.png", 'say "2".png']
    for k, name in enumerate(names):
        cv2.imwrite(str(d / name), bar_image(10.0 + k))
    out = tmp_path / "a.csv"
    assert cli_main(["measure", str(d), "--edge", "lower", "--out", str(out)]) == 0
    c = read_angles_csv(out)
    assert c["source"].tolist() == names
    np.testing.assert_allclose(c["theta_deg"], [0, 1], atol=0.01)


def test_recording_and_video_rows_have_no_source(tmp_path):
    from jawgauge.frames import write_video

    video = write_video(tmp_path / "v.mkv", [bar_image(10.0 + k) for k in range(3)], fps=10.0)
    assert open_source(video).file_names is None
    out = tmp_path / "v.csv"
    assert cli_main(["measure", str(video), "--edge", "lower", "--out", str(out)]) == 0
    assert "source" not in read_angles_csv(out)


@pytest.mark.skipif(not SERVO.is_dir(), reason="the servo photos (data/servo-webcam) are absent")
def test_measure_servo_folder_commanded_order_and_no_library_warning(tmp_path):
    """The user's path on the real photos: no library warning on stderr, rows in commanded order, each naming its photo."""
    out = tmp_path / "servo.csv"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    # both orders: plain text order is the one that met the all-NaN median
    for order in ("natural", "name"):
        run = subprocess.run([sys.executable, "-m", "jawgauge", "measure", str(SERVO), "--order", order, "--out", str(out)],
                             capture_output=True, text=True, cwd=tmp_path, env=env)
        assert run.returncode == 0, run.stderr
        assert "Warning" not in run.stderr and "warning" not in run.stderr, run.stderr
        c = read_angles_csv(out)
        commanded = [int(s.split("_")[0]) for s in c["source"]]
        assert len(commanded) == 181
        if order == "natural":
            assert commanded == list(range(181)) and c["frame"].tolist() == list(range(181))
        else:
            assert c["source"].tolist() == sorted(f"{n}_degree.jpg" for n in range(181))
