"""Type stubs of the ``planedepth`` package."""

import os
from typing import Any, overload

import numpy as np
import numpy.typing as npt

__version__: str

class ModelError(Exception):
    """The model file is not a usable PlaneDepth export."""

class Prediction:
    """One frame's prediction at its input's size."""

    @property
    def depth(self) -> npt.NDArray[np.float32]:
        """Metric depth in metres, (H, W), 0 where invalid, NaN outside the band of fit="crop"."""
    @property
    def disparity(self) -> npt.NDArray[np.float32]:
        """Disparity in pixels of the input width, (H, W)."""
    @property
    def ground(self) -> npt.NDArray[np.float32]:
        """Ground probability in [0, 1], (H, W)."""
    @property
    def confidence(self) -> npt.NDArray[np.float32]:
        """Confidence in [0, 1], (H, W)."""
    @property
    def intrinsics(self) -> tuple[float, float, float, float]:
        """(fx, fy, cx, cy) in input pixels."""
    def ground_mask(self, threshold: float = 0.5) -> npt.NDArray[np.bool_]:
        """(H, W): ground probability above ``threshold``."""
    def points(self) -> npt.NDArray[np.float32]:
        """(N, 3) valid pixels back-projected, camera frame, metres."""

class Predictor:
    """An opened PlaneDepth model."""

    def __new__(
        cls, model: str | os.PathLike[str] | None = None, device: str = "cpu", threads: int = 0
    ) -> Predictor: ...
    @property
    def info(self) -> dict[str, Any]:
        """The model's metadata (sizes and plane set as numbers)."""
    @overload
    def predict(
        self,
        image: npt.NDArray[np.uint8],
        intrinsics: tuple[float, float, float, float] | None = None,
        post_process: str | None = None,
        fit: str = "squash",
        crop_y: float | None = None,
    ) -> Prediction: ...
    @overload
    def predict(
        self,
        image: list[npt.NDArray[np.uint8]],
        intrinsics: tuple[float, float, float, float] | None = None,
        post_process: str | None = None,
        fit: str = "squash",
        crop_y: float | None = None,
    ) -> list[Prediction]: ...
