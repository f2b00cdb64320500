"""GQCNN-2.0 in PyTorch eager, the reference side of `cargo bench --bench model`.

usage: gqcnn_pytorch.py train|infer BATCH STEPS
Prints one JSON line: the median seconds per step and samples per second, after 3 warm-up steps.
The network is the one in src/model/ (same layers, TensorFlow's LRN through PyTorch's, whose
alpha is divided by the window size), trained the same way: SGD, momentum 0.9, weight decay
0.0005, softmax cross-entropy.
"""
import json
import statistics
import sys
import time

import torch
import torch.nn.functional as F
from torch import nn


class Gqcnn(nn.Module):
    def __init__(self, filters=64, fc=1024, pose=16):
        super().__init__()
        self.conv1_1 = nn.Conv2d(1, filters, 7, padding=3)
        self.conv1_2 = nn.Conv2d(filters, filters, 5, padding=2)
        self.conv2_1 = nn.Conv2d(filters, filters, 3, padding=1)
        self.conv2_2 = nn.Conv2d(filters, filters, 3, padding=1)
        self.fc3 = nn.Linear(filters * 8 * 8, fc)
        self.pc1 = nn.Linear(1, pose)
        self.fc4_image = nn.Linear(fc, fc, bias=False)
        self.fc4_pose = nn.Linear(pose, fc)
        self.fc5 = nn.Linear(fc, 2)

    @staticmethod
    def lrn(x):
        return F.local_response_norm(x, size=5, alpha=2e-5 * 5, beta=0.75, k=1.0)

    def forward(self, image, depth):
        x = F.relu(self.conv1_1(image))
        x = F.max_pool2d(self.lrn(F.relu(self.conv1_2(x))), 2, 2, ceil_mode=True)
        x = F.relu(self.conv2_1(x))
        x = F.max_pool2d(self.lrn(F.relu(self.conv2_2(x))), 2, 2, ceil_mode=True)
        x = F.relu(self.fc3(x.flatten(1)))
        p = F.relu(self.pc1(depth))
        x = F.relu(self.fc4_image(x) + self.fc4_pose(p))
        return self.fc5(x)


def main():
    mode, batch, steps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    torch.manual_seed(0)
    net = Gqcnn()
    images = torch.rand(batch, 1, 32, 32)
    depths = torch.rand(batch, 1)
    labels = torch.randint(0, 2, (batch,))
    opt = torch.optim.SGD(net.parameters(), lr=0.01, momentum=0.9, weight_decay=0.0005)

    def step():
        if mode == "train":
            opt.zero_grad()
            loss = F.cross_entropy(net(images, depths), labels)
            loss.backward()
            opt.step()
        else:
            with torch.no_grad():
                net(images, depths).softmax(1)[:, 1]

    for _ in range(3):
        step()
    times = []
    for _ in range(steps):
        start = time.perf_counter()
        step()
        times.append(time.perf_counter() - start)
    median = statistics.median(times)
    print(json.dumps({"seconds_per_step": median, "samples_per_s": batch / median,
                      "threads": torch.get_num_threads()}))


if __name__ == "__main__":
    main()
