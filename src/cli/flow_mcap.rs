//! `halflow flow ... -o flow.mcap` (and `--serve`): every consecutive pair of
//! a recording's topic or a folder of scans (or one pair: `--pair I J`, two
//! clouds) for Foxglove. The work is the library's
//! (`scan_pipeline::drive`, `recording::foxglove`); this parses and prints.

use std::path::Path;

use halflow::io::Frame;
use halflow::recording::foxglove::{parse_serve_address, FlowPublisher, DEFAULT_SERVE};
use halflow::recording::Recording;
use halflow::refine::RefineOptions;
use halflow::scan_pipeline::drive::{drive_flow, Drive};
use halflow::scan_pipeline::{RegionRules, ScanFlowOptions};
use halflow::{Error, Result};

use super::super::common::RefineArg;
use super::super::outputs::check_outputs;
use super::super::recording_args::{needs_topic, KINDS};
use super::Args;

/// `--serve`, `--serve-wait`.
#[derive(clap::Args, Clone, Debug)]
pub struct FoxgloveArgs {
    /// With an .mcap output: also publish its messages live over the Foxglove
    /// WebSocket protocol while the command runs, on ADDR (HOST:PORT or PORT;
    /// default 127.0.0.1:8765, loopback only). The server stops when the command ends.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = DEFAULT_SERVE, value_parser = parse_serve_address)]
    serve: Option<(String, u16)>,
    /// With --serve: keep serving after the run, until Ctrl-C.
    #[arg(long, requires = "serve")]
    serve_wait: bool,
}

fn is_mcap(path: &Path) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

/// Whether `halflow flow` writes for Foxglove: an .mcap output, or `--serve`.
pub fn wanted(a: &Args) -> bool {
    is_mcap(&a.output) || a.foxglove.serve.is_some()
}

/// The region options of `halflow flow`, as `run` reads them.
fn region_rules(a: &Args) -> RegionRules {
    RegionRules {
        max_depth: a.max_depth,
        keep_behind: a.keep_behind,
        ground_height: super::ground_rule(a.ground_height),
        keep_ground: a.keep_ground,
        max_radius: a.max_radius,
        everything: a.no_region,
    }
}

/// The scans: a recording's topic (or `--pair I J` of it), a folder, or two clouds.
fn drive(a: &Args) -> Result<Drive> {
    let r = &a.recording;
    if Recording::is_recording(&a.pc1) {
        if a.pc2.is_some() {
            return Err(Error::file(&a.pc1, "a recording takes --topic T (and --pair I J) instead of a second cloud"));
        }
        let rec = Recording::open(&a.pc1)?;
        let topic = needs_topic(&rec, r.topic.as_deref())?;
        return match r.pair.as_deref() {
            Some([i, j]) => Drive::recording_pair(&a.pc1, &topic, *i, *j),
            _ => Drive::recording(&a.pc1, &topic),
        };
    }
    if r.topic.is_some() || r.pair.is_some() {
        return Err(Error::file(&a.pc1, format!("--topic and --pair are for recordings ({KINDS}), this is not one")));
    }
    match &a.pc2 {
        Some(pc2) => Drive::files(vec![a.pc1.clone(), pc2.clone()]),
        None if a.pc1.is_dir() => Drive::folder(&a.pc1),
        None => {
            Err(Error::file(&a.pc1, "an .mcap output takes a recording (--topic T), a folder of scans, or two clouds (PC1 PC2)"))
        }
    }
}

pub fn run(a: Args) -> Result<()> {
    if !is_mcap(&a.output) {
        return Err(Error::file(&a.output, "--serve publishes what an .mcap output holds: give -o NAME.mcap"));
    }
    let unused =
        [(a.as_given, "--as-given"), (a.sampled, "--sampled"), (a.viz.is_some(), "--viz"), (a.ply_layers, "--ply-layers")];
    if let Some((_, flag)) = unused.iter().find(|(on, _)| *on) {
        return Err(Error::invalid(format!("{flag} is not for an .mcap output")));
    }
    let inputs: Vec<&Path> =
        std::iter::once(a.pc1.as_path()).chain(a.pc2.as_deref()).chain(a.engine.weights.as_deref()).collect();
    check_outputs(&[a.output.as_path()], &inputs)?;
    a.engine.preset()?;
    let drive = drive(&a)?;
    let opts = ScanFlowOptions {
        frame: a.frame.map(Frame::from).unwrap_or(drive.frame()),
        region: region_rules(&a),
        passes: a.passes,
        seed: a.seed,
        refine: (a.refine == RefineArg::On).then(RefineOptions::default),
    };
    let serve = a.foxglove.serve.as_ref().map(|(host, port)| (host.as_str(), *port));
    let mut out = FlowPublisher::new(Some(&a.output), serve)?;
    if let Some(addr) = out.server_address() {
        eprintln!("serving Foxglove WebSocket on ws://{addr}");
    }
    let engine = a.engine.engine()?;
    let pairs = drive.len() - 1;
    eprintln!("{} scans, {pairs} pair(s); engine on {}", drive.len(), engine.gpu().describe());
    let bar = indicatif::ProgressBar::new(pairs as u64);
    bar.set_style(indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} pairs, {elapsed} elapsed, ETA {eta}").unwrap());
    let summary = drive_flow(&engine, drive, &opts, &mut out, &mut |r| {
        for note in r.flow.refined.iter().flat_map(|f| &f.notes) {
            bar.suspend(|| eprintln!("note: {}: {note}", r.pc1.name.display()));
        }
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    let server = out.finish()?;
    let p = summary.published;
    eprintln!(
        "wrote {}: {} pair(s): {} clouds, {} transforms, {} scene updates",
        a.output.display(),
        summary.pairs,
        p.clouds,
        p.transforms,
        p.scene_updates
    );
    if let (Some(server), true) = (&server, a.foxglove.serve_wait) {
        eprintln!("still serving on ws://{}: Ctrl-C to stop", server.address());
        loop {
            std::thread::park();
        }
    }
    Ok(())
}
