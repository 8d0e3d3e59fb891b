"""A small PyTorch MLP saved as safetensors (writes torch_mlp.safetensors).

torch.manual_seed(0); nn.Sequential(Linear(3, 16), ReLU, Linear(16, 16), ReLU, Linear(16, 2)),
float32; x = torch.randn(5, 3) drawn after the model's initialisation; y = model(x).
The file holds the state_dict under PyTorch's names ("0.weight", "0.bias", "2.weight",
"2.bias", "4.weight", "4.bias"; Linear weights are [out, in]) plus "input" = x [5, 3] and
"output" = y [5, 2], all float32 and contiguous, and the metadata key "origin".

    target/venv-torch/bin/python nn/tests/data/make_torch_mlp.py   (from the repository root)
"""
import os

import safetensors
import torch
import torch.nn as nn
from safetensors.torch import save_file

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "torch_mlp.safetensors")


def main():
    torch.manual_seed(0)
    model = nn.Sequential(
        nn.Linear(3, 16), nn.ReLU(),
        nn.Linear(16, 16), nn.ReLU(),
        nn.Linear(16, 2),
    ).to(torch.float32)
    x = torch.randn(5, 3, dtype=torch.float32)
    with torch.no_grad():
        y = model(x)
    tensors = {k: v.detach().to(torch.float32).contiguous().clone()
               for k, v in model.state_dict().items()}
    tensors["input"] = x.contiguous()
    tensors["output"] = y.contiguous()
    version = torch.__version__.split("+")[0]
    meta = {"origin": f"written by PyTorch {version} via safetensors {safetensors.__version__}, "
                      "nn/tests/data/make_torch_mlp.py"}
    save_file(tensors, OUT, metadata=meta)
    print(f"wrote {OUT}")
    for k, v in tensors.items():
        print(f"  {k:10s} {list(v.shape)} {v.dtype}")
    print(f"  metadata {meta}")


if __name__ == "__main__":
    main()
