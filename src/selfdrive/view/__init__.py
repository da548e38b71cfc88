"""Browser pages: the live view of a run and the colour calibration page (standard library only)."""

from selfdrive.view.base import TOKEN_HEADER, is_loopback, parse_view_address
from selfdrive.view.calibration import CalibrationServer
from selfdrive.view.server import ViewServer, mask_picture

__all__ = [
    "TOKEN_HEADER",
    "CalibrationServer",
    "ViewServer",
    "is_loopback",
    "mask_picture",
    "parse_view_address",
]
