#!/usr/bin/env python3
"""A robot cell's loop around `orchestrate serve`: read a depth image, ask for a grasp, move.

    python3 examples/cell_loop.py --url http://127.0.0.1:8000 \
        --pose x,y,z,qx,qy,qz,qw capture_0.npy [capture_1.npy ...]

Each file stands for one capture of the sensor (float32 metres, 0 or NaN where it saw nothing;
.npy or .npz): replace `captures()` with your driver's frames or a ROS subscriber's. `--pose` is
T_world_camera (the camera's optical frame in the robot's base frame, from your hand-eye
calibration), so the answer's `grasp.world` is the TCP's target in the base frame. Each grasp
becomes three TCP targets, printed one JSON object per line: the pre-grasp `--approach-m` back
along the approach axis (the TCP's z), the grasp, and the lift straight up; replace `move()`
with your motion planner's call (MoveIt: one pose target each, with the TCP as end effector).
"""

import argparse
import json
import sys

import numpy as np

from grasp_client import plan


def captures(paths):
    """The sensor's depth images, one per file."""
    for path in paths:
        data = np.load(path)
        yield data[data.files[0]] if hasattr(data, "files") else data


def targets(world, approach_m, lift_m):
    """The TCP's pre-grasp, grasp and lift as geometry_msgs/Pose dicts in the base frame."""
    pose = world["pose"]
    at = np.array([pose["position"][k] for k in "xyz"])
    approach = np.array(world["approach_axis"])

    def posed(name, p):
        return {"target": name, "position": dict(zip("xyz", map(float, p))),
                "orientation": pose["orientation"]}

    return [posed("pregrasp", at - approach_m * approach), posed("grasp", at),
            posed("lift", at + [0.0, 0.0, lift_m])]


def move(target):
    """Sends one TCP target to the robot; here printed for the motion planner to take."""
    print(json.dumps(target), flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--url", default="http://127.0.0.1:8000")
    parser.add_argument("--pose", required=True, help="T_world_camera as x,y,z,qx,qy,qz,qw")
    parser.add_argument("--approach-m", type=float, default=0.10)
    parser.add_argument("--lift-m", type=float, default=0.10)
    parser.add_argument("depth", nargs="+")
    args = parser.parse_args()
    v = [float(x) for x in args.pose.split(",")]
    t_world_camera = {"position": v[:3], "quaternion_xyzw": v[3:]}
    for frame, depth in enumerate(captures(args.depth)):
        status, answer = plan(args.url, depth, t_world_camera=t_world_camera, frame=frame)
        if status != 200:
            sys.exit(f"the server refused capture {frame} ({status}): {answer['error']}")
        if answer["grasp"] is None:
            print(f"capture {frame}: no grasp ({answer['no_grasp']})", file=sys.stderr)
            continue
        for target in targets(answer["grasp"]["world"], args.approach_m, args.lift_m):
            move(target)


if __name__ == "__main__":
    main()
