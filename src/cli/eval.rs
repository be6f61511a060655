//! `halflow eval` (in development: not wired yet).

#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> halflow::Result<()> {
    Err(halflow::Error::invalid("halflow eval: not implemented yet"))
}
