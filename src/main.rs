//! The `halflow` command line. Each subcommand lives in `src/cli/<command>.rs`.
mod cli;

fn main() {
    std::process::exit(cli::main());
}
