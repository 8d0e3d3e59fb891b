//! `Module`: a visitor over a model's parameters in a fixed order, with stable names.
//!
//! Visit order is declaration order. Optimiser state, Polyak pairing and save/load all rely
//! on it (and check shapes at every use). Names are dotted paths built from field names and
//! indices: `critic1.layer0.weight`.

use autograd::{Float, Param};

/// A model seen as its parameters (see the module docs): every layer implements it, and a
/// struct of layers gets it from [`impl_module!`](crate::impl_module). Optimisers, Polyak
/// updates and save/load all work through it.
pub trait Module<T: Float = f32> {
    /// Calls `f` on every parameter, in visit order.
    fn visit<'s>(&'s self, f: &mut dyn FnMut(&'s Param<T>));
    /// Calls `f` on every parameter mutably, in visit order.
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param<T>));
    /// Calls `f(name, param)` on every parameter, in visit order; names start with `prefix`.
    fn visit_named<'s>(&'s self, prefix: &str, f: &mut dyn FnMut(&str, &'s Param<T>));

    /// Number of parameter tensors.
    fn num_tensors(&self) -> usize {
        let mut n = 0;
        self.visit(&mut |_| n += 1);
        n
    }
    /// Number of scalar parameters.
    fn num_params(&self) -> usize {
        let mut n = 0;
        self.visit(&mut |p| n += p.value.numel());
        n
    }
    /// (name, parameter) pairs in visit order.
    fn named_params(&self) -> Vec<(String, &Param<T>)> {
        let mut out = Vec::new();
        self.visit_named("", &mut |name, p| out.push((name.to_string(), p)));
        out
    }
}

/// `prefix.name`, or `name` at the top level.
pub fn join(prefix: &str, name: &str) -> String {
    if prefix.is_empty() {
        name.to_string()
    } else {
        format!("{prefix}.{name}")
    }
}

impl<T: Float> Module<T> for Param<T> {
    fn visit<'s>(&'s self, f: &mut dyn FnMut(&'s Param<T>)) {
        f(self)
    }
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param<T>)) {
        f(self)
    }
    fn visit_named<'s>(&'s self, prefix: &str, f: &mut dyn FnMut(&str, &'s Param<T>)) {
        f(prefix, self)
    }
}

impl<T: Float, M: Module<T>> Module<T> for Option<M> {
    fn visit<'s>(&'s self, f: &mut dyn FnMut(&'s Param<T>)) {
        if let Some(m) = self {
            m.visit(f)
        }
    }
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param<T>)) {
        if let Some(m) = self {
            m.visit_mut(f)
        }
    }
    fn visit_named<'s>(&'s self, prefix: &str, f: &mut dyn FnMut(&str, &'s Param<T>)) {
        if let Some(m) = self {
            m.visit_named(prefix, f)
        }
    }
}

/// Members are named by index: `members.0.layer0.weight`.
impl<T: Float, M: Module<T>> Module<T> for Vec<M> {
    fn visit<'s>(&'s self, f: &mut dyn FnMut(&'s Param<T>)) {
        self.iter().for_each(|m| m.visit(f))
    }
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param<T>)) {
        self.iter_mut().for_each(|m| m.visit_mut(f))
    }
    fn visit_named<'s>(&'s self, prefix: &str, f: &mut dyn FnMut(&str, &'s Param<T>)) {
        for (i, m) in self.iter().enumerate() {
            m.visit_named(&join(prefix, &i.to_string()), f)
        }
    }
}

macro_rules! impl_tuple {
    ($($name:ident $idx:tt),+) => {
        impl<T: Float, $($name: Module<T>),+> Module<T> for ($($name,)+) {
            fn visit<'s>(&'s self, f: &mut dyn FnMut(&'s Param<T>)) {
                $(self.$idx.visit(f);)+
            }
            fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param<T>)) {
                $(self.$idx.visit_mut(f);)+
            }
            fn visit_named<'s>(&'s self, prefix: &str, f: &mut dyn FnMut(&str, &'s Param<T>)) {
                $(self.$idx.visit_named(&join(prefix, stringify!($idx)), f);)+
            }
        }
    };
}
impl_tuple!(A 0, B 1);
impl_tuple!(A 0, B 1, C 2);
impl_tuple!(A 0, B 1, C 2, D 3);

/// Implements `Module` for a struct by visiting the listed fields in order, each named by
/// its field name. `impl_module!(Linear<T> { weight, bias })` for a struct generic over the
/// element type; `impl_module!(f32: Agent { actor, critic })` for a concrete one.
#[macro_export]
macro_rules! impl_module {
    ($ty:ident<T> { $($field:ident),* $(,)? }) => {
        impl<T: autograd::Float> $crate::Module<T> for $ty<T> {
            $crate::impl_module!(@body T; $($field),*);
        }
    };
    ($float:ty: $ty:ty { $($field:ident),* $(,)? }) => {
        impl $crate::Module<$float> for $ty {
            $crate::impl_module!(@body $float; $($field),*);
        }
    };
    (@body $t:ty; $($field:ident),*) => {
        fn visit<'s>(&'s self, f: &mut dyn FnMut(&'s autograd::Param<$t>)) {
            $($crate::Module::<$t>::visit(&self.$field, f);)*
        }
        fn visit_mut(&mut self, f: &mut dyn FnMut(&mut autograd::Param<$t>)) {
            $($crate::Module::<$t>::visit_mut(&mut self.$field, f);)*
        }
        fn visit_named<'s>(&'s self, prefix: &str, f: &mut dyn FnMut(&str, &'s autograd::Param<$t>)) {
            $($crate::Module::<$t>::visit_named(&self.$field, &$crate::module::join(prefix, stringify!($field)), f);)*
        }
    };
}
