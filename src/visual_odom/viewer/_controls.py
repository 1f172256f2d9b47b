"""The page's controls: source playback and choice, video upload, student code, view, downloads.

Every handler runs on viser's thread pool and calls ``RuntimeControls``; what fails is shown
in the page and the previous state keeps working. Widgets are shared, so every tab sees and
drives the same runtime.
"""

from __future__ import annotations

import html
import logging
import os
import re
import shutil
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO, NamedTuple

import viser
from viser import _messages as viser_messages

from ..errors import VisualOdomError
from ..runtime.controls import RuntimeControls, SourceStatus, StudentStatus
from ..sources.video import VIDEO_SUFFIXES

log = logging.getLogger(__name__)

MAX_UPLOAD_BYTES = 512 * 1024 * 1024
"""Largest video the page accepts, refused by the size the browser announces before it sends a
byte. What is accepted goes to disk part by part (``StreamedUploads``): memory holds one part."""
_ACCEPT = ",".join(VIDEO_SUFFIXES) + ",video/mp4,video/x-msvideo,video/x-matroska,video/quicktime"
_NO_SOURCE = "(no source)"
RATE_RANGE = (0.1, 10.0)
"""Playback rates the page offers (one slider; its number box takes the same range)."""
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
    """A private folder (mode 0700) for uploaded videos, made at the first upload (a viewer that
    fails to start leaves none behind), removed by ``close``."""

    def __init__(self) -> None:
        self._path: Path | None = None
        self._lock = threading.Lock()

    @property
    def path(self) -> Path:
        with self._lock:
            if self._path is None:
                self._path = Path(tempfile.mkdtemp(prefix="visual-odom-uploads-"))
                os.chmod(self._path, 0o700)
            return self._path

    def names(self) -> list[str]:
        """The files kept, by name."""
        with self._lock:
            folder = self._path
        return sorted(p.name for p in folder.iterdir()) if folder is not None else []

    def open(self, name: str) -> tuple[Path, BinaryIO]:
        """A new file (mode 0600) under a sanitised, unused version of ``name``, open for writing."""
        safe = Path(sanitized_filename(name))
        for n in range(1000):
            candidate = self.path / (safe.name if n == 0 else f"{safe.stem}-{n}{safe.suffix}")
            try:
                fd = os.open(candidate, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            except FileExistsError:
                continue
            return candidate, os.fdopen(fd, "wb")
        raise OSError(f"too many uploads named {safe.name}")

    def store(self, name: str, content: bytes) -> Path:
        """Write ``content`` under a sanitised, unused version of ``name`` (mode 0600)."""
        path, out = self.open(name)
        with out:
            out.write(content)
        return path

    def close(self) -> None:
        with self._lock:
            folder, self._path = self._path, None
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)


def page_name(name: str) -> str:
    """A browser-supplied file name as literal text in a markdown message (no HTML, no markup)."""
    return re.sub(r"([\\`*_{}\[\]()#+!|~-])", r"\\\1", html.escape(name[:200]))


class _Transfer(NamedTuple):
    client_id: int
    name: str
    path: Path
    out: BinaryIO
    part_count: int
    total_bytes: int


class StreamedUploads:
    """Viser's upload protocol for one upload button, with the size checked at the start and the
    parts written to disk as they come.

    Viser buffers every part of an upload in memory and checks nothing before the end (a 600 MB
    file took the process from 194 MB to 1.3 GB), and it offers no public hook for the size the
    browser announces first (``FileTransferStartUpload.size_bytes``). So the two protocol
    handlers are replaced for this button's transfers (others still go to viser's); the
    browser's own progress notification is driven by the same acknowledgements viser sends.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        button: viser.GuiUploadButtonHandle,
        *,
        folder: UploadFolder,
        max_bytes: int,
        on_refused: Callable[[str], None],
        on_stored: Callable[[str, Path], None],
    ) -> None:
        gui: Any = server.gui
        self._interface = gui._websock_interface
        self._viser_start = gui._handle_file_transfer_start
        self._viser_part = gui._handle_file_transfer_part
        self._button_uuid = button._impl.uuid
        self._folder = folder
        self._max_bytes = max_bytes
        self._on_refused = on_refused
        self._on_stored = on_stored
        self._transfers: dict[str, _Transfer] = {}
        self._written: dict[str, int] = {}
        self._ignored: dict[str, tuple[str, int, int]] = {}
        """Transfers refused or aborted, whose parts still come: uuid -> (name, parts, bytes)."""
        self._lock = threading.Lock()
        self._interface.unregister_handler(viser_messages.FileTransferStartUpload, self._viser_start)
        self._interface.unregister_handler(viser_messages.FileTransferPart, self._viser_part)
        self._interface.register_handler(viser_messages.FileTransferStartUpload, self._start)
        self._interface.register_handler(viser_messages.FileTransferPart, self._part)
        server.on_client_disconnect(lambda client: self._drop_client(client.client_id))

    def _ack(self, transfer_uuid: str, done: int, total: int) -> None:
        self._interface.queue_message(
            viser_messages.FileTransferPartAck(
                source_component_uuid=self._button_uuid,
                transfer_uuid=transfer_uuid,
                transferred_bytes=done,
                total_bytes=total,
            )
        )

    def _start(self, client_id: int, message: viser_messages.FileTransferStartUpload) -> None:
        if message.source_component_uuid != self._button_uuid:
            self._viser_start(client_id, message)
            return
        problem = upload_problem(message.filename, message.size_bytes, self._max_bytes)
        path = out = None
        if problem is None:
            try:
                path, out = self._folder.open(message.filename)
            except OSError as err:
                reason = err.strerror or type(err).__name__
                problem = f"Could not store **{page_name(message.filename)}**: {reason}."
        if problem is not None or path is None or out is None:
            with self._lock:
                # its parts still come: dropped as they arrive
                self._ignored[message.transfer_uuid] = (
                    message.filename,
                    message.part_count,
                    message.size_bytes,
                )
            self._ack(message.transfer_uuid, message.size_bytes, message.size_bytes)  # ends the progress bar
            self._later(self._on_refused, problem or "")
            return
        with self._lock:
            self._transfers[message.transfer_uuid] = _Transfer(
                client_id, message.filename, path, out, message.part_count, message.size_bytes
            )
            self._written[message.transfer_uuid] = 0

    def _part(self, client_id: int, message: viser_messages.FileTransferPart) -> None:
        uuid = message.transfer_uuid
        with self._lock:
            transfer = self._transfers.get(uuid)
            if transfer is None:
                if uuid in self._ignored:
                    name, part_count, size = self._ignored[uuid]
                    if message.part_index >= part_count - 1:
                        del self._ignored[uuid]
                        log.info("refused upload %r: its %s were dropped as they came", name, _size(size))
                    return
                forward = True
            else:
                forward = False
        if forward:
            self._viser_part(client_id, message)
            return
        assert transfer is not None
        written = self._written[uuid]
        # Parts come in order over one websocket; a client sending more than it announced is cut off.
        if written + len(message.content) > transfer.total_bytes or message.part_index >= transfer.part_count:
            self._abort(uuid, f"**{page_name(transfer.name)}** sent more than it announced; upload it again.")
            return
        try:
            transfer.out.write(message.content)
        except OSError as err:
            self._abort(
                uuid, f"Could not store **{page_name(transfer.name)}**: {err.strerror or type(err).__name__}."
            )
            return
        written += len(message.content)
        with self._lock:
            self._written[uuid] = written
        self._ack(uuid, written, transfer.total_bytes)
        if message.part_index == transfer.part_count - 1:
            with self._lock:
                self._transfers.pop(uuid, None)
                self._written.pop(uuid, None)
            transfer.out.close()
            if written != transfer.total_bytes:
                transfer.path.unlink(missing_ok=True)
                self._later(
                    self._on_refused, f"**{page_name(transfer.name)}** arrived incomplete; upload it again."
                )
                return
            self._later(self._on_stored, transfer.name, transfer.path)

    def _abort(self, uuid: str, problem: str | None) -> None:
        with self._lock:
            transfer = self._transfers.pop(uuid, None)
            self._written.pop(uuid, None)
            if transfer is not None:
                self._ignored[uuid] = (transfer.name, transfer.part_count, transfer.total_bytes)
        if transfer is not None:
            transfer.out.close()
            transfer.path.unlink(missing_ok=True)
            if problem is not None:
                self._later(self._on_refused, problem)

    def _drop_client(self, client_id: int) -> None:
        """A tab closed mid-upload: its partial file goes."""
        with self._lock:
            dropped = [uuid for uuid, t in self._transfers.items() if t.client_id == client_id]
        for uuid in dropped:
            with self._lock:
                transfer = self._transfers.pop(uuid, None)
                self._written.pop(uuid, None)
            if transfer is not None:
                transfer.out.close()
                transfer.path.unlink(missing_ok=True)

    def close(self) -> None:
        for uuid in list(self._transfers):
            self._abort(uuid, None)

    @staticmethod
    def _later(action: Callable[..., None], *args: Any) -> None:
        """Off viser's event loop: what a finished upload starts (opening the video) takes time."""
        threading.Thread(target=action, args=args, name="viewer-upload", daemon=True).start()


def _size(n: int) -> str:
    if n >= 2**20:
        return f"{n / 2**20:.0f} MB"
    return f"{max(n, 1) / 2**10:.0f} kB"


def upload_problem(name: str, size: int, max_bytes: int) -> str | None:
    """Why an upload is refused, in words for the page; None when it is acceptable."""
    suffix = Path(name).suffix.lower()
    shown = page_name(name)
    if suffix not in VIDEO_SUFFIXES:
        return f"**{shown}** is not a video this page takes: upload one of {', '.join(VIDEO_SUFFIXES)}."
    if size > max_bytes:
        return (
            f"**{shown}** is {_size(size)}, over the {_size(max_bytes)} limit: "
            "trim it, or give it to the runtime on the command line (`--video FILE`)."
        )
    if size == 0:
        return f"**{shown}** is empty."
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
        on_play: Callable[[], None],
        downloads: Callable[[str], str],
        max_upload_bytes: int = MAX_UPLOAD_BYTES,
    ) -> None:
        self._controls = controls
        self._on_source_changed = on_source_changed
        self._on_student_restarted = on_student_restarted
        self._on_play = on_play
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
            low, high = RATE_RANGE
            self._rate = gui.add_slider(
                "Rate",
                min=min(low, status.playback_rate if status else low),  # a --rate beyond widens it
                max=max(high, status.playback_rate if status else high),
                step=0.1,
                initial_value=float(min(max(status.playback_rate if status else 1.0, low), high)),
                marks=((0.1, "0.1×"), (1.0, "1×"), (5.0, "5×"), (10.0, "10×")),
                hint=f"Playback speed, {low:g}–{high:g}× (1 = as recorded)",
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
        with gui.add_folder("Trajectories"):
            self._align = gui.add_checkbox(
                "Align estimate", False, hint="Show the estimate through a Sim(3) fit to the ground truth"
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
        self._streams = StreamedUploads(
            server,
            self._upload,
            folder=self._uploads,
            max_bytes=max_upload_bytes,
            on_refused=self._upload_refused,
            on_stored=self._uploaded,
        )
        self._restart_student.on_click(self._restart_clicked)
        self._stop_student.on_click(self._stop_clicked)
        self._reset.on_click(lambda _: on_reset())
        self._align.on_update(lambda event: on_align(event.target.value))
        self._download.on_click(self._download_clicked)

    def uploads_kept(self) -> list[str]:
        """Names of the uploaded videos in the private folder."""
        return self._uploads.names()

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
        ok = action is not None and self._run(action, self._source_message, f"{choice} failed")
        if ok and choice == "Play":
            self._on_play()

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
            low, high = RATE_RANGE
            rate = float(min(max(float(event.target.value), low), high))
            self._run(
                lambda: self._controls.set_playback_rate(rate),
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

    def _upload_refused(self, problem: str) -> None:
        self._source_message.content = problem

    def _uploaded(self, name: str, path: Path) -> None:
        """A whole upload is on disk as ``path``: play it, or say why not (without the server's paths)."""
        if not self._run(
            lambda: self._controls.use_video(path),
            self._source_message,
            f"Could not play **{page_name(name)}**",
            hide=(str(path), path.name),
        ):
            path.unlink(missing_ok=True)
            return
        self._source_message.content = f"Playing uploaded **{page_name(path.name)}**."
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
    def _run(
        action: Callable[[], object],
        message: viser.GuiMarkdownHandle,
        what: str,
        hide: tuple[str, str] | None = None,
    ) -> bool:
        """Run a control; on failure say so in ``message``. ``hide``: (server path, what to show
        instead), so no server-side path reaches the page."""
        try:
            action()
        except Exception as err:
            if not isinstance(err, VisualOdomError):
                log.exception(what)
            text = _format_error(err)
            if hide is not None:
                text = text.replace(hide[0], hide[1])
            message.content = f"{what}: {page_name(text)}"
            return False
        return True

    def close(self) -> None:
        self._streams.close()
        self._uploads.close()
