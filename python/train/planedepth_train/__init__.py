"""PlaneDepth training, export and the synthetic KITTI-layout world.

Modules mirror planedepth-core's concepts with the same names: ``planes``, ``rectify``,
``mixture``, ``losses``, ``data``, ``models``, ``train``, ``export``, ``synth``.
"""

__version__ = "0.1.0"
