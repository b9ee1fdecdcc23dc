//! `reckon calibrate` (not yet implemented).

use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn main(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`reckon calibrate` is not implemented yet")
}
