//! One file per algorithm, each reading top to bottom like its paper's pseudocode, built
//! from the shared parts in `crate::common` and registered in `crate::registry`.

pub mod ad_dqn;
pub mod ad_ql;
pub mod ad_sac;
pub mod ad_vi;
pub mod ars;
pub mod bc;
pub mod belief_sac;
pub mod bpql;
pub mod cql;
pub mod dcac;
pub mod dida;
pub mod dqn;
pub mod dtcorl;
pub mod iql;
pub mod morimoto_mbrl;
pub mod sac;
pub mod sunrise_dqn;
pub mod sunrise_sac;
pub mod tedrake_ac;
pub mod vdpo;
