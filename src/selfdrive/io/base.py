"""The three kinds of adapter the run loop talks to, and bases that make them context managers.

The run loop only sees these protocols; it never learns whether frames come from a camera,
a file or the simulator, or whether commands go to a serial board or nowhere.
"""

from __future__ import annotations

from collections.abc import Iterator
from types import TracebackType
from typing import Any, Protocol, TypeVar, runtime_checkable

import numpy as np

from selfdrive.errors import SourceError
from selfdrive.types import Detection, Frame, Twist

_T = TypeVar("_T", bound="Closing")


@runtime_checkable
class FrameSource(Protocol):
    """Delivers frames in order. ``read()`` returns None at the end of the stream."""

    def read(self) -> Frame | None: ...

    def close(self) -> None: ...

    def __enter__(self) -> Any: ...

    def __exit__(self, *exc_info: object) -> None: ...


@runtime_checkable
class Chassis(Protocol):
    """Takes velocity commands. The robot keeps the last command until it gets another one."""

    def send(self, cmd: Twist) -> None: ...

    def close(self) -> None: ...

    def __enter__(self) -> Any: ...

    def __exit__(self, *exc_info: object) -> None: ...


@runtime_checkable
class ReportsTelemetry(Protocol):
    """An adapter that can report its latest feedback (for a chassis: battery, IMU, ...)."""

    def telemetry(self) -> dict[str, object]: ...


@runtime_checkable
class Detector(Protocol):
    """Finds signs and lights in one BGR uint8 image, in that image's pixel coordinates."""

    def detect(self, image: np.ndarray) -> tuple[Detection, ...]: ...


class Closing:
    """Mixin: ``with adapter:`` closes the adapter on exit. Subclasses implement ``close()``."""

    def close(self) -> None:  # pragma: no cover - always overridden
        raise NotImplementedError

    def __enter__(self: _T) -> _T:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class SourceBase(Closing):
    """Base for frame sources: a context manager that also iterates its frames."""

    def read(self) -> Frame | None:  # pragma: no cover - always overridden
        raise NotImplementedError

    def __iter__(self) -> Iterator[Frame]:
        while (frame := self.read()) is not None:
            yield frame


class ChassisBase(Closing):
    """Base for chassis adapters: a context manager with empty telemetry."""

    def send(self, cmd: Twist) -> None:  # pragma: no cover - always overridden
        raise NotImplementedError

    def telemetry(self) -> dict[str, object]:
        return {}


def check_frame_image(
    image: object,
    origin: str,
    expect_size: tuple[int, int] | None = None,
) -> np.ndarray:
    """Return ``image`` if it is an HxWx3 uint8 array (and ``expect_size`` = (w, h) px when given).

    ``origin`` names the frame in the error message, for example ``"frame 3 of 'clip.mp4'"``.
    Raises SourceError for anything else: a frame of the wrong size or channel count is bad input,
    and is never silently converted.
    """
    if not isinstance(image, np.ndarray):
        raise SourceError(f"The {origin} is not an image array; check the source.")
    if image.ndim != 3 or image.shape[2] != 3:
        channels = 1 if image.ndim == 2 else (image.shape[2] if image.ndim == 3 else "?")
        raise SourceError(
            f"The {origin} has {channels} channel(s) (shape {tuple(image.shape)}); selfdrive "
            "needs 3-channel BGR images, so convert it to colour."
        )
    if image.dtype != np.uint8:
        raise SourceError(
            f"The {origin} has pixel type {image.dtype}; selfdrive needs 8-bit (uint8) images, "
            "so convert it to 8 bits per channel."
        )
    if expect_size is not None:
        width_px, height_px = int(image.shape[1]), int(image.shape[0])
        if (width_px, height_px) != tuple(expect_size):
            raise SourceError(
                f"The {origin} is {width_px}x{height_px} px but {expect_size[0]}x{expect_size[1]}"
                " px was expected; resize the source or change the expected size."
            )
    return image
