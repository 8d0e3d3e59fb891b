//! `.safetensors` model files: delayrl's own round trip, and weights written by PyTorch.

use autograd::{Graph, Tensor};
use nn::tensor_file::tensor_from;
use nn::{
    MlpConfig, Module, NnError, TensorFile, load_module_safetensors, save_module_safetensors,
};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

fn data(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// nn/tests/data/torch_mlp.safetensors is a PyTorch `nn.Sequential` MLP's state_dict plus an
/// input and PyTorch's output (see tests/data/README.md). Mapped onto delayrl's `Mlp`
/// (PyTorch `k.weight` [out, in] → `layer{k/2}.weight` [in, out]), it gives PyTorch's
/// outputs.
#[test]
fn a_pytorch_mlp_loads_and_gives_pytorchs_outputs() {
    let path = data("torch_mlp.safetensors");
    let p = path.display().to_string();
    let torch = TensorFile::load(&path).unwrap();
    assert!(torch.meta("origin").unwrap().contains("PyTorch"));
    let mut ours = TensorFile::new();
    for (k, layer) in [(0, 0), (2, 1), (4, 2)] {
        let w: Tensor<f32> = tensor_from(&torch, &format!("{k}.weight"), &p).unwrap();
        let (out, inp) = (w.dims()[0], w.dims()[1]);
        let wt: Vec<f32> = (0..inp * out)
            .map(|i| w.data()[(i % out) * inp + i / out])
            .collect();
        ours.insert(
            &format!("layer{layer}.weight"),
            nn::RawTensor::f32(&[inp, out], &wt),
        );
        let b: Tensor<f32> = tensor_from(&torch, &format!("{k}.bias"), &p).unwrap();
        ours.insert(
            &format!("layer{layer}.bias"),
            nn::RawTensor::f32(b.dims(), b.data()),
        );
    }
    let mut mlp =
        MlpConfig::new(&[3, 16, 16, 2]).build::<f32>(&mut Xoshiro256PlusPlus::seed_from_u64(0));
    nn::load_module_from(&mut mlp, &ours, "mapped").unwrap();
    let x: Tensor<f32> = tensor_from(&torch, "input", &p).unwrap();
    let want: Tensor<f32> = tensor_from(&torch, "output", &p).unwrap();
    let mut g = Graph::new();
    let xv = g.constant(x);
    let y = mlp.forward(&mut g, xv);
    let got = g.value(y);
    assert_eq!(got.dims(), want.dims());
    for (a, b) in got.data().iter().zip(want.data()) {
        assert!(
            (a - b).abs() <= 1e-5 * (1.0 + b.abs()),
            "{a} vs PyTorch {b}"
        );
    }
}

#[test]
fn delayrl_models_round_trip_and_mismatches_are_named() {
    let dir = std::env::temp_dir().join(format!("nn-safetensors-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("mlp.safetensors");
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
    let a = MlpConfig::new(&[4, 8, 2])
        .layer_norm(true)
        .build::<f32>(&mut rng);
    save_module_safetensors(&a, &path, &[("config", "{\"sizes\":[4,8,2]}".into())]).unwrap();
    let mut b = MlpConfig::new(&[4, 8, 2])
        .layer_norm(true)
        .build::<f32>(&mut rng);
    let meta = load_module_safetensors(&mut b, &path).unwrap();
    assert_eq!(meta["format"], "delayrl-params");
    assert_eq!(meta["config"], "{\"sizes\":[4,8,2]}");
    for ((n1, p1), (_, p2)) in a.named_params().iter().zip(b.named_params()) {
        assert!(p1.value.data() == p2.value.data(), "{n1} differs");
    }
    // same model, same bytes
    let again = dir.join("again.safetensors");
    save_module_safetensors(&a, &again, &[("config", "{\"sizes\":[4,8,2]}".into())]).unwrap();
    assert!(std::fs::read(&path).unwrap() == std::fs::read(&again).unwrap());
    // a model of another shape: named, and the target is untouched
    let mut c = MlpConfig::new(&[4, 9, 2])
        .layer_norm(true)
        .build::<f32>(&mut rng);
    let before: Vec<Vec<f32>> = c
        .named_params()
        .iter()
        .map(|(_, p)| p.value.data().to_vec())
        .collect();
    match load_module_safetensors(&mut c, &path) {
        Err(NnError::Mismatch { name, .. }) => assert_eq!(name, "layer0.weight"),
        other => panic!("expected a mismatch, got {other:?}"),
    }
    let after: Vec<Vec<f32>> = c
        .named_params()
        .iter()
        .map(|(_, p)| p.value.data().to_vec())
        .collect();
    assert!(before == after, "a failed load changed the model");
    // f64 models keep f64 (the gradient-check precision)
    let d = MlpConfig::new(&[2, 3]).build::<f64>(&mut rng);
    let p64 = dir.join("d.safetensors");
    save_module_safetensors(&d, &p64, &[]).unwrap();
    let mut e = MlpConfig::new(&[2, 3]).build::<f64>(&mut rng);
    load_module_safetensors(&mut e, &p64).unwrap();
    assert!(d.named_params()[0].1.value.data() == e.named_params()[0].1.value.data());
}
