"""Make reference cases for `roadtest policy check`: inputs a model's own framework ran,
and the action it computed, as numpy .npy files.

    roadtest policy check MODEL.onnx --save-inputs obs/        # real observations
    python -m venv .venv && .venv/bin/pip install numpy onnxruntime   # (or torch)
    .venv/bin/python policies/examples/reference_cases.py MODEL.onnx obs/ cases/ --rows 2
    roadtest policy check MODEL.onnx --case rgb=cases/rgb.npy ... --expect action=cases/action.npy

The expected action comes from PyTorch when `--torch MODULE:FACTORY` names a function
returning your `nn.Module` (its forward taking the inputs in the model's input order),
else from Python's onnxruntime running the .onnx file. The committed cases in
`policies/examples/tiny_cases/` were made with onnxruntime 1.31.1 (PyTorch's Linux wheel
from PyPI brings gigabytes of CUDA libraries this machine has no use for):

    .venv/bin/python policies/examples/reference_cases.py policies/examples/tiny.onnx \
        /tmp/tiny_obs policies/examples/tiny_cases --rows 2
"""

import argparse
import importlib
import json
import os

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("model", help="the .onnx file")
    ap.add_argument("inputs", help="folder of NAME.npy written by --save-inputs")
    ap.add_argument("out", help="folder to write NAME.npy and action.npy into")
    ap.add_argument("--rows", type=int, default=2, help="observations to keep (the batch B)")
    ap.add_argument("--torch", help="MODULE:FACTORY returning the nn.Module to run instead")
    args = ap.parse_args()

    import onnxruntime as ort

    session = ort.InferenceSession(args.model, providers=["CPUExecutionProvider"])
    names = [i.name for i in session.get_inputs()]
    feeds = {}
    for name in names:
        array = np.load(os.path.join(args.inputs, f"{name}.npy"))
        feeds[name] = np.ascontiguousarray(array[: args.rows], dtype=np.float32)

    if args.torch:
        import torch

        module_name, factory = args.torch.split(":")
        model = getattr(importlib.import_module(module_name), factory)().eval()
        with torch.no_grad():
            action = model(*[torch.from_numpy(feeds[n]) for n in names]).numpy()
        made_by = f"torch {torch.__version__} ({args.torch})"
    else:
        (action,) = session.run(["action"], feeds)
        made_by = f"onnxruntime {ort.__version__}"

    os.makedirs(args.out, exist_ok=True)
    for name, array in feeds.items():
        np.save(os.path.join(args.out, f"{name}.npy"), array)
    np.save(os.path.join(args.out, "action.npy"), np.asarray(action, dtype=np.float32))
    with open(os.path.join(args.out, "made_by.json"), "w") as f:
        json.dump({"model": os.path.basename(args.model), "rows": args.rows, "expected_by": made_by}, f, indent=1)
        f.write("\n")
    print(f"wrote {len(feeds)} inputs and action.npy {action.shape} to {args.out} ({made_by})")


if __name__ == "__main__":
    main()
