"""The viewer's parts without a bus or a browser: frames, trajectories, chunking, panels, uploads."""

from __future__ import annotations

import re
import stat

import numpy as np
import pytest
import viser
import viser.transforms as vtf

from visual_odom.runtime.controls import SourceStatus, StudentStatus
from visual_odom.trajectory.metrics import ate_sim3_rmse_m
from visual_odom.types import Frame
from visual_odom.viewer._controls import UploadFolder, page_name, sanitized_filename, upload_problem
from visual_odom.viewer._frames import FrameStore
from visual_odom.viewer._hints import (
    is_silent,
    is_slow_loop,
    jump_line,
    jumps,
    silence_line,
    skipped_line,
    slow_loop_line,
)
from visual_odom.viewer._panels import (
    ConsolePanel,
    Rates,
    errors_of,
    metrics_markdown,
    progress_percent,
    skipped_banner,
    source_banner,
    source_markdown,
    student_banner,
    student_markdown,
)
from visual_odom.viewer._scene import CHUNK_SEGMENTS, GT_FRUSTUM_M, Polyline, TrajectoryScene
from visual_odom.viewer._trajectories import TrajectoryStore
from visual_odom.viewer._views import MIN_RADIUS_M, TOP_DIRECTION, fit_camera, fit_distance, in_view
from visual_odom.viewer._world import (
    camera_wxyz_in_display,
    optical_to_display,
    similarity_in_display,
)

SEC = 1_000_000_000


def test_display_frame_is_z_up_with_the_camera_looking_along_x() -> None:
    np.testing.assert_allclose(optical_to_display([0.0, 0.0, 1.0]), [1.0, 0.0, 0.0])  # forward
    np.testing.assert_allclose(optical_to_display([1.0, 0.0, 0.0]), [0.0, -1.0, 0.0])  # right
    np.testing.assert_allclose(optical_to_display([0.0, 1.0, 0.0]), [0.0, 0.0, -1.0])  # down
    # A camera at frame 0 (identity in the optical world) looks along display +x, image down = -z.
    r = vtf.SO3(camera_wxyz_in_display((0.0, 0.0, 0.0, 1.0))).as_matrix()
    np.testing.assert_allclose(r @ [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(r @ [0.0, 1.0, 0.0], [0.0, 0.0, -1.0], atol=1e-12)


def test_a_similarity_moved_to_the_display_frame_maps_display_points_the_same_way() -> None:
    rng = np.random.default_rng(3)
    rotation = vtf.SO3.exp(rng.normal(size=3)).as_matrix()
    scale, translation = 2.5, rng.normal(size=3)
    points = rng.normal(size=(20, 3))
    s, wxyz, t = similarity_in_display(scale, rotation, translation)
    expected = optical_to_display(scale * points @ rotation.T + translation)
    got = s * optical_to_display(points) @ vtf.SO3(wxyz).as_matrix().T + t
    np.testing.assert_allclose(got, expected, atol=1e-9)


def test_a_stale_estimate_never_resets_the_run_but_the_source_going_back_does() -> None:
    store = TrajectoryStore()
    for k in range(5):
        store.add_frame(k * SEC)
        store.add_estimate(k * SEC, (float(k), 0.0, 0.0))
    first = store.read_estimate(0)
    assert len(first.positions) == 5
    store.add_estimate(4 * SEC, (9.0, 0.0, 0.0))  # same frame, estimated again
    again = store.read_estimate(0)
    assert again.generation == first.generation and len(again.positions) == 5
    assert again.positions[-1, 0] == 9.0
    store.add_estimate(1 * SEC, (0.5, 0.0, 0.0))  # stale: another node's, or ahead of the restart
    stale = store.read_estimate(0)
    assert stale.generation == first.generation and len(stale.positions) == 5
    assert store.stale_estimates == 1
    store.add_frame(1 * SEC)  # the source restarted at that stamp: the kept estimate is of the new pass
    restarted = store.read_estimate(0)
    assert restarted.generation != first.generation
    np.testing.assert_array_equal(restarted.positions, [[0.5, 0.0, 0.0]])
    store.add_ground_truth(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    store.add_ground_truth(3 * SEC, (0.0, 0.0, 3.0), (0.0, 0.0, 0.0, 1.0))
    store.add_ground_truth(2 * SEC, (0.0, 0.0, 2.0), (0.0, 0.0, 0.0, 1.0))  # the truth goes back too
    assert store.counts() == (1, 0)


def test_estimates_pair_with_ground_truth_by_stamp_whatever_arrives_first() -> None:
    store = TrajectoryStore()
    store.add_estimate(2 * SEC, (2.0, 0.0, 0.0))  # before its ground truth
    for k in range(4):
        store.add_ground_truth(k * SEC, (float(k), 0.0, 1.0), (0.0, 0.0, 0.0, 1.0))
    store.add_estimate(3 * SEC, (3.0, 0.0, 0.0))
    store.add_estimate(7 * SEC, (7.0, 0.0, 0.0))  # a stamp with no ground truth
    pairs = store.pairs()
    np.testing.assert_array_equal(pairs.frames, [2, 3])
    np.testing.assert_array_equal(pairs.ground_truth, [[2.0, 0.0, 1.0], [3.0, 0.0, 1.0]])
    np.testing.assert_array_equal(pairs.estimate, [[2.0, 0.0, 0.0], [3.0, 0.0, 0.0]])


def test_tum_export_reads_back_with_evo(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from evo.tools import file_interface

    store = TrajectoryStore()
    stamps = [1_317_384_506 * SEC + 40_000_001, 1_317_384_506 * SEC + 143_000_000]
    store.add_ground_truth(stamps[0], (0.0, -0.5, 1.25), (0.0, 0.0, 0.0, 1.0))
    store.add_ground_truth(stamps[1], (0.1, -0.5, 2.5), (0.0, 0.7071068, 0.0, 0.7071068))
    path = tmp_path / "groundtruth.tum"
    path.write_text(store.ground_truth_tum())
    assert path.read_text().splitlines()[0].startswith("1317384506.040000001 0.0 -0.5 1.25 0.0 0.0 0.0 1.0")
    trajectory = file_interface.read_tum_trajectory_file(str(path))
    np.testing.assert_allclose(trajectory.timestamps, [s / SEC for s in stamps])
    np.testing.assert_allclose(trajectory.positions_xyz[1], [0.1, -0.5, 2.5])
    np.testing.assert_allclose(trajectory.orientations_quat_wxyz[1], [0.7071068, 0.0, 0.7071068, 0.0])


@pytest.fixture(scope="module")
def server():  # type: ignore[no-untyped-def]
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield server
    server.stop()


def _sent_segments(line: Polyline) -> list[np.ndarray]:
    return line.sent_segments()


def test_a_polyline_is_chunked_and_only_its_open_chunk_is_sent_again(server) -> None:  # type: ignore[no-untyped-def]
    store = TrajectoryStore()
    line = Polyline(server.scene, "/test/chunked", (255, 0, 0))
    rng = np.random.default_rng(0)
    points = np.cumsum(rng.normal(size=(1001, 3)), axis=0)
    sent_per_update = []
    before = None
    for k, p in enumerate(points):
        store.add_estimate(k * SEC, tuple(p))
        if k % 7 == 0 or k == len(points) - 1:  # a viewer tick sees several new points at once
            line.update(store.read_estimate(line.next_read_start()))
            chunks = _sent_segments(line)
            if before is not None:
                changed = [
                    len(c)
                    for i, c in enumerate(chunks)
                    if i >= len(before) or not np.array_equal(c, before[i])
                ]
                sent_per_update.append(sum(changed))
            before = chunks
    assert line.count == 1001
    assert line.chunk_count == 1000 // CHUNK_SEGMENTS  # O(frames / N) scene nodes
    assert max(sent_per_update) <= CHUNK_SEGMENTS + 7
    segments = np.concatenate(_sent_segments(line))
    expected = optical_to_display(points)
    np.testing.assert_allclose(segments[:, 0], expected[:-1], rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(segments[:, 1], expected[1:], rtol=1e-6, atol=1e-4)
    # The newest point estimated again moves the end of the line.
    store.add_estimate(1000 * SEC, (0.0, 0.0, 0.0))
    line.update(store.read_estimate(line.next_read_start()))
    np.testing.assert_allclose(_sent_segments(line)[-1][-1, 1], [0.0, 0.0, 0.0])
    # A new run (the source started again) clears the old chunks.
    store.add_frame(1000 * SEC)
    store.add_frame(0)
    store.add_estimate(0, (1.0, 2.0, 3.0))
    line.update(store.read_estimate(line.next_read_start()))
    line.update(store.read_estimate(line.next_read_start()))
    assert line.count == 1 and line.chunk_count == 0
    line.clear()


def test_the_scene_follows_the_recent_trajectory_and_aligns_the_estimate(server) -> None:  # type: ignore[no-untyped-def]
    store = TrajectoryStore()
    scene = TrajectoryScene(server)
    for k in range(10):
        store.add_ground_truth(k * SEC, (0.0, 0.0, float(k)), (0.0, 0.0, 0.0, 1.0))
        store.add_estimate(k * SEC, (0.0, 0.0, 0.5 * k))
    scene.update(store.read_ground_truth(0), store.read_estimate(0), store.latest_ground_truth_pose())
    # the recent stretch (here all ten poses, 0 to 9 m forward) and the current pose centred
    np.testing.assert_allclose(scene.world_offset, [-4.5, 0.0, 0.0])
    centre, radius = scene.follow_sphere()
    np.testing.assert_allclose(centre, [0.0, 0.0, 0.0], atol=1e-9)
    assert radius == max(4.5, MIN_RADIUS_M) + GT_FRUSTUM_M  # and the frustum drawn ahead of the pose
    scene.set_alignment((2.0, np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3)))
    assert scene.estimate.drawn_scale == 2.0
    scene.follow = False
    store.add_ground_truth(10 * SEC, (0.0, 0.0, 10.0), (0.0, 0.0, 0.0, 1.0))
    scene.update(
        store.read_ground_truth(scene.ground_truth.next_read_start()),
        store.read_estimate(scene.estimate.next_read_start()),
        store.latest_ground_truth_pose(),
    )
    np.testing.assert_allclose(scene.world_offset, [-4.5, 0.0, 0.0])  # frozen while not following
    scene.clear()


def test_errors_after_the_sim3_fit_vanish_for_a_scaled_rotated_estimate() -> None:
    from visual_odom.viewer._viewer import _fit

    rng = np.random.default_rng(1)
    truth = np.cumsum(rng.normal(size=(50, 3)), axis=0)
    rotation = vtf.SO3.exp(np.array([0.1, -0.4, 0.2])).as_matrix()
    estimate = (truth - 3.0) @ rotation / 4.0  # up to scale, turned, shifted
    store = TrajectoryStore()
    for k in range(50):
        store.add_ground_truth(k * SEC, tuple(truth[k]), (0.0, 0.0, 0.0, 1.0))
        store.add_estimate(k * SEC, tuple(estimate[k]))
    pairs = store.pairs()
    fit = _fit(pairs)
    assert fit is not None
    errors = errors_of(pairs, fit)
    assert errors.aligned is not None and float(errors.aligned.max()) < 1e-6
    assert float(errors.raw.mean()) > 1.0
    text = metrics_markdown(True, 50, errors)
    assert f"{np.sqrt(np.mean(errors.raw**2)):.3f} m" in text
    assert ate_sim3_rmse_m(estimate, truth) < 1e-6
    assert _fit(store.pairs()._replace(frames=pairs.frames[:2])) is None


def test_without_ground_truth_the_errors_panel_says_so() -> None:
    empty = errors_of(TrajectoryStore().pairs(), None)
    assert metrics_markdown(False, 0, empty) == "**Info** this source has no ground truth: no position errors"
    assert "no estimate paired" in metrics_markdown(True, 10, empty)


def test_status_texts() -> None:
    status = SourceStatus("bag kitti", "bag", 42, 100, 9.96, 1.0, False, True, False, True)
    text = source_markdown(status, Rates(source_hz=9.96, loop_hz=49.5, estimate_hz=None), pass_number=3)
    assert "Frames sent 42 of 100" in text and "playing" in text and "looping, pass 3" in text
    assert "Source 10.0 Hz" in text and "Student loop 49.5 Hz" in text and "Estimates –" in text
    assert progress_percent(status) == 42.0
    live = status._replace(kind="live", frame_count=None, paused=True)
    assert "of" not in source_markdown(live, Rates(None, None, None)).split("\n")[1]
    assert progress_percent(live) is None
    assert "finished (exit 0)" in student_markdown(StudentStatus("finished", 0, "/x/my.py"))
    assert "stopped by you" in student_markdown(StudentStatus("stopped", 0, "/x/my.py"))
    crash = StudentStatus("crashed", 1, "/x/my.py", "ZeroDivisionError: bug (my.py:14)")
    assert "crashed (exit code 1): ZeroDivisionError: bug (my.py:14)" in student_markdown(crash)
    assert "crashed (killed by SIGKILL)" in student_markdown(StudentStatus("crashed", -9, "/x/my.py"))
    assert "could not start: my.py:2: SyntaxError" in student_markdown(
        StudentStatus("could not start", None, "/x/my.py", "my.py:2: SyntaxError: invalid syntax")
    )
    assert "running" in student_markdown(StudentStatus("running", None, "/x/my.py"))
    stalled = StudentStatus("running", None, "/x/my.py", no_estimate_s=8.4)
    assert "running, no estimate for 8 s" in student_markdown(stalled)
    assert (
        "no estimate for 8 s" in student_banner(stalled)
        and student_banner(StudentStatus("running", None, "/x")) == ""
    )
    assert "crashed" in student_banner(crash) and "visual-odom-error" in student_banner(crash)


def test_skipped_frames_are_shown_prominently_past_a_few_percent() -> None:
    status = SourceStatus("bag kitti", "bag", 100, 300, 10.0, 1.0, False, False, False, True)
    assert skipped_banner(status) == ""
    assert "visual-odom-info" in skipped_banner(status._replace(frames_skipped=2))
    one_early = status._replace(frames_skipped=1, frame_index=27)  # 4 %, but one frame
    assert "visual-odom-info" in skipped_banner(one_early)
    assert "visual-odom-warning" in skipped_banner(status._replace(frames_skipped=3, frame_index=27))
    warning = skipped_banner(status._replace(frames_skipped=25))
    assert "visual-odom-warning" in warning and "skipped 25 of 100 frames (25 %)" in warning
    assert "Lockstep" in warning
    waiting = source_banner(status._replace(waiting_for="exercise.py to subscribe to /visual_odom/image_raw"))
    assert "Waiting for exercise.py to subscribe" in waiting and "Play" in waiting


def test_the_console_keeps_the_last_lines_escaped_with_time_and_frame(server) -> None:  # type: ignore[no-untyped-def]
    console = ConsolePanel(server.gui, max_lines=3)
    for line in ["one", "two", "<b>three</b>", "Traceback (most recent call last):\n"]:
        console.add_line(line, frame=17)
    assert console.lines() == ["two", "<b>three</b>", "Traceback (most recent call last):"]
    console.flush()
    assert "&lt;b&gt;three&lt;/b&gt;" in console.shown_html and "</span>one<" not in console.shown_html
    assert re.search(r"\d\d:\d\d:\d\d +f17 </span>two", console.shown_html)
    assert "break-all" not in console.shown_html  # numbers are never cut mid-token
    console.add_separator("run 2 · bag kitti", 0)
    console.flush()
    assert "run 2 · bag kitti" in console.shown_html
    console.clear()
    console.flush()
    assert console.lines() == [] and "no output" in console.shown_html


def test_fit_camera_frames_every_point_from_any_direction_and_from_above() -> None:
    rng = np.random.default_rng(3)
    points = rng.uniform([-20, -200, -2], [300, 40, 5], size=(500, 3))
    fov, aspect = np.deg2rad(50.0), 1.6
    for direction in ([1.0, 1.0, -1.0], [-3.0, 0.5, -0.2], TOP_DIRECTION):
        position, look_at = fit_camera(points, np.array(direction), fov, aspect)
        # viser's camera: optical frame (+z forward, +y down), rolled so that +z of the world is up
        forward = (look_at - position) / np.linalg.norm(look_at - position)
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        wxyz = vtf.SO3.from_matrix(np.stack([right, down, forward], axis=1)).wxyz
        assert in_view(points, position, wxyz, fov, aspect).all()
        assert not in_view(points + 3 * (points.max(0) - points.min(0)), position, wxyz, fov, aspect).all()
    assert fit_distance(10.0, fov, 1.0) > fit_distance(10.0, fov, 2.0) * 0.99


def test_a_jump_of_the_estimate_is_found_at_its_frame() -> None:
    frames = np.arange(40)
    positions = np.stack([np.zeros(40), np.zeros(40), 0.8 * frames], axis=1)
    positions[25:] += [30.0, 0.0, 0.0]
    found = jumps(frames + 100, positions)
    assert [j.frame for j in found] == [125]
    assert found[0].step_m == pytest.approx(np.hypot(30.0, 0.8)) and found[0].median_m == pytest.approx(0.8)
    assert "Frame 125: the estimate jumped 30.0 m" in jump_line(found[0])
    assert jumps(frames, np.zeros((40, 3))) == []  # a template that estimates the origin never jumps
    assert jumps(frames[:4], positions[:4]) == []


def test_hints_say_what_to_look_at_in_one_line_with_the_frame() -> None:
    assert silence_line(40, 31, 4.2, running=True) == (
        "Frame 40: no estimate since frame 31 (4 s): "
        "does the loop call showEstimatedPoint for each new frame?"
    )
    assert "has stopped" in silence_line(40, None, 9.0, running=False) and "no estimate yet" in silence_line(
        40, None, 9.0, running=False
    )
    assert is_silent(True, 5, 3.5) and not is_silent(False, 5, 30.0) and not is_silent(True, 1, 30.0)
    assert is_slow_loop(3.0, 10.0) and not is_slow_loop(49.0, 10.0) and not is_slow_loop(None, 10.0)
    assert "Lockstep" in slow_loop_line(7, 3.0, 10.0) and "Frame 7" in skipped_line(7, 12)
    for line in (silence_line(1, 0, 3, True), slow_loop_line(1, 2, 10), skipped_line(1, 3)):
        assert "\n" not in line


def test_the_frame_store_numbers_frames_keeps_jpegs_bounded_and_restarts_with_the_stamps() -> None:
    store = FrameStore(max_frames=5, max_bytes=10_000)
    for k in range(8):
        assert store.add_frame((10 + k) * SEC) == k
        assert store.add("input", (10 + k) * SEC, b"i" * 100) == k
        store.add("debug", (10 + k) * SEC, b"d" * 100)
    assert store.count() == 8 and store.newest() == 7 and store.frame_of(12 * SEC) == 2
    assert store.jpeg("input", 2) is None and store.jpeg("input", 3) == b"i" * 100  # the last five kept
    assert store.jpeg("debug", 7) == b"d" * 100 and store.kept_bytes() == 1000
    store.add_frame(20 * SEC)
    store.add("input", 20 * SEC, b"x" * 9_950)
    assert store.kept_bytes() <= 10_000
    generation = store.generation
    store.add_frame(1 * SEC)  # the stamps went back: a new run
    assert store.generation == generation + 1 and store.count() == 1 and store.frame_of(1 * SEC) == 0


def test_frames_a_source_reads_again_keep_the_means_to_read_them_instead_of_a_jpeg() -> None:
    store = FrameStore()
    frame = Frame(4, 10 * SEC, np.zeros((2, 2, 3), np.uint8))
    assert store.add_frame(10 * SEC, again=lambda: frame) == 0
    store.add("debug", 10 * SEC, b"d" * 100)
    assert store.add_frame(11 * SEC) == 1  # a source that cannot: its JPEG comes, and is kept
    store.add("input", 11 * SEC, b"i" * 100)
    again = store.again(0)
    assert again is not None and again() is frame and store.jpeg("input", 0) is None
    assert store.jpeg("debug", 0) == b"d" * 100 and store.again(1) is None and store.kept_bytes() == 200
    assert store.add_frame(1 * SEC) == 0  # the stamps went back: a new run
    assert store.add("input", 12 * SEC, b"late") is None  # the last run's JPEG, late: dropped
    assert store.count() == 1 and store.again(0) is None and store.jpeg("input", 0) is None


def test_the_console_caps_each_line_and_its_total_size(server) -> None:  # type: ignore[no-untyped-def]
    console = ConsolePanel(server.gui, max_lines=300, max_line_chars=2000, max_chars=10_000)
    for _ in range(100):
        console.add_line("x" * 2**20)  # 100 lines of 1 MB put 104,857,722 characters in the page
    lines = console.lines()
    assert all(len(line) == 2001 and line.endswith("…") for line in lines)
    assert sum(map(len, lines)) <= 10_000 and len(lines) == 4
    console.flush()
    assert len(console.shown_html) < 11_000


def test_uploaded_names_are_sanitised_and_stored_privately() -> None:
    assert sanitized_filename("../../etc/passwd") == "passwd"
    assert sanitized_filename("C:\\videos\\My Drive (1).MP4") == "My_Drive_1.mp4"
    assert sanitized_filename(".hidden.mkv") == "hidden.mkv"
    assert sanitized_filename("ünïcode vidéo.mov") == "n_code_vid_o.mov"
    folder = UploadFolder()
    assert folder.names() == []  # nothing made before the first upload
    try:
        assert stat.S_IMODE(folder.path.stat().st_mode) == 0o700
        first = folder.store("../clip.mp4", b"abc")
        second = folder.store("clip.mp4", b"def")
        assert first.parent == folder.path and first.name == "clip.mp4" and second.name == "clip-1.mp4"
        assert stat.S_IMODE(first.stat().st_mode) == 0o600 and second.read_bytes() == b"def"
        kept = folder.path
    finally:
        folder.close()
    assert not kept.exists()


def test_file_names_in_page_messages_are_text() -> None:
    problem = upload_problem("<img src=x onerror=alert(1)><b>x</b>*y*.txt", 10, 100)
    assert problem is not None and "<img" not in problem and "<b>" not in problem
    assert "&lt;img" in problem and "\\*y\\*" in problem
    assert page_name("a_b [c](d)") == "a\\_b \\[c\\]\\(d\\)"


def test_uploads_are_refused_with_a_reason() -> None:
    assert upload_problem("clip.MOV", 10, 100) is None
    assert "not a video" in upload_problem("notes.txt", 10, 100)  # type: ignore[operator]
    assert "over the 1 MB limit" in upload_problem("big.mp4", 3 * 2**20, 2**20)  # type: ignore[operator]
    assert "empty" in upload_problem("none.mp4", 0, 100)  # type: ignore[operator]
