# actionlint configuration for the workflow example of docs/ci.md (tests/test_ci_workflow.py).
self-hosted-runner:
  # The label of the runner with KITTI on disk.
  labels:
    - kitti
