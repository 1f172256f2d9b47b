"""The two image panels: newest raw message in, a scaled JPEG out at a bounded rate.

Bus callbacks only store the newest serialized message (``offer``); one worker thread decodes,
scales and hands the image to viser, which JPEG-encodes it on that same thread. What a callback
keeps is bounded: an image over ``MAX_PIXELS`` is dropped (logged once per panel), one over
``KEEP_RAW_PIXELS`` is scaled down on arrival, so a student showing 8000×8000 frames costs a
display-sized image here, not 192 MB per message. Viser keeps
only the newest value of an image for each tab, so a slow browser skips frames instead of
queueing them, and nothing here can hold up a publisher.
"""

from __future__ import annotations

import logging
import textwrap
import threading
import time

import cv2
import numpy as np
import viser

from ..bus.images import decode_image, image_header

log = logging.getLogger(__name__)

MAX_RATE_HZ = 15.0
"""Most updates per second of each panel."""
DISPLAY_WIDTH = 640
"""Images wider than this are scaled down to it for display."""
JPEG_QUALITY = 75
MAX_PIXELS = 4096 * 4096
"""Larger images are not shown (the panel says why)."""
KEEP_RAW_PIXELS = 1920 * 1080
"""Larger images are decoded and scaled to the display width as they arrive, not kept whole."""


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


def display_rgb(bgr: np.ndarray, width: int = DISPLAY_WIDTH) -> np.ndarray:
    """A BGR frame scaled down to at most ``width`` pixels wide, as RGB for viser."""
    height, current = bgr.shape[:2]
    if current > width:
        bgr = cv2.resize(bgr, (width, max(1, round(height * width / current))), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


class _Panel:
    def __init__(self, handle: viser.GuiImageHandle) -> None:
        self.handle = handle
        self.pending: bytes | np.ndarray | None = None
        """The newest message not shown yet: raw CDR, or (a large one) a display-sized RGB image
        with its stamp and size in ``pending_meta``."""
        self.pending_meta: tuple[int, tuple[int, int]] | None = None
        self.reported: set[str] = set()
        """Kinds of problem already logged for this panel (each is logged once)."""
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

    def __init__(self, handles: dict[str, viser.GuiImageHandle], max_rate_hz: float = MAX_RATE_HZ) -> None:
        self._panels = {name: _Panel(handle) for name, handle in handles.items()}
        self._period = 1.0 / max_rate_hz
        self._cond = threading.Condition()
        self._stopped = False
        self._thread = threading.Thread(target=self._run, name="viewer-images", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def offer(self, name: str, raw: bytes) -> int | None:
        """Keep ``raw`` (a serialized ``sensor_msgs/msg/Image``) as the panel's newest frame;
        returns its stamp (ns), None when it is refused."""
        panel = self._panels[name]
        try:
            stamp_ns, width, height = image_header(raw)
        except Exception as err:  # not even a header: shown as the panel's error
            self._refuse(panel, "header", f"cannot read this image message: {err}")
            return None
        pending: bytes | np.ndarray = raw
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
                pending = display_rgb(decode_image(raw)[1])
            except Exception as err:
                self._refuse(panel, type(err).__name__, f"cannot show this image: {err}")
                return None
        with self._cond:
            panel.pending = pending
            panel.pending_meta = (stamp_ns, (width, height)) if isinstance(pending, np.ndarray) else None
            self._cond.notify()
        return stamp_ns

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

    def shown(self, name: str) -> tuple[int, int | None]:
        """(frames the panel has displayed, stamp of the newest one in ns)."""
        with self._cond:
            panel = self._panels[name]
            return panel.shown, panel.stamp_ns

    def error(self, name: str) -> str | None:
        """Why the panel's newest image could not be shown (None when it could)."""
        with self._cond:
            return self._panels[name].error

    def size(self, name: str) -> tuple[int, int] | None:
        """(width, height) of the newest frame the panel showed, as published."""
        with self._cond:
            return self._panels[name].size

    def note(self, name: str) -> str | None:
        """What the panel says instead of a live image (a placeholder's text, a stale image's
        caption); None while it shows live images."""
        with self._cond:
            return self._panels[name].note

    def show_placeholder(self, name: str, text: str) -> None:
        """Show ``text`` instead of an image (a new run: nothing from it yet)."""
        with self._cond:
            panel = self._panels[name]
            panel.pending, panel.last_rgb, panel.note = None, None, text
        panel.handle.image = placeholder(text)

    def grey_out(self, name: str, caption: str) -> None:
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

    def _next_job(self) -> tuple[_Panel, bytes | np.ndarray, tuple[int, tuple[int, int]] | None] | None:
        """Wait for a panel with a pending frame whose rate limit allows it; None when stopped."""
        with self._cond:
            while not self._stopped:
                now = time.monotonic()
                waiting = [p for p in self._panels.values() if p.pending is not None]
                due = [p for p in waiting if p.next_due <= now]
                if due:
                    panel = min(due, key=lambda p: p.next_due)
                    raw, panel.pending = panel.pending, None
                    meta, panel.pending_meta = panel.pending_meta, None
                    panel.next_due = now + self._period
                    assert raw is not None
                    return panel, raw, meta
                timeout = min((p.next_due for p in waiting), default=now + 3600.0) - now
                self._cond.wait(timeout=timeout)
        return None

    def _run(self) -> None:
        while (job := self._next_job()) is not None:
            panel, raw, meta = job
            if isinstance(raw, np.ndarray):  # scaled on arrival
                assert meta is not None
                stamp_ns, size = meta
                rgb = raw
            else:
                try:
                    stamp_ns, bgr = decode_image(raw)
                except Exception as err:  # a bad message must not end the panel: show why instead
                    self._refuse(panel, type(err).__name__, f"cannot show this image: {err}")
                    continue
                size, rgb = (bgr.shape[1], bgr.shape[0]), display_rgb(bgr)
            panel.error = None
            panel.handle.image = rgb
            with self._cond:
                panel.last_rgb, panel.note = rgb, None
                panel.shown += 1
                panel.stamp_ns = stamp_ns
                panel.size = size
