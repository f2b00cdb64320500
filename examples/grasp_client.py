#!/usr/bin/env python3
"""Ask `orchestrate serve` for a grasp on a depth image, as a robot cell would.

    python3 examples/grasp_client.py --url http://127.0.0.1:8000 --depth frame.npy \
        [--mask mask.png] [--intrinsics fx,fy,cx,cy,width,height] [--pose x,y,z,qx,qy,qz,qw]

The depth image is a float32 array in metres (.npy or .npz, as `np.save` writes it) or a
16-bit PNG in millimetres; the mask (optional) marks the part's pixels non-zero. Without
--intrinsics the server's camera is used (the experiment it serves). Prints the answer:
`grasp.pose` is T_camera_tcp (ROS's geometry_msgs/Pose fields), `grasp.world` T_world_tcp
when the pose was given; `grasp` is null and `no_grasp` says why when the image has none.

Needs numpy only for `plan()` on arrays; the request itself is the standard library's.
"""

import argparse
import base64
import io
import json
import sys
import urllib.error
import urllib.request


def image_field(path):
    """The request's image object for a file: {"npy" | "npz" | "png": base64}."""
    kind = path.rsplit(".", 1)[-1].lower()
    if kind not in ("npy", "npz", "png"):
        raise SystemExit(f"{path}: expected a .npy, .npz or .png file")
    with open(path, "rb") as f:
        return {kind: base64.b64encode(f.read()).decode("ascii")}


def array_field(array):
    """The request's image object for a NumPy array (depth float32 metres, or a mask)."""
    import numpy as np

    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(array))
    return {"npy": base64.b64encode(buffer.getvalue()).decode("ascii")}


def post(url, request, timeout=120.0):
    """POSTs `request` to `url`/grasp; returns (HTTP status, answer or error as a dict)."""
    body = json.dumps(request).encode("utf-8")
    req = urllib.request.Request(
        url.rstrip("/") + "/grasp",
        data=body,
        headers={"Content-Type": "application/json"},
        method="POST",
    )
    try:
        with urllib.request.urlopen(req, timeout=timeout) as response:
            return response.status, json.load(response)
    except urllib.error.HTTPError as e:
        return e.code, json.load(e)


def plan(url, depth, mask=None, intrinsics=None, t_world_camera=None, frame=0):
    """The server's answer for a depth array (metres) and optional mask array."""
    request = {"depth": array_field(depth), "frame": frame}
    if mask is not None:
        request["mask"] = array_field(mask.astype("uint8"))
    if intrinsics is not None:
        request["intrinsics"] = intrinsics
    if t_world_camera is not None:
        request["t_world_camera"] = t_world_camera
    return post(url, request)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--url", default="http://127.0.0.1:8000")
    parser.add_argument("--depth", required=True)
    parser.add_argument("--mask")
    parser.add_argument("--intrinsics", help="fx,fy,cx,cy,width,height")
    parser.add_argument("--pose", help="T_world_camera as x,y,z,qx,qy,qz,qw")
    parser.add_argument("--frame", type=int, default=0, help="seeds the search")
    args = parser.parse_args()
    request = {"depth": image_field(args.depth), "frame": args.frame}
    if args.mask:
        request["mask"] = image_field(args.mask)
    if args.intrinsics:
        fx, fy, cx, cy, w, h = (float(v) for v in args.intrinsics.split(","))
        request["intrinsics"] = {
            "fx": fx, "fy": fy, "cx": cx, "cy": cy, "width": int(w), "height": int(h),
        }
    if args.pose:
        v = [float(x) for x in args.pose.split(",")]
        request["t_world_camera"] = {"position": v[:3], "quaternion_xyzw": v[3:]}
    status, answer = post(args.url, request)
    json.dump(answer, sys.stdout, indent=2)
    print()
    if status != 200:
        sys.exit(f"the server refused the request ({status}): {answer.get('error')}")
    if answer["grasp"] is None:
        sys.exit(f"no grasp: {answer['no_grasp']}")


if __name__ == "__main__":
    main()
