"""The two image panels: raw messages in, a scaled JPEG per frame kept, the newest shown.

Bus callbacks only queue the serialized message (``offer``; a short queue, the oldest dropped
when the worker falls behind), and the runtime hands its own input frames over as arrays
(``offer_frame``: taking 1.4 MB back from the bus, in the process that sent it, cost more than
all the rest of the viewer); one worker thread decodes and scales each frame, keeps its JPEG
in the timeline's ``FrameStore`` and, at a bounded rate, hands the newest image to viser, which
JPEG-encodes it again on that same thread. A frame its source reads again (a bag's input) is
not kept: only the newest is scaled, when the panel's update comes due, and the timeline has
its source read frame k again (``FrameStore.again``). Viser keeps only the newest value of an
image for each tab, so a slow browser skips frames instead of queueing them, and nothing here
can hold up a publisher. While the timeline shows an earlier frame (``show_frame``) the panels hold it.

What a callback keeps is bounded: an image over ``MAX_PIXELS`` is dropped (logged once per
panel), one over ``KEEP_RAW_PIXELS`` is scaled down on arrival, so a student showing 8000×8000
frames costs a display-sized image here, not 192 MB per message.
"""

from __future__ import annotations

import logging
import textwrap
import threading
import time
from collections import deque

import cv2
import numpy as np
import viser

from ..bus import topics
from ..bus.images import decode_image, fit_width, image_header
from ..errors import ImageEncodingError
from ..runtime.controls import FrameAgain
from ._frames import FrameStore, PanelName

log = logging.getLogger(__name__)

MAX_RATE_HZ = 15.0
"""Most updates per second of each panel."""
DISPLAY_WIDTH = topics.DEBUG_IMAGE_WIDTH
"""Images wider than this are scaled down to it for display (the HALs send none wider)."""
JPEG_QUALITY = 75
MAX_PIXELS = 4096 * 4096
"""Larger images are not shown (the panel says why)."""
KEEP_RAW_PIXELS = 1920 * 1080
"""Larger images are decoded and scaled to the display width as they arrive, not kept whole."""
QUEUE_LENGTH = 16
"""Messages a panel holds for the worker; beyond that the oldest goes (its frame is not kept)."""


def placeholder(text: str, width: int = DISPLAY_WIDTH, height: int = 194) -> np.ndarray:
    """A dark RGB image saying ``text`` (wrapped): before the first frame, or why there is none."""
    image = np.full((height, width, 3), 40, dtype=np.uint8)
    lines = textwrap.wrap(text, width=58)[:5]
    top = height // 2 - 11 * (len(lines) - 1)
    for k, line in enumerate(lines):
        cv2.putText(
            image,
            line,
            (16, top + 22 * k + 6),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            (210, 210, 210),
            1,
            cv2.LINE_AA,
        )
    return image


def stale_image(rgb: np.ndarray, caption: str) -> np.ndarray:
    """``rgb`` grey and dimmed, with ``caption`` on a dark band: plainly not live any more."""
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    faded = cv2.cvtColor((gray * 0.45 + 70).astype(np.uint8), cv2.COLOR_GRAY2RGB)
    band = min(34, faded.shape[0])
    faded[:band] = 30
    cv2.putText(
        faded,
        caption[:80],
        (10, min(23, band - 4)),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.55,
        (255, 200, 120),
        1,
        cv2.LINE_AA,
    )
    return faded


def display_bgr(bgr: np.ndarray, width: int = DISPLAY_WIDTH) -> np.ndarray:
    """A BGR frame scaled down to at most ``width`` pixels wide."""
    return np.ascontiguousarray(fit_width(bgr, width))


def display_rgb(bgr: np.ndarray, width: int = DISPLAY_WIDTH) -> np.ndarray:
    """A BGR frame scaled down to at most ``width`` pixels wide, as RGB for viser."""
    return cv2.cvtColor(display_bgr(bgr, width), cv2.COLOR_BGR2RGB)


class _Panel:
    def __init__(self, handle: viser.GuiImageHandle) -> None:
        self.handle = handle
        self.pending: deque[bytes | tuple[int, np.ndarray, tuple[int, int]]] = deque(maxlen=QUEUE_LENGTH)
        """Raw messages, or (stamp, BGR, published size) of frames handed over or scaled on arrival."""
        self.reported: set[str] = set()
        """Kinds of problem already logged (each once per panel)."""
        self.newest_bgr: np.ndarray | None = None
        """Newest frame (BGR, scaled when it was kept, else as handed over) not yet shown (the
        rate limit held it): converted for display only when it goes up."""
        self.newest_stamp_ns: int | None = None
        self.dropped = 0
        self.next_due = 0.0
        self.shown = 0
        self.stamp_ns: int | None = None
        self.error: str | None = None
        self.size: tuple[int, int] | None = None
        """(width, height) of the newest frame, as published."""
        self.last_rgb: np.ndarray | None = None
        """The image shown last (display size), to grey when it goes stale."""
        self.note: str | None = None
        """Why the panel shows a placeholder or a greyed image instead of a live one; None when live."""


class ImagePanels:
    """Named image panels fed from the bus; ``start()`` runs the encoder thread."""

    def __init__(
        self,
        handles: dict[PanelName, viser.GuiImageHandle],
        store: FrameStore,
        max_rate_hz: float = MAX_RATE_HZ,
    ) -> None:
        self._panels = {name: _Panel(handle) for name, handle in handles.items()}
        self._store = store
        self._held: int | None = None  # the frame the timeline shows, None: live
        self._period = 1.0 / max_rate_hz
        self._cond = threading.Condition()
        self._stopped = False
        self._thread = threading.Thread(target=self._run, name="viewer-images", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def offer(self, name: PanelName, raw: bytes) -> int | None:
        """Queue ``raw`` (a serialized ``sensor_msgs/msg/Image``) for the panel; returns its
        stamp (ns), None when it is refused."""
        panel = self._panels[name]
        try:
            stamp_ns, width, height = image_header(raw)
        except ImageEncodingError as err:  # not even a header: shown as the panel's error
            self._refuse(panel, "header", f"cannot read this image message: {err}")
            return None
        pending: bytes | tuple[int, np.ndarray, tuple[int, int]] = raw
        if width * height > MAX_PIXELS:
            self._refuse(
                panel,
                "size",
                f"image of {width}×{height} pixels is over the {MAX_PIXELS // 10**6} MP limit; "
                "publish a smaller one",
            )
            return None
        if width * height > KEEP_RAW_PIXELS:
            try:
                pending = (stamp_ns, display_bgr(decode_image(raw, writable=False)[1]), (width, height))
            except Exception as err:
                self._refuse(panel, type(err).__name__, f"cannot show this image: {err}")
                return None
        if name == "input":
            self._store.add_frame(stamp_ns)
        self._queue(panel, pending)
        return stamp_ns

    def offer_frame(
        self, name: PanelName, stamp_ns: int, bgr: np.ndarray, again: FrameAgain | None = None
    ) -> None:
        """Queue a frame this process has as an array (not to be changed after). With ``again``
        (its source reads it again) no JPEG is kept, and nothing is done with it unless it is
        the newest when the panel's next update comes due."""
        if name == "input":
            self._store.add_frame(stamp_ns, again)
        if again is None:
            self._queue(self._panels[name], (stamp_ns, bgr, (bgr.shape[1], bgr.shape[0])))
            return
        panel = self._panels[name]
        with self._cond:
            panel.error = None
            panel.newest_bgr, panel.newest_stamp_ns = bgr, stamp_ns
            panel.size = (bgr.shape[1], bgr.shape[0])
            self._cond.notify()

    def _queue(self, panel: _Panel, pending: bytes | tuple[int, np.ndarray, tuple[int, int]]) -> None:
        with self._cond:
            if len(panel.pending) == panel.pending.maxlen:
                panel.dropped += 1
            panel.pending.append(pending)
            self._cond.notify()

    def _refuse(self, panel: _Panel, kind: str, message: str) -> None:
        """Say on the panel why its newest image is not shown; log each kind of problem once."""
        with self._cond:
            first = kind not in panel.reported
            panel.reported.add(kind)
            changed = message != panel.error
            panel.error = message
        if first:
            log.warning("image panel: %s (logged once)", message)
        if changed:
            panel.handle.image = placeholder(message)

    def show_frame(self, frame: int | None) -> dict[PanelName, bool]:
        """Hold the panels on the stored ``frame`` (None: back to live); per panel, whether
        the frame's image was kept."""
        found: dict[PanelName, bool] = {}
        with self._cond:
            self._held = frame
        for name, panel in self._panels.items():
            if frame is None:
                found[name] = True
                with self._cond:
                    panel.next_due = 0.0  # the newest frame goes up at once
                    self._cond.notify()
                continue
            bgr = self._stored(name, frame)
            found[name] = bgr is not None
            if bgr is None:
                what = "input image" if name == "input" else "debug image"
                panel.handle.image = placeholder(f"no {what} kept for frame {frame}")
                continue
            panel.handle.image = display_rgb(bgr)
        return found

    def _stored(self, name: PanelName, frame: int) -> np.ndarray | None:
        """Frame ``frame``'s image for the panel: its JPEG decoded, or read again from the source."""
        jpeg = self._store.jpeg(name, frame)
        if jpeg is not None:
            decoded: np.ndarray | None = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
            return decoded
        again = self._store.again(frame) if name == "input" else None
        frame_again = again() if again is not None else None
        if frame_again is None or frame_again.stamp_ns != self._store.stamp(frame):
            return None
        return frame_again.image

    def dropped(self, name: PanelName) -> int:
        """Messages the worker could not keep up with (their frames are not in the store)."""
        with self._cond:
            return self._panels[name].dropped

    def shown(self, name: PanelName) -> tuple[int, int | None]:
        """(frames the panel has displayed, stamp of the newest one in ns)."""
        with self._cond:
            panel = self._panels[name]
            return panel.shown, panel.stamp_ns

    def error(self, name: PanelName) -> str | None:
        """Why the panel's newest image could not be shown (None when it could)."""
        with self._cond:
            return self._panels[name].error

    def size(self, name: PanelName) -> tuple[int, int] | None:
        """(width, height) of the newest frame the panel showed, as published."""
        with self._cond:
            return self._panels[name].size

    def note(self, name: PanelName) -> str | None:
        """What the panel says instead of a live image (a placeholder's text, a stale image's
        caption); None while it shows live images."""
        with self._cond:
            return self._panels[name].note

    def show_placeholder(self, name: PanelName, text: str) -> None:
        """Show ``text`` instead of an image (a new run: nothing from it yet)."""
        with self._cond:
            panel = self._panels[name]
            panel.pending.clear()
            panel.last_rgb, panel.note = None, text
        panel.handle.image = placeholder(text)

    def grey_out(self, name: PanelName, caption: str) -> None:
        """Show the panel's last image greyed and captioned (its producer is gone); the text
        alone when it never showed one. A newer image makes it live again."""
        with self._cond:
            panel = self._panels[name]
            last, panel.note = panel.last_rgb, caption
        if last is None:
            panel.handle.image = placeholder(caption)
            return
        panel.handle.image = stale_image(last, caption)

    def stop(self) -> None:
        with self._cond:
            self._stopped = True
            self._cond.notify()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def _next_job(
        self,
    ) -> tuple[PanelName, _Panel, bytes | tuple[int, np.ndarray, tuple[int, int]] | None] | None:
        """Wait for a queued message, or for a held-back newest image to come due (no message);
        None when stopped."""
        with self._cond:
            while not self._stopped:
                for name, panel in self._panels.items():
                    if panel.pending:
                        return name, panel, panel.pending.popleft()
                now = time.monotonic()
                held_back = [
                    (name, p)
                    for name, p in self._panels.items()
                    if p.newest_bgr is not None and self._held is None
                ]
                due = [(name, p) for name, p in held_back if p.next_due <= now]
                if due:
                    return due[0][0], due[0][1], None
                timeout = min((p.next_due for _, p in held_back), default=now + 3600.0) - now
                self._cond.wait(timeout=max(timeout, 0.0))
        return None

    def _run(self) -> None:
        while (job := self._next_job()) is not None:
            name, panel, raw = job
            if raw is not None and not self._take(name, panel, raw):
                continue
            with self._cond:
                bgr, now = panel.newest_bgr, time.monotonic()
                if bgr is None or self._held is not None or panel.next_due > now:
                    continue
                panel.newest_bgr = None
                panel.next_due = now + self._period
                stamp_ns = panel.newest_stamp_ns
            rgb = display_rgb(bgr)
            panel.handle.image = rgb
            with self._cond:
                panel.last_rgb, panel.note = rgb, None
                panel.shown += 1
                panel.stamp_ns = stamp_ns

    def _take(
        self, name: PanelName, panel: _Panel, raw: bytes | tuple[int, np.ndarray, tuple[int, int]]
    ) -> bool:
        """Decode and keep one message's frame; False if it is not an image we can show."""
        if isinstance(raw, tuple):  # handed over, or scaled on arrival
            stamp_ns, bgr, size = raw
            small = display_bgr(bgr)
        else:
            try:
                stamp_ns, bgr = decode_image(raw, writable=False)  # only read: no 1.4 MB copy
            except Exception as err:  # a bad message must not end the panel: show why instead
                self._refuse(panel, type(err).__name__, f"cannot show this image: {err}")
                return False
            small, size = display_bgr(bgr), (bgr.shape[1], bgr.shape[0])
        ok, jpeg = cv2.imencode(".jpg", small, (cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY))
        if ok:
            self._store.add(name, stamp_ns, jpeg.tobytes())
        with self._cond:
            panel.error = None
            panel.newest_bgr = small
            panel.newest_stamp_ns = stamp_ns
            panel.size = size
        return True
