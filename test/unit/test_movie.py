"""The movie of a run: a file ffprobe reads, as long as the run times the slow factor."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from h4_control.analysis.analyze_command import main as analyze_main
from h4_control.analysis.bag_series import StateSeries
from h4_control.analysis.movie import FPS, GIF_FPS, write_movie
from h4_control.analysis.synthetic import write_synthetic_run
from h4_kinematics import H4Geometry, H4Kinematics

CONFIG = Path(__file__).resolve().parents[2] / "config" / "h4.yaml"
FFPROBE = shutil.which("ffprobe")
needs_ffmpeg = pytest.mark.skipif(
    FFPROBE is None or shutil.which("ffmpeg") is None,
    reason="ffmpeg/ffprobe not installed (tools/setup.sh installs Debian's ffmpeg)",
)


def probe(path: Path) -> tuple[float, float, int]:
    """Duration (s), frame rate (1/s) and frame count of a video file, as ffprobe reads them."""
    assert FFPROBE is not None
    out = subprocess.run(
        [FFPROBE, "-v", "error", "-count_frames", "-show_entries",
         "format=duration:stream=r_frame_rate,nb_read_frames", "-of", "json", str(path)],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    info = json.loads(out)
    num, den = (int(v) for v in info["streams"][0]["r_frame_rate"].split("/"))
    return float(info["format"]["duration"]), num / den, int(info["streams"][0]["nb_read_frames"])


@pytest.fixture(scope="module")
def run() -> tuple[StateSeries, H4Geometry]:
    """One second of /h4/state: a quintic move with a tracking error, q from the IK."""
    kin = H4Kinematics(H4Geometry.from_yaml(CONFIG))
    t = np.arange(0.0, 1.0 + 1e-9, 0.001)
    a, b = np.array([0.0, 0.0, -0.3, 0.0]), np.array([0.025, 0.075, -0.5, 0.35])
    s = np.clip((t - 0.2) / 0.6, 0.0, 1.0)
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    x_d = a + s[:, None] * (b - a)
    x = x_d + 0.002 * np.sin(np.pi * s)[:, None] * np.array([1.0, 0.0, 0.0, 0.01])
    q_d = np.array([kin.inverse(v) for v in x_d])
    q = np.array([kin.inverse(v) for v in x])
    zero = np.zeros_like(t)
    state = StateSeries(
        t=t,
        cycle=np.arange(t.size, dtype=np.uint64),
        mode=np.where((t >= 0.2) & (t < 0.8), 2, 3).astype(np.uint8),
        q=q,
        q_desired=q_d,
        qd=np.zeros_like(q),
        qd_desired=np.zeros_like(q),
        x=x,
        x_desired=x_d,
        voltage=np.zeros_like(q),
        lateness=zero,
        compute_time=zero,
    )
    return state, kin.geometry


@needs_ffmpeg
@pytest.mark.parametrize("slow", [1.0, 3.0])
def test_the_movie_lasts_the_run_times_the_slow_factor(run, tmp_path, slow):
    state, geometry = run
    seen = []
    movie = write_movie(state, geometry, tmp_path, slow=slow, progress=lambda d, n: seen.append(d))
    assert movie.path.suffix == ".mp4"
    duration, fps, frames = probe(movie.path)
    assert fps >= 25.0
    assert fps == FPS
    assert duration == pytest.approx(1.0 * slow, abs=1.5 / fps)
    assert frames == movie.frames == round(1.0 * slow * FPS)
    assert seen == list(range(1, frames + 1))  # the progress bar saw every frame


@needs_ffmpeg
def test_without_ffmpeg_the_movie_is_a_gif(run, tmp_path):
    state, geometry = run
    movie = write_movie(state, geometry, tmp_path, ffmpeg="")
    assert movie.path.suffix == ".gif"
    duration, _, frames = probe(movie.path)
    assert frames == GIF_FPS
    assert duration == pytest.approx(1.0, abs=0.05)


@needs_ffmpeg
def test_h4_analyze_movie_slow(tmp_path, capsys):
    bag = write_synthetic_run(tmp_path / "bag", duration=1.0).path
    status = analyze_main([str(bag), "--out", str(tmp_path / "out"), "--movie", "--slow", "2"])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    assert "100%" in captured.err  # the progress bar
    path = tmp_path / "out" / "movie-slow2.mp4"
    assert f"movie written to {path}" in captured.out
    duration, fps, _ = probe(path)
    assert duration == pytest.approx(2.0, abs=0.1)
    assert fps >= 25.0


def test_a_bag_without_the_state_is_refused_with_what_is_missing(tmp_path, capsys):
    bag = write_synthetic_run(tmp_path / "bag", duration=0.5, drop={"/h4/state": range(500)}).path
    status = analyze_main([str(bag), "--movie"])
    assert status == 1
    err = capsys.readouterr().err
    assert "/h4/state" in err
    assert not list(Path(bag).glob("analysis/movie*"))


def test_a_slow_factor_below_one_is_bad_usage(capsys):
    assert analyze_main(["nowhere", "--movie", "--slow", "0.5"]) == 2
    assert "--slow must be 1 or more" in capsys.readouterr().err
