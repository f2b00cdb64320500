"""tests/numpy.rs: NumPy reads the .npz files we write with the right names, shapes, dtypes
and values. Usage: npz.py DIR (with depth.npz and mask.npz in it)."""
import sys

import numpy as np

d = np.load(sys.argv[1] + "/depth.npz")
assert d.files == ["arr_0"], d.files
a = d["arr_0"]
assert a.shape == (480, 640) and a.dtype == np.float32, (a.shape, a.dtype)
assert abs(a[3, 639] - (0.5 + 639e-4)) < 1e-6
m = np.load(sys.argv[1] + "/mask.npz")["arr_0"]
assert m.shape == (2, 2, 1) and m.dtype == np.uint8 and m[1, 1, 0] == 3
print("ok")
