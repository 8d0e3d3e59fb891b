"""PyTorch reference values for nn's encoder blocks (writes encoder_block_torch.json).

nn.TransformerEncoderLayer(d_model=8, nhead=2, dim_feedforward=12, dropout=0, ReLU,
batch_first=True), post-LN (norm_first=False, PyTorch's default) and pre-LN, in float64.
Each case records the layer's weights, the input x [2, 3, 8], an optional mask, the output
and the gradient of sum(output * cotangent) with respect to x.

    /work/.venv-baselines/bin/python make_encoder_block_reference.py   (torch 2.15.0)
"""
import json

import torch
import torch.nn as nn

torch.manual_seed(20261214)
torch.set_default_dtype(torch.float64)
B, T, D, H, FF = 2, 3, 8, 2, 12


def case(norm_first, mask_kind):
    layer = nn.TransformerEncoderLayer(D, H, FF, dropout=0.0, activation="relu",
                                       batch_first=True, norm_first=norm_first)
    with torch.no_grad():  # non-trivial LayerNorm parameters
        for ln in (layer.norm1, layer.norm2):
            ln.weight.uniform_(0.5, 1.5)
            ln.bias.uniform_(-0.5, 0.5)
    layer.eval()
    x = torch.randn(B, T, D, requires_grad=True)
    kwargs = {}
    if mask_kind == "causal":
        kwargs["src_mask"] = torch.triu(torch.ones(T, T, dtype=torch.bool), diagonal=1)
        kwargs["is_causal"] = True
    elif mask_kind == "key_padding":
        kwargs["src_key_padding_mask"] = torch.tensor([[False, False, True], [False, True, False]])
    y = layer(x, **kwargs)
    cot = torch.randn_like(y)
    (y * cot).sum().backward()
    sd = {k: v.detach().flatten().tolist() for k, v in layer.state_dict().items()}
    return {
        "norm_first": norm_first,
        "mask": mask_kind,
        "key_padding": kwargs.get("src_key_padding_mask", torch.zeros(0)).flatten().tolist(),
        "state_dict": sd,
        "x": x.detach().flatten().tolist(),
        "y": y.detach().flatten().tolist(),
        "cotangent": cot.flatten().tolist(),
        "dx": x.grad.flatten().tolist(),
    }


cases = [case(nf, m) for nf in (False, True) for m in ("none", "causal", "key_padding")]
out = {"torch": torch.__version__, "shape": [B, T, D], "heads": H, "ff": FF, "cases": cases}
with open("encoder_block_torch.json", "w") as f:
    json.dump(out, f)
print("wrote", len(cases), "cases")
