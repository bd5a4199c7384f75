//! The `thermovis` command-line tool: argument parsing, file formats, progress and reports
//! around the `thermovis` library. Commands and formats are those of `CONTRACT.md`.
//!
//! Raw arguments are validated into typed values here, in one place; each command module
//! then works with checked inputs. `anyhow` is used only in this binary.

mod anim;
mod commands;
mod config_doc;
#[cfg(test)]
mod fuzz;
mod io;
mod mask_png;
mod progress;
mod report;
mod sequence;
mod stream;
mod video;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "thermovis",
    version,
    about = "Segment people by fusing a visible-light and a thermal camera (Zhao & Cheung 2012)"
)]
struct Cli {
    /// Hide progress on stderr and the human-readable summaries (`--json` output stays).
    #[arg(long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Per-stage and whole-pipeline throughput on synthetic frames.
    Bench(commands::bench::Args),
    /// Calibrate the rig from a target video or from point correspondences (CSV).
    Calibrate(commands::calibrate::Args),
    /// Score a calibration on correspondences it did not see.
    CheckCalib(commands::check_calib::Args),
    /// Print every pipeline parameter (TOML) with its default value, commented with the
    /// paper's symbol and meaning.
    Config {
        /// The defaults (the only form so far).
        #[arg(long)]
        default: bool,
    },
    /// Render the built-in synthetic scene, calibrate, segment with every method, evaluate and report.
    Demo(commands::demo::Args),
    /// Segment a sequence directory or a pair of video files.
    Segment(Box<commands::segment::Args>),
    /// Score predicted masks against ground truth.
    Eval(commands::eval::Args),
    /// Synthetic experiments and scenes.
    #[command(subcommand)]
    Simulate(commands::simulate::SimulateCommand),
}

/// Options every command shares.
#[derive(Debug, Clone, Copy)]
pub struct Global {
    pub quiet: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let global = Global { quiet: cli.quiet };
    let result = match cli.command {
        Command::Bench(args) => commands::bench::run(args, global),
        Command::Calibrate(args) => commands::calibrate::run(args, global),
        Command::CheckCalib(args) => commands::check_calib::run(args, global),
        Command::Config { default: _ } => {
            print!(
                "{}",
                config_doc::commented_toml(&thermovis::fuse::PipelineConfig::default())
            );
            Ok(())
        }
        Command::Demo(args) => commands::demo::run(args, global),
        Command::Segment(args) => commands::segment::run(*args, global),
        Command::Eval(args) => commands::eval::run(args, global),
        Command::Simulate(cmd) => commands::simulate::run(cmd, global),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line, the whole causal chain: "cannot read x.csv: line 4: ...".
            eprintln!("thermovis: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
