//! Property-style check: random op compositions on random shapes, seeded, against finite
//! differences. Each case is a small program over a value stack, built first and then
//! interpreted by the checked function, so the same program runs for the analytic pass and
//! for every finite-difference forward.

use autograd::{Graph, Tensor, Var};
use delayrl_tests::{check_grad, rng, uniform};
use rand::RngExt;
use rand::rngs::Xoshiro256PlusPlus;

#[derive(Clone, Debug)]
enum Step {
    Tanh,
    Sigmoid,
    Softplus,
    Gelu,
    Square,
    ExpHalf,
    Affine(f64, f64),
    /// combine the current value with a stack entry of the same shape
    Add(usize),
    Sub(usize),
    Mul(usize),
    /// a / (0.5 + e^b): a division whose denominator stays away from zero
    SafeDiv(usize),
    /// broadcast op with a fresh input reduced to a row (keepdim mean over axis 0)
    AddRow,
    SoftmaxAxis(usize),
    LogSoftmaxAxis(usize),
    SumAxisKeep(usize),
    LogsumexpAxis(usize),
    Transpose(usize, usize),
    /// matmul of a rank-2 value with input `Inputs[k]` of shape [n, m]
    MatmulWithInput(usize),
    ConcatSelf(usize),
    Narrow(usize),
}

struct Program {
    steps: Vec<Step>,
}

fn random_program(
    r: &mut Xoshiro256PlusPlus,
    shape: &[usize],
    extra_inputs: &mut Vec<Tensor<f64>>,
) -> Program {
    let mut steps = Vec::new();
    let mut cur: Vec<usize> = shape.to_vec();
    // stack of (shape) for values; index 0 is the first input
    let mut stack: Vec<Vec<usize>> = vec![cur.clone()];
    let n_steps = r.random_range(3..7);
    for _ in 0..n_steps {
        let rank = cur.len();
        let same: Vec<usize> = stack
            .iter()
            .enumerate()
            .filter(|(_, s)| **s == cur)
            .map(|(i, _)| i)
            .collect();
        let choice = r.random_range(0..18);
        let step = match choice {
            0 => Step::Tanh,
            1 => Step::Sigmoid,
            2 => Step::Softplus,
            3 => Step::Gelu,
            4 => Step::Square,
            5 => Step::ExpHalf,
            6 => Step::Affine(r.random_range(-1.5..1.5), r.random_range(-1.0..1.0)),
            7 => Step::Add(same[r.random_range(0..same.len())]),
            8 => Step::Sub(same[r.random_range(0..same.len())]),
            9 => Step::Mul(same[r.random_range(0..same.len())]),
            10 => Step::SafeDiv(same[r.random_range(0..same.len())]),
            11 => Step::AddRow,
            12 => Step::SoftmaxAxis(r.random_range(0..rank)),
            13 => Step::LogSoftmaxAxis(r.random_range(0..rank)),
            14 => {
                let a = r.random_range(0..rank);
                if cur[a] > 1 {
                    Step::SumAxisKeep(a)
                } else {
                    Step::LogsumexpAxis(a)
                }
            }
            15 if rank >= 2 => Step::Transpose(r.random_range(0..rank), r.random_range(0..rank)),
            16 if rank == 2 => {
                let m = r.random_range(1..4);
                extra_inputs.push(uniform(r, &[cur[1], m], -0.8, 0.8));
                Step::MatmulWithInput(extra_inputs.len())
            }
            17 if cur.iter().product::<usize>() <= 16 => Step::ConcatSelf(r.random_range(0..rank)),
            _ if cur[0] > 1 => Step::Narrow(cur[0] - 1),
            _ => Step::Tanh,
        };
        // track the shape
        match &step {
            Step::SumAxisKeep(a) | Step::LogsumexpAxis(a) => cur[*a] = 1,
            Step::Transpose(a, b) => cur.swap(*a, *b),
            Step::MatmulWithInput(k) => cur = vec![cur[0], extra_inputs[*k - 1].dims()[1]],
            Step::ConcatSelf(a) => cur[*a] *= 2,
            Step::Narrow(len) => cur[0] = *len,
            _ => {}
        }
        steps.push(step);
        stack.push(cur.clone());
    }
    Program { steps }
}

fn run(g: &mut Graph<'_, f64>, p: &Program, inputs: &[Var]) -> Var {
    let mut stack = vec![inputs[0]];
    let mut x = inputs[0];
    for s in &p.steps {
        x = match *s {
            Step::Tanh => g.tanh(x),
            Step::Sigmoid => g.sigmoid(x),
            Step::Softplus => g.softplus(x),
            Step::Gelu => g.gelu(x),
            Step::Square => g.square(x),
            Step::ExpHalf => {
                let h = g.mul_scalar(x, 0.5);
                g.exp(h)
            }
            Step::Affine(a, b) => g.affine(x, a, b),
            Step::Add(i) => g.add(x, stack[i]),
            Step::Sub(i) => g.sub(x, stack[i]),
            Step::Mul(i) => g.mul(x, stack[i]),
            Step::SafeDiv(i) => {
                let e = g.exp(stack[i]);
                let d = g.add_scalar(e, 0.5);
                g.div(x, d)
            }
            Step::AddRow => {
                let row = g.mean_axis(inputs[0], 0, true);
                let row = g.tanh(row);
                // row has the first input's trailing dims; broadcast only if they fit
                match autograd::broadcast_shapes(g.shape(x), g.shape(row)) {
                    Some(s) if s == g.shape(x) => g.add(x, row),
                    _ => g.tanh(x),
                }
            }
            Step::SoftmaxAxis(a) => g.softmax(x, a),
            Step::LogSoftmaxAxis(a) => g.log_softmax(x, a),
            Step::SumAxisKeep(a) => g.sum_axis(x, a, true),
            Step::LogsumexpAxis(a) => g.logsumexp(x, a),
            Step::Transpose(a, b) => g.transpose(x, a, b),
            Step::MatmulWithInput(k) => g.matmul(x, inputs[k]),
            Step::ConcatSelf(a) => {
                let t = g.tanh(x);
                g.concat(&[x, t], a)
            }
            Step::Narrow(len) => g.narrow(x, 0, 1, len),
        };
        stack.push(x);
    }
    x
}

#[test]
fn random_compositions_match_finite_differences() {
    const CASES: u64 = 150;
    for case in 0..CASES {
        let mut r = rng(10_000 + case);
        let rank = r.random_range(1..4);
        let shape: Vec<usize> = (0..rank).map(|_| r.random_range(1..4)).collect();
        let mut extra = Vec::new();
        let program = random_program(&mut r, &shape, &mut extra);
        let mut inputs = vec![uniform(&mut r, &shape, -1.0, 1.0)];
        inputs.extend(extra);
        check_grad(
            &format!("random program #{case} on {shape:?}: {:?}", program.steps),
            |g, v| run(g, &program, v),
            &inputs,
        );
    }
}
