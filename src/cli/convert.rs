//! `halflow convert`: TF checkpoint (or TF-named safetensors) to the halflow
//! weights format.

use std::path::{Path, PathBuf};

use halflow::weights::{convert_checkpoint, resolve_checkpoint, CheckpointInput, Weights};

use super::outputs::check_outputs;

#[derive(clap::Args)]
#[command(after_help = "\
Examples:
  halflow convert pretrained_model/bestmodel.ckpt -o halflow.safetensors
  halflow convert pretrained_model/bestmodel.ckpt.index -o halflow.safetensors --meta preset=kitti
  halflow convert weights-tfnames.safetensors -o halflow.safetensors

The authors' released checkpoint is `pretrained_model/bestmodel.ckpt.*` in the
HALFlow repository (a TF tensor bundle: `.index` + `.data-00000-of-00001`).
Optimiser state (Adam slots, beta powers, the step counter) is dropped; every
other variable must match weights-format/manifest.json by name and shape.
No TensorFlow is needed.")]
pub struct Args {
    /// Checkpoint prefix (`model.ckpt`, with `model.ckpt.index` and
    /// `model.ckpt.data-00000-of-00001` beside it), its `.index` file, or a
    /// `.safetensors` file with TF variable names.
    pub input: PathBuf,
    /// Output weights file (.safetensors), written atomically.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Extra metadata, e.g. `--meta preset=kitti --meta training_data=KITTI` (repeatable).
    #[arg(long, value_name = "KEY=VALUE")]
    pub meta: Vec<String>,
}

/// The files a conversion reads: the input, and for a tensor bundle its index and data shards.
fn checkpoint_files(input: &Path) -> Vec<PathBuf> {
    let mut files = vec![input.to_path_buf()];
    if let Ok(CheckpointInput::Bundle { prefix, index }) = resolve_checkpoint(input) {
        let shard_start = format!("{}.data-", prefix.file_name().unwrap_or_default().to_string_lossy());
        let folder = prefix.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let shards = std::fs::read_dir(folder).into_iter().flatten().flatten().map(|e| e.path());
        files.extend(shards.filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with(&shard_start))));
        files.push(index);
    }
    files
}

pub fn run(args: Args) -> halflow::Result<()> {
    let inputs = checkpoint_files(&args.input);
    check_outputs(&[&args.output], &inputs.iter().map(PathBuf::as_path).collect::<Vec<_>>())?;
    let mut weights: Weights = convert_checkpoint(&args.input)?;
    for kv in &args.meta {
        let (k, v) = kv.split_once('=').ok_or_else(|| halflow::Error::invalid(format!("--meta {kv:?}: expected KEY=VALUE")))?;
        weights.metadata.insert(k.to_string(), v.to_string());
    }
    weights.save(&args.output, &weights.metadata)?;
    println!(
        "wrote {}: {} tensors, {} values (from {})",
        args.output.display(),
        weights.len(),
        weights.total_values(),
        args.input.display()
    );
    Ok(())
}
