"""Load a .safetensors file with PyTorch and print what it holds.

    target/venv-torch/bin/python nn/tests/data/check_delayrl_safetensors.py FILE.safetensors

Prints each tensor's name, shape and dtype (sorted by name), then the
file's metadata, and exits 0.  A file that safetensors.torch cannot load raises, so the exit
code is non-zero.  Used to show that the files delayrl writes load in PyTorch.
"""
import sys

import torch
from safetensors import safe_open
from safetensors.torch import load_file


def main(argv):
    if len(argv) != 2:
        print(f"usage: {argv[0]} FILE.safetensors", file=sys.stderr)
        return 2
    path = argv[1]
    tensors = load_file(path)
    with safe_open(path, framework="pt") as f:
        meta = f.metadata()
    print(f"{path}: {len(tensors)} tensors (torch {torch.__version__})")
    for name in sorted(tensors):
        t = tensors[name]
        print(f"  {name}\tshape={list(t.shape)}\tdtype={t.dtype}")
    print(f"metadata: {meta}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
