//! One module per subcommand.

pub mod batch;
pub mod beampattern;
pub mod cycle;
pub mod demo;
pub mod farfield;
pub mod figure;
pub mod fit;
pub mod fit_truth;
pub mod inspect;
pub mod lobes;
pub mod phantom;
pub mod stats;
pub mod stereo;
pub mod validate;

/// The flags of a long run that writes an output folder: `--quiet` for its progress and
/// `--wait-lock` for the folder's run lock.
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct FolderRunArgs {
    #[command(flatten)]
    pub quiet: crate::pipeline::progress::QuietArg,
    #[command(flatten)]
    pub wait_lock: crate::pipeline::lock::WaitLockArg,
}
