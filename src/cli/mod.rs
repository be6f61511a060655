//! Argument parsing and dispatch. A subcommand's file owns its `Args` and `run`.

use clap::{Parser, Subcommand};

mod bench;
mod common;
mod convert;
mod eval;
mod flow;
mod frame_note;
mod info;
mod odometry;
mod outputs;
mod recording_args;
mod resume;
mod score_poses;
mod simulate;

#[derive(Parser)]
#[command(name = "halflow", version, about = "HALFlow 3D scene flow between two point clouds, on any GPU or on lavapipe")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List GPU adapters, the one chosen and the limits that matter.
    Info(info::Args),
    /// Scene flow between two point clouds.
    Flow(flow::Args),
    /// Time the network per stage on the chosen adapter.
    Bench(bench::Args),
    /// LiDAR odometry from scene flow over a folder of scans or a recording's topic.
    Odometry(odometry::Args),
    /// Scene flow metrics on pairs with ground truth.
    Eval(eval::Args),
    /// Convert a TensorFlow checkpoint (or TF-named safetensors) to the halflow weights format.
    Convert(convert::Args),
    /// Synthetic KITTI-style LiDAR sequences with ground truth.
    Simulate(simulate::Args),
    /// KITTI odometry metric of a pose file against ground truth (for comparing with baselines).
    ScorePoses(score_poses::Args),
}

pub fn main() -> i32 {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Info(a) => info::run(a),
        Command::Flow(a) => flow::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Odometry(a) => odometry::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Convert(a) => convert::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::ScorePoses(a) => score_poses::run(a),
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e}");
            1
        }
    }
}
