"""Independent numpy reference of the KITTI ground-truth export and the Eigen evaluation
protocol (monodepth2 `export_gt_depth.py` / `evaluate_depth.py`, PlaneDepth
`evaluate_depth_HR.py`), written from the protocol description, plus a fake-KITTI writer."""
