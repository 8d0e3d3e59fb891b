//! nn's encoder blocks against PyTorch's `nn.TransformerEncoderLayer` with the same weights
//! (post-LN, PyTorch's default, and pre-LN; no mask, causal, key padding), in f64: the output
//! and the gradient of Σ output ⊙ cotangent with respect to the input. The reference values
//! are in tests/data/encoder_block_torch.json, made by make_encoder_block_reference.py there.

use autograd::{Graph, Param, Tensor};
use nn::{Activation, AttentionMask, BlockConfig, EncoderBlock, Linear};
use rand::SeedableRng;
use serde_json::Value;

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// PyTorch's `[out, in]` weight rows as our `[in, out]` weight.
fn transposed(w: &[f64], rows: usize, cols: usize) -> Tensor<f64> {
    Tensor::from_fn([cols, rows], |e| w[(e % rows) * cols + e / rows])
}

fn set_linear(lin: &mut Linear<f64>, w: &[f64], b: &[f64]) {
    let (d_in, d_out) = (lin.d_in(), lin.d_out());
    lin.weight = Param::new(transposed(w, d_out, d_in));
    lin.bias = Some(Param::new(Tensor::from_vec([d_out], b.to_vec())));
}

#[test]
fn encoder_blocks_match_pytorch() {
    let reference: Value =
        serde_json::from_str(include_str!("data/encoder_block_torch.json")).unwrap();
    let shape: Vec<usize> = reference["shape"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as usize)
        .collect();
    let (b, t, d) = (shape[0], shape[1], shape[2]);
    let heads = reference["heads"].as_u64().unwrap() as usize;
    let ff = reference["ff"].as_u64().unwrap() as usize;
    let cases = reference["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 6);
    for case in cases {
        let norm_first = case["norm_first"].as_bool().unwrap();
        let mask_kind = case["mask"].as_str().unwrap();
        let cfg = BlockConfig {
            dropout: 0.0,
            activation: Activation::Relu,
            norm_first,
            ..BlockConfig::new(d, heads, ff)
        };
        let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(0);
        let mut block = EncoderBlock::<f64>::new(&cfg, &mut rng);
        let sd = &case["state_dict"];
        let p = |k: &str| floats(&sd[k]);
        let (in_w, in_b) = (p("self_attn.in_proj_weight"), p("self_attn.in_proj_bias"));
        // in_proj stacks the q, k, v weights as rows: [3d, d]
        let attn = &mut block.attn;
        for (i, lin) in [&mut attn.q, &mut attn.k, &mut attn.v]
            .into_iter()
            .enumerate()
        {
            set_linear(
                lin,
                &in_w[i * d * d..(i + 1) * d * d],
                &in_b[i * d..(i + 1) * d],
            );
        }
        set_linear(
            &mut attn.o,
            &p("self_attn.out_proj.weight"),
            &p("self_attn.out_proj.bias"),
        );
        set_linear(&mut block.ff1, &p("linear1.weight"), &p("linear1.bias"));
        set_linear(&mut block.ff2, &p("linear2.weight"), &p("linear2.bias"));
        for (ln, name) in [(&mut block.ln1, "norm1"), (&mut block.ln2, "norm2")] {
            ln.gamma = Param::new(Tensor::from_vec([d], p(&format!("{name}.weight"))));
            ln.beta = Param::new(Tensor::from_vec([d], p(&format!("{name}.bias"))));
        }
        let padding: Vec<bool> = case["key_padding"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_bool().unwrap())
            .collect();
        let mask = match mask_kind {
            "none" => AttentionMask::none(),
            "causal" => AttentionMask::causal(),
            "key_padding" => AttentionMask {
                causal: false,
                key_padding: Some(&padding),
            },
            other => panic!("unknown mask {other}"),
        };
        let mut g = Graph::new();
        let x = g.input(Tensor::from_vec([b, t, d], floats(&case["x"])));
        let y = block.forward(&mut g, x, mask, None);
        let label = format!("norm_first={norm_first}, mask={mask_kind}");
        for (i, (a, e)) in g.data(y).iter().zip(floats(&case["y"])).enumerate() {
            assert!((a - e).abs() < 1e-10, "{label}: y[{i}] = {a}, PyTorch {e}");
        }
        let cot = g.constant(Tensor::from_vec([b, t, d], floats(&case["cotangent"])));
        let prod = g.mul(y, cot);
        let loss = g.sum(prod);
        let grads = g.backward(loss);
        let dx = grads.of_input(x).unwrap();
        for (i, (a, e)) in dx.data().iter().zip(floats(&case["dx"])).enumerate() {
            assert!((a - e).abs() < 1e-10, "{label}: dx[{i}] = {a}, PyTorch {e}");
        }
    }
}
