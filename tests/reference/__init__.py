"""Independent references that the tests hold the code against, imported as `tests.reference`
(the repository root is on the import path: pytest.ini `pythonpath`, or `python -m` from it):

- `gt`, `protocol`, `ground`, `fake_kitti`: numpy reference of the KITTI ground-truth export
  and the Eigen evaluation protocol (monodepth2 `export_gt_depth.py` / `evaluate_depth.py`,
  PlaneDepth `evaluate_depth_HR.py`), written from the protocol description, plus a fake-KITTI
  writer;
- `stereo`: the direct per-plane form of the stereo training terms (paper Eq. 7);
- `toy_stereo`: a tiny KITTI-layout stereo set for the training tests.
"""
