"""Input sources behind one small interface, and the one front that picks the right one."""

from ._base import FrameSource, PassthroughTopic, SourceItem, SourceKind
from ._open import open_source

__all__ = ["FrameSource", "PassthroughTopic", "SourceItem", "SourceKind", "open_source"]
