"""tests/peg.rs: a dataset folder of the build stage in gqcnn's layout, as NumPy reads it:
1000 datapoints per file, the fields' shapes and dtypes, labels in {0, 1}, depths and poses in
range, disjoint image-wise splits covering every datapoint. Usage: dexnet_dataset.py DIR."""
import glob
import json
import sys

import numpy as np

d = sys.argv[1]
config = json.load(open(d + "/config.json"))
n = config["num_datapoints"]


def field(name):
    files = sorted(glob.glob(d + "/tensors/" + name + "_*.npz"))
    assert files and files[0].endswith("_00000.npz"), (name, files)
    arrays = [np.load(f)["arr_0"] for f in files]
    assert all(len(a) == 1000 for a in arrays[:-1]), name
    return np.concatenate(arrays)


ims = field("depth_ims_tf_table")
poses = field("hand_poses")
labels = field("grasp_labels")
assert ims.shape == (n, 32, 32, 1) and ims.dtype == np.float32, (ims.shape, ims.dtype)
assert poses.shape == (n, 7) and poses.dtype == np.float32
assert labels.shape == (n,) and set(np.unique(labels)) <= {0.0, 1.0}
assert 0.5 < ims.min() and ims.max() < 1.0 and np.all(poses[:, 2] > 0.5)
train = np.load(d + "/splits/image_wise/train_indices.npz")["arr_0"]
val = np.load(d + "/splits/image_wise/val_indices.npz")["arr_0"]
assert len(np.intersect1d(train, val)) == 0 and len(train) + len(val) == n
print(n)
