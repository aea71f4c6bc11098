"""Keep LeRobot's torchcodec fallback notice out of our commands' output.

Where torchcodec is installed but FFmpeg's shared libraries are not (the CPU install here),
every ``LeRobotDataset`` opened without ``video_backend`` and every ``DatasetConfig`` calls
``lerobot.utils.import_utils.get_safe_default_video_backend``, which logs torchcodec's
~200-line load traceback (one per FFmpeg version it tried) as a WARNING and falls back to
PyAV. Our datasets hold no videos and PyAV decodes the ones that do, so the notice is noise.
:func:`quiet_torchcodec_fallback` drops exactly that record (one DEBUG line of ours in its
place); every other LeRobot warning and every real error still shows, and a video that PyAV
cannot decode still raises where it is read.
"""

from __future__ import annotations

import logging

#: The logger LeRobot's fallback notice is written to, and the sentence that identifies it.
SOURCE_LOGGER = "lerobot.utils.import_utils"
FALLBACK_MARK = "'torchcodec' is installed but cannot be loaded"


class _TorchcodecFallbackFilter(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        if FALLBACK_MARK not in record.getMessage():
            return True
        logging.getLogger("lerobot_particle").debug("torchcodec cannot load (no FFmpeg libraries); LeRobot uses PyAV")
        return False


_FILTER = _TorchcodecFallbackFilter()


def quiet_torchcodec_fallback() -> None:
    """Install the filter on LeRobot's ``import_utils`` logger (idempotent; imports nothing heavy)."""
    logger = logging.getLogger(SOURCE_LOGGER)
    if _FILTER not in logger.filters:
        logger.addFilter(_FILTER)
