//! `validation`: analytic solutions and the synthetic pinna phantom with its ground
//! truth — the things every stage of pinna is scored against.

pub mod analytic;
pub mod phantom;
