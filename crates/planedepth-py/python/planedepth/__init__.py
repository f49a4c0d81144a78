"""PlaneDepth (CVPR 2023) in Python: metric depth, a ground probability and a confidence map
from RGB frames, through the Rust ``planedepth`` library and ONNX Runtime.

    import numpy as np, planedepth
    p = planedepth.Predictor()                      # the bundled model, on the CPU
    pred = p.predict(np.asarray(image_rgb_uint8))   # H x W x 3 uint8
    pred.depth, pred.ground_mask(), pred.points()

ONNX Runtime is the ``onnxruntime`` package of the running Python (its ``libonnxruntime``
is loaded by the extension), unless ``ORT_DYLIB_PATH`` names another library.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

from ._planedepth import ModelError, Prediction, __version__
from ._planedepth import Predictor as _Predictor

__all__ = ["ModelError", "Prediction", "Predictor", "__version__"]


def _onnxruntime_library() -> str | None:
    """The ``libonnxruntime`` shared library of the installed ``onnxruntime`` package."""
    if os.environ.get("ORT_DYLIB_PATH"):
        return None
    spec = importlib.util.find_spec("onnxruntime")
    if spec is None or not spec.submodule_search_locations:
        return None
    for location in spec.submodule_search_locations:
        capi = Path(location) / "capi"
        found = sorted(
            p
            for p in capi.glob("*onnxruntime*")
            if p.is_file()
            and "providers" not in p.name
            and (p.name.startswith("libonnxruntime.so") or p.name.endswith(".dylib") or p.name == "onnxruntime.dll")
        )
        if found:
            return str(found[-1])
    return None


class Predictor(_Predictor):
    """An opened PlaneDepth model.

    ``Predictor(model=None, device="cpu", threads=0)``: ``model`` is an exported ``.onnx``
    (None: the bundled model), ``threads`` ONNX Runtime's intra-op threads (0: all cores).
    Raises ``FileNotFoundError`` for a missing model and ``planedepth.ModelError`` for a file
    that is not a PlaneDepth export.
    """

    def __new__(cls, model: str | os.PathLike[str] | None = None, device: str = "cpu", threads: int = 0) -> Predictor:
        path = None if model is None else Path(model)
        return super().__new__(cls, path, device, threads, _onnxruntime_library())
