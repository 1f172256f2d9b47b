"""The matplotlib report, the devkit figures, the statuses of ``grade`` and the eval header's
options: pure functions and files, no ROS."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.axes import Axes

from visual_odom.evaluation.grade import Outcome, RunRecord, status_of
from visual_odom.evaluation.leaderboard import format_leaderboard, results_html
from visual_odom.evaluation.report import ReportTitle, report_figure, write_figures
from visual_odom.evaluation.scoring import devkit_metrics, score
from visual_odom.evaluation.solutions import resolve_solutions, solution_options
from visual_odom.types import StampedPose

TITLE = ReportTitle("alice", "kitti00", "--scale gt")


def _legend(axes: Axes) -> list[str]:
    legend = axes.get_legend()
    assert legend is not None
    return [text.get_text() for text in legend.get_texts()]


def _drive(length_m: float, step_m: float = 1.0) -> list[StampedPose]:
    """A drive along a gentle curve in the x-z plane, one pose every ``step_m``."""
    count = int(length_m / step_m) + 1
    s = np.arange(count) * step_m
    radius = 150.0
    return [
        StampedPose(
            k * 100_000_000,
            (float(radius * (1 - np.cos(d / radius))), 0.0, float(radius * np.sin(d / radius))),
        )
        for k, d in enumerate(s)
    ]


def _estimate(truth: list[StampedPose], scale: float = 1.05) -> list[StampedPose]:
    """The truth scaled about the start, with a small lateral drift."""
    return [
        p._replace(xyz=(scale * p.xyz[0] + 0.002 * k, scale * p.xyz[1], scale * p.xyz[2]))
        for k, p in enumerate(truth)
    ]


def _values(est: list[StampedPose], truth: list[StampedPose]) -> dict[str, float | int | None]:
    return score(
        est, truth, with_orientation=False, frames_total=len(truth), time_per_frame_ms=[5.0], wall_s=1.0
    )


def test_the_figure_has_labelled_axes_in_metres_and_legends_that_quote_the_metrics() -> None:
    truth = _drive(120)
    est = _estimate(truth)
    values = _values(est, truth)
    figure = report_figure(est, truth, values, TITLE)
    top, error, segments = figure.axes
    assert figure.get_suptitle() == "alice on kitti00 (scale: --scale gt)"
    assert (top.get_xlabel(), top.get_ylabel()) == ("x (m, right)", "z (m, forward)")
    assert top.get_aspect() == 1.0  # equal aspect
    top_labels = _legend(top)
    assert {"ground truth", "estimate (as published)", "start", "end (ground truth)"} <= set(top_labels)
    assert error.get_xlabel() == "distance travelled along the ground truth (m)"
    assert error.get_ylabel() == "position error (m)"
    error_labels = _legend(error)
    assert f"Sim(3)-aligned: ate_sim3_rmse_m {values['ate_sim3_rmse_m']:.3f} m" in error_labels
    assert f"SE(3)-aligned: ate_se3_rmse_m {values['ate_se3_rmse_m']:.3f} m" in error_labels
    assert any(label.startswith("raw, as published") for label in error_labels)
    assert segments.get_ylabel() == "translation error (% of segment length)"
    segment_labels = _legend(segments)
    assert f"mean: rpe_trans_pct {values['rpe_trans_pct']:.3f} %; rpe_rot_deg_per_100m n/a" in segment_labels


def test_the_aligned_curve_is_the_printed_rmse() -> None:
    truth = _drive(60)
    est = _estimate(truth, scale=0.8)
    values = _values(est, truth)
    figure = report_figure(est, truth, values, TITLE)
    curve = next(line for line in figure.axes[1].get_lines() if str(line.get_label()).startswith("Sim(3)"))
    errors = np.asarray(curve.get_ydata(), dtype=np.float64)
    assert np.sqrt(np.mean(errors**2)) == pytest.approx(values["ate_sim3_rmse_m"], rel=1e-9)


def test_png_and_svg_are_written(tmp_path: Path) -> None:
    truth = _drive(30)
    paths = write_figures(report_figure(truth, truth, _values(truth, truth), TITLE), tmp_path)
    assert [p.name for p in paths] == ["report.png", "report.svg"]
    assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "<svg" in paths[1].read_text()[:500]


def test_an_empty_run_still_gets_a_figure() -> None:
    figure = report_figure([], [], {}, TITLE)
    assert figure.axes[0].get_xlabel() == "x (m, right)"


def test_devkit_figures_where_the_drive_is_long_enough() -> None:
    long = _drive(850, step_m=2.0)
    figures = devkit_metrics(_estimate(long), long, with_orientation=False)
    assert figures["t_rel_pct"] is not None and figures["r_rel_deg_per_100m"] is None  # points only
    assert str(figures["devkit_segments"]).endswith("of 100, 200, 300, 400, 500, 600, 700, 800 m")
    medium = _drive(250)
    assert "(the drive is 250 m)" in str(
        devkit_metrics(medium, medium, with_orientation=False)["devkit_segments"]
    )
    short = _drive(80)
    figures = devkit_metrics(short, short, with_orientation=False)
    assert figures["t_rel_pct"] is None
    assert figures["devkit_segments"] == "none: the drive (80 m) is shorter than the devkit's 100 m segments"


def _record(**changes: object) -> RunRecord:
    record = RunRecord(
        metrics={"frames_total": 30, "frames_estimated": 30},
        devkit={},
        scale="--scale gt",
        student_state="running",
        exit_code=None,
        first_missing_frame=None,
        last_output_line=None,
        gave_up=False,
        domain_id=5,
    )
    return record._replace(**changes)  # type: ignore[arg-type]


def test_statuses() -> None:
    ended = Outcome(returncode=0, timed_out=False, frames_done=30, error_line=None)
    assert status_of(_record(), ended, 30, 60) == "ok"
    crash = _record(
        student_state="crashed",
        exit_code=1,
        first_missing_frame=10,
        last_output_line="ValueError: bad",
        metrics={"frames_total": 30, "frames_estimated": 10},
    )
    assert status_of(crash, ended, 30, 60) == "crashed at frame 10: ValueError: bad"
    assert (
        status_of(_record(metrics={"frames_total": 30, "frames_estimated": 12}), ended, 30, 60)
        == "12 of 30 frames"
    )
    assert status_of(
        _record(gave_up=True, metrics={"frames_total": 30, "frames_estimated": 0}), ended, 30, 60
    ) == ("published nothing")
    hung = Outcome(returncode=-15, timed_out=True, frames_done=3, error_line=None)
    assert status_of(None, hung, 30, 60) == "timed out after 60 s (3 of 30 frames sent)"
    broken = Outcome(
        1, False, 0, "visual-odom: error: exercise.py:3: SyntaxError: invalid syntax; fix the file"
    )
    assert (
        status_of(None, broken, 30, 60) == "error: exercise.py:3: SyntaxError: invalid syntax; fix the file"
    )


def test_the_eval_header_names_the_solution_own_options(tmp_path: Path) -> None:
    from visual_odom.bundled import EXERCISES, REFERENCE

    assert solution_options(REFERENCE, None).args == ("--scale", "gt")
    assert solution_options(REFERENCE, "ground").scale == "--scale ground"
    assert solution_options(EXERCISES / "reference_ros2.py", None).args == ("--scale", "gt")  # handed on
    plain = tmp_path / "exercise.py"
    plain.write_text("import WebGUI  # --scale in a comment is no option\nparser_flag = '--scale-factor'\n")
    options = solution_options(plain, "gt")
    assert options.args == () and options.scale == "its own (no --scale option)" and options.ignored_scale


def test_solution_names_are_unique(tmp_path: Path) -> None:
    for name in ("alice", "bob"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "exercise.py").write_text("pass\n")
    (tmp_path / "extra").mkdir()
    (tmp_path / "extra" / "alice.py").write_text("pass\n")
    names = [
        s.name
        for s in resolve_solutions([tmp_path / "alice", tmp_path / "bob", tmp_path / "extra" / "alice.py"])
    ]
    assert len(set(names)) == 3 and "bob" in names


def test_leaderboard_and_page_escape_and_show_every_row(tmp_path: Path) -> None:
    rows: list[dict[str, object]] = [
        {"solution": "a<b", "bag": "k", "status": "ok", "ate_sim3_rmse_m": 0.1, "run": "runs/a/k"},
        {
            "solution": "c",
            "bag": "k",
            "status": "published nothing",
            "ate_sim3_rmse_m": None,
            "run": "runs/c/k",
        },
    ]
    table = format_leaderboard(rows)
    assert "a<b" in table and "n/a" in table and len(table.splitlines()) == 4
    page = results_html(tmp_path, rows, title="t")
    assert "a&lt;b" in page and "a<b" not in page and page.count("<tr") == 3


def test_progress_prints_plain_lines_off_a_terminal() -> None:
    import io

    from visual_odom.progress import PLAIN_LINE, Progress

    stream = io.StringIO()
    with Progress("eval", 300, "frames", stream=stream) as bar:  # a StringIO is no terminal
        for done in range(301):
            bar.update(done)
    lines = stream.getvalue().splitlines()
    assert len(lines) == 11  # every tenth, not every frame
    assert lines[-1] == "[visual-odom] eval: 300/300 frames (100 %)"
    match = PLAIN_LINE.match(lines[4])
    assert match is not None and (match["label"], match["done"], match["total"]) == ("eval", "120", "300")
