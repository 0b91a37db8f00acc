"""Warp kernels of the linalg family."""
