"""Synthetic KITTI-layout stereo world: procedural streets, exact ray-cast depth, 64-beam lidar.

Run ``python -m planedepth_train.synth --out DIR --drives N --frames M --seed S``; see
docs/synth.md for the layout, conventions and measured speed.
"""

from .config import SynthConfig, parse_args
from .world import Renderer, generate

__all__ = ["SynthConfig", "parse_args", "Renderer", "generate"]
