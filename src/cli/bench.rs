//! `halflow bench` (in development: not wired yet).

#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> halflow::Result<()> {
    Err(halflow::Error::invalid("halflow bench: not implemented yet"))
}
