//! The gradient-check suite: every differentiable op of `autograd`, every `nn` layer, the RL
//! losses of `rl::common`, DC/AC's joint loss and DIDA's L1 loss, checked in f64 against
//! fourth-order central finite differences (see `delayrl_tests` for the method and bound).

mod attention;
mod belief;
mod builds;
mod composite;
mod dcac;
mod elementwise;
mod index;
mod layers;
mod losses;
mod matmul;
mod offline;
mod property;
mod reduce;
mod structural;
mod sunrise;
mod vdpo;
