"""The viewer: replay a saved individual with the shared kernel in recording mode, then
show it in the browser (viser), as one HTML file, or as a Rerun recording.

``mav.viewer.replay`` is the plain library the three outputs share; it imports ``mav.shared`` only
(never the evolver: the individual file is the only thing that passes between the two).
"""

from mav.viewer.replay import (
    EpochReplay,
    Replay,
    Source,
    choose_starts,
    open_source,
    quat_wxyz_from_frame,
)

__all__ = ["EpochReplay", "Replay", "Source", "choose_starts", "open_source", "quat_wxyz_from_frame"]
