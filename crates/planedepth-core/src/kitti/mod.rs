//! KITTI readers (to be written)
