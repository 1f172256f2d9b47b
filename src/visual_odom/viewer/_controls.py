"""The page's controls: source playback and choice, video upload, student code, view, downloads.

Every handler runs on viser's thread pool and calls ``RuntimeControls``; what fails is shown
in the page and the previous state keeps working. Widgets are shared, so every tab sees and
drives the same runtime.
"""

from __future__ import annotations

import logging
import os
import re
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import viser

from ..errors import VisualOdomError
from ..runtime.controls import RuntimeControls, SourceStatus, StudentStatus
from ..sources.video import VIDEO_SUFFIXES

log = logging.getLogger(__name__)

MAX_UPLOAD_BYTES = 512 * 1024 * 1024
"""Largest video the page accepts. Viser assembles an upload in memory (and its button keeps the
newest one), so this bounds the viewer's memory too."""
_ACCEPT = ",".join(VIDEO_SUFFIXES) + ",video/mp4,video/x-msvideo,video/x-matroska,video/quicktime"
_NO_SOURCE = "(no source)"
DOWNLOADS = {"Estimate": "estimated", "Ground truth": "groundtruth"}
"""Download button -> file name stem (the names `visual-odom run --out` writes)."""


def sanitized_filename(name: str) -> str:
    """A browser-supplied file name reduced to a safe base name: ``[A-Za-z0-9._-]``, no leading dot."""
    base = re.split(r"[\\/]", name)[-1]
    stem, dot, suffix = base.rpartition(".")
    if not dot:
        stem, suffix = base, ""
    stem = re.sub(r"[^A-Za-z0-9_-]+", "_", stem).strip("_-")[:80] or "video"
    suffix = re.sub(r"[^A-Za-z0-9]+", "", suffix).lower()[:8]
    return f"{stem}.{suffix}" if suffix else stem


class UploadFolder:
    """A private folder (mode 0700) for uploaded videos, removed by ``close``."""

    def __init__(self) -> None:
        self.path = Path(tempfile.mkdtemp(prefix="visual-odom-uploads-"))
        os.chmod(self.path, 0o700)

    def store(self, name: str, content: bytes) -> Path:
        """Write ``content`` under a sanitised, unused version of ``name`` (mode 0600)."""
        safe = Path(sanitized_filename(name))
        for n in range(1000):
            candidate = self.path / (safe.name if n == 0 else f"{safe.stem}-{n}{safe.suffix}")
            try:
                fd = os.open(candidate, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            except FileExistsError:
                continue
            with os.fdopen(fd, "wb") as out:
                out.write(content)
            return candidate
        raise OSError(f"too many uploads named {safe!r}")

    def close(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)


def _size(n: int) -> str:
    if n >= 2**20:
        return f"{n / 2**20:.0f} MB"
    return f"{max(n, 1) / 2**10:.0f} kB"


def upload_problem(name: str, size: int, max_bytes: int) -> str | None:
    """Why an upload is refused, in words for the page; None when it is acceptable."""
    suffix = Path(name).suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        return f"**{name}** is not a video this page takes: upload one of {', '.join(VIDEO_SUFFIXES)}."
    if size > max_bytes:
        return (
            f"**{name}** is {_size(size)}, over the {_size(max_bytes)} limit: "
            "trim it, or give it to the runtime on the command line (`--video FILE`)."
        )
    if size == 0:
        return f"**{name}** is empty."
    return None


def _format_error(err: Exception) -> str:
    return str(err) or type(err).__name__


class Controls:
    """The Source, Student and View folders of the control panel."""

    def __init__(
        self,
        server: viser.ViserServer,
        controls: RuntimeControls,
        *,
        on_source_changed: Callable[[], None],
        on_student_restarted: Callable[[], None],
        on_reset: Callable[[], None],
        on_clear_past_runs: Callable[[], None],
        on_align: Callable[[bool], None],
        on_follow: Callable[[bool], None],
        downloads: Callable[[str], str],
        max_upload_bytes: int = MAX_UPLOAD_BYTES,
    ) -> None:
        self._controls = controls
        self._on_source_changed = on_source_changed
        self._on_student_restarted = on_student_restarted
        self._downloads = downloads
        self._max_upload_bytes = max_upload_bytes
        self._uploads = UploadFolder()
        gui = server.gui
        status = controls.source_status()

        with gui.add_folder("Source"):
            self._run_button = gui.add_button(
                "Run from start",
                icon=viser.Icon.PLAYER_TRACK_NEXT,
                color="green",
                hint="Stop your code, rewind to frame 0, clear the trajectories, start your code again "
                "(saving your file does the same)",
            )
            self._playback = gui.add_button_group("Playback", ("Play", "Pause"))
            self._lockstep = gui.add_checkbox(
                "Lockstep",
                status.lockstep if status else False,
                hint="Hand over every frame and wait for its estimate (as eval does): no frame skipped. "
                "Changing it starts a new run.",
            )
            self._rate = gui.add_slider(
                "Rate",
                min=0.25,
                max=4.0,
                step=0.25,
                initial_value=status.playback_rate if status else 1.0,
                hint="Playback speed (1 = as recorded)",
            )
            self._loop = gui.add_checkbox("Loop", status.loop if status else False)
            self._source = gui.add_dropdown("Source", (_NO_SOURCE,), hint="What the runtime plays")
            self._upload = gui.add_upload_button(
                "Upload video",
                icon=viser.Icon.UPLOAD,
                mime_type=_ACCEPT,
                hint=f"{', '.join(VIDEO_SUFFIXES)}, up to {_size(max_upload_bytes)}",
            )
            self._source_message = gui.add_markdown("")
        with gui.add_folder("Student code"):
            self._stop_student = gui.add_button("Stop student", icon=viser.Icon.PLAYER_STOP, color="red")
            self._restart_student = gui.add_button(
                "Restart student only",
                icon=viser.Icon.REFRESH,
                hint="Your code starts again at the current frame, not frame 0: its estimate starts there",
            )
            self._rewind = gui.add_button(
                "Rewind source only",
                icon=viser.Icon.PLAYER_SKIP_BACK,
                hint="Frame 0 again while your code keeps running with its state: its estimate continues",
            )
            self._student_message = gui.add_markdown("")
        with gui.add_folder("View"):
            self._align = gui.add_checkbox(
                "Align estimate", False, hint="Show the estimate through a Sim(3) fit to the ground truth"
            )
            self._follow = gui.add_checkbox(
                "Follow camera", True, hint="Keep the view centred on the current pose"
            )
            self._reset = gui.add_button("Reset trajectories", icon=viser.Icon.TRASH)
            self._clear_past = gui.add_button(
                "Clear previous runs",
                icon=viser.Icon.ERASER,
                hint="Remove the faded estimates of earlier runs",
            )
            self._download = gui.add_button_group(
                "Download (TUM)", tuple(DOWNLOADS), hint="stamp x y z qx qy qz qw, in the ground-truth frame"
            )

        self._refresh_sources(status)

        self._run_button.on_click(self._run_clicked)
        self._lockstep.on_update(self._lockstep_changed)
        self._rewind.on_click(self._rewind_clicked)
        self._clear_past.on_click(lambda _: on_clear_past_runs())
        self._playback.on_click(self._playback_clicked)
        self._rate.on_update(self._rate_changed)
        self._loop.on_update(self._loop_changed)
        self._source.on_update(self._source_chosen)
        self._upload.on_upload(self._uploaded)
        self._restart_student.on_click(self._restart_clicked)
        self._stop_student.on_click(self._stop_clicked)
        self._reset.on_click(lambda _: on_reset())
        self._align.on_update(lambda event: on_align(event.target.value))
        self._follow.on_update(lambda event: on_follow(event.target.value))
        self._download.on_click(self._download_clicked)

    @property
    def upload_folder(self) -> Path:
        return self._uploads.path

    # --- periodic refresh from the runtime's state
    def refresh(self, source: SourceStatus | None, student: StudentStatus | None) -> None:
        self._refresh_sources(source)
        if source is not None and self._lockstep.value != source.lockstep:
            self._lockstep.value = source.lockstep  # type: ignore[misc]
        running = student is not None and student.state == "running"
        has_student = student is not None and student.state != "none"
        if self._restart_student.disabled != (not has_student):
            self._restart_student.disabled = not has_student
        if self._stop_student.disabled != (not running):
            self._stop_student.disabled = not running

    def _refresh_sources(self, status: SourceStatus | None) -> None:
        names = tuple(self._controls.available_sources() or ())
        current = status.name if status is not None else None
        options = names or ((current,) if current else (_NO_SOURCE,))
        if tuple(self._source.options) != options:
            self._source.options = options
        if current in options and self._source.value != current:
            # viser's props class declares ``value`` as a plain field, hiding the handle's setter.
            self._source.value = current  # type: ignore[misc]

    # --- handlers (viser thread pool; event.client is None for our own assignments)
    def _playback_clicked(self, event: viser.GuiEvent[Any]) -> None:
        choice = event.target.value
        action = {"Play": self._controls.resume, "Pause": self._controls.pause}.get(choice)
        if action is not None:
            self._run(action, self._source_message, f"{choice} failed")

    def _run_clicked(self, _: viser.GuiEvent[Any]) -> None:
        if self._run(self._controls.run_from_start, self._source_message, "Run failed"):
            self._source_message.content = "New run from frame 0."

    def _rewind_clicked(self, _: viser.GuiEvent[Any]) -> None:
        if self._run(self._controls.restart_source, self._student_message, "Rewind failed"):
            self._student_message.content = (
                "Source rewound to frame 0; your code kept its state, so its estimate continues. "
                "**Run from start** for a fresh run."
            )

    def _lockstep_changed(self, event: viser.GuiEvent[Any]) -> None:
        if event.client is None:
            return
        # A click switches it: the box's value may already be the refresh's (5 Hz) copy of the old state.
        status = self._controls.source_status()
        on = not status.lockstep if status is not None else bool(event.target.value)
        if self._run(
            lambda: self._controls.set_lockstep(on), self._source_message, "Setting lockstep failed"
        ):
            self._source_message.content = (
                "Lockstep on: every frame waits for its estimate; a new run from frame 0."
                if on
                else "Lockstep off: frames come at the source's rate; a new run from frame 0."
            )

    def _rate_changed(self, event: viser.GuiEvent[Any]) -> None:
        if event.client is not None:
            self._run(
                lambda: self._controls.set_playback_rate(float(event.target.value)),
                self._source_message,
                "Setting the rate failed",
            )

    def _loop_changed(self, event: viser.GuiEvent[Any]) -> None:
        if event.client is not None:
            self._run(
                lambda: self._controls.set_loop(bool(event.target.value)),
                self._source_message,
                "Setting loop failed",
            )

    def _source_chosen(self, event: viser.GuiEvent[Any]) -> None:
        if event.client is None:
            return
        name = event.target.value
        status = self._controls.source_status()
        if name == _NO_SOURCE or (status is not None and status.name == name):
            return
        if self._run(
            lambda: self._controls.switch_source(name), self._source_message, f"Switching to {name} failed"
        ):
            self._source_message.content = f"Playing **{name}**."
            self._on_source_changed()
        self._refresh_sources(self._controls.source_status())

    def _uploaded(self, event: viser.GuiEvent[Any]) -> None:
        uploaded = event.target.value
        problem = upload_problem(uploaded.name, len(uploaded.content), self._max_upload_bytes)
        if problem is not None:
            self._source_message.content = problem
            return
        try:
            path = self._uploads.store(uploaded.name, uploaded.content)
        except OSError as err:
            self._source_message.content = f"Could not store **{uploaded.name}**: {err}"
            return
        if not self._run(
            lambda: self._controls.use_video(path),
            self._source_message,
            f"Could not play **{uploaded.name}**",
        ):
            path.unlink(missing_ok=True)
            return
        self._source_message.content = f"Playing uploaded **{path.name}**."
        self._on_source_changed()
        self._refresh_sources(self._controls.source_status())

    def _restart_clicked(self, _: viser.GuiEvent[Any]) -> None:
        if self._run(self._controls.restart_student, self._student_message, "Restart failed"):
            self._student_message.content = (
                "Your code started again at the current frame: its estimate starts there. "
                "**Run from start** compares the whole trajectory."
            )
            self._on_student_restarted()

    def _stop_clicked(self, _: viser.GuiEvent[Any]) -> None:
        if self._run(self._controls.stop_student, self._student_message, "Stop failed"):
            self._student_message.content = ""

    def _download_clicked(self, event: viser.GuiEvent[Any]) -> None:
        client = event.client
        which = DOWNLOADS.get(event.target.value)
        if client is None or which is None:
            return
        text = self._downloads(which)
        if not text:
            client.add_notification(
                "Nothing to download",
                f"No {event.target.value.lower()} trajectory yet.",
                auto_close_seconds=4.0,
            )
            return
        client.send_file_download(f"{which}.tum", text.encode(), save_immediately=True)

    @staticmethod
    def _run(action: Callable[[], object], message: viser.GuiMarkdownHandle, what: str) -> bool:
        try:
            action()
        except Exception as err:
            if not isinstance(err, VisualOdomError):
                log.exception(what)
            message.content = f"{what}: {_format_error(err)}"
            return False
        return True

    def close(self) -> None:
        self._uploads.close()
