//! The `thermovis` command-line tool: argument parsing, file formats, progress and reports
//! around the `thermovis` library. Commands and formats are those of `CONTRACT.md`.
//!
//! Raw arguments are validated into typed values here, in one place; each command module
//! then works with checked inputs. `anyhow` is used only in this binary.

/// `print!` to standard output that returns the write's error ([`StdoutError`]) from the
/// enclosing function instead of panicking, as `print!` does, when the output cannot be
/// written (a full disk, a reader that closed the pipe).
macro_rules! out {
    ($($arg:tt)*) => {
        crate::write_stdout(format_args!($($arg)*))?
    };
}

/// [`out!`] with a newline, as `println!`.
macro_rules! outln {
    ($($arg:tt)*) => {
        out!("{}\n", format_args!($($arg)*))
    };
}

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
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return usage_error(e),
    };
    let global = Global { quiet: cli.quiet };
    let result = match cli.command {
        Command::Bench(args) => commands::bench::run(args, global),
        Command::Calibrate(args) => commands::calibrate::run(args, global),
        Command::CheckCalib(args) => commands::check_calib::run(args, global),
        Command::Config { default: _ } => write_stdout(format_args!(
            "{}",
            config_doc::commented_toml(&thermovis::fuse::PipelineConfig::default())
        )),
        Command::Demo(args) => commands::demo::run(args, global),
        Command::Segment(args) => commands::segment::run(*args, global),
        Command::Eval(args) => commands::eval::run(args, global),
        Command::Simulate(cmd) => commands::simulate::run(cmd, global),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // The reader has stopped reading (`thermovis eval --json | head -c 100`): what it
        // read is what it wanted, so a quiet end, as a pipeline's tools make it.
        Err(e)
            if e.downcast_ref::<StdoutError>()
                .is_some_and(|s| s.0.kind() == std::io::ErrorKind::BrokenPipe) =>
        {
            ExitCode::SUCCESS
        }
        Err(e) => {
            // One line, the whole causal chain: "cannot read x.csv: line 4: ...".
            eprintln!("thermovis: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// A write to standard output that failed.
#[derive(Debug)]
pub struct StdoutError(std::io::Error);

impl std::fmt::Display for StdoutError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "cannot write to standard output: {}", self.0)
    }
}

impl std::error::Error for StdoutError {}

/// Writes to standard output and flushes it, so that a failed write is this call's error (a
/// buffered one would fail later, at exit, where nothing reports it).
pub fn write_stdout(args: std::fmt::Arguments<'_>) -> anyhow::Result<()> {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    out.write_fmt(args)
        .and_then(|()| out.flush())
        .map_err(|e| StdoutError(e).into())
}

/// Help and version go out as clap writes them; a usage error becomes one line on stderr, as
/// the contract asks of every failure (clap's own adds the usage and a hint on more lines).
fn usage_error(e: clap::Error) -> ExitCode {
    use clap::error::ErrorKind;
    match e.kind() {
        ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => {
            let _ = e.print();
            ExitCode::SUCCESS
        }
        ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            // The command line as given names the command whose subcommand is missing.
            let given: Vec<String> = std::env::args()
                .skip(1)
                .filter(|a| !a.starts_with('-'))
                .collect();
            let at = if given.is_empty() {
                "thermovis".to_string()
            } else {
                format!("thermovis {}", given.join(" "))
            };
            eprintln!("thermovis: error: a command is required (`{at} --help` lists them)");
            ExitCode::from(2)
        }
        _ => {
            eprintln!("thermovis: error: {} (see --help)", one_line(&e));
            ExitCode::from(2)
        }
    }
}

/// clap's message up to its first blank line (a missing argument's name is on the second
/// line), on one line and without the "error: " prefix.
fn one_line(e: &clap::Error) -> String {
    let text = e.render().to_string();
    let words: Vec<&str> = text
        .lines()
        .skip_while(|l| l.trim().is_empty())
        .take_while(|l| !l.trim().is_empty())
        .map(str::trim)
        .collect();
    words.join(" ").trim_start_matches("error: ").to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_usage_error_is_one_line_that_keeps_clap_s_reason() {
        let e = Cli::try_parse_from(["thermovis", "segment", "s", "--calib", "c", "--registered"])
            .unwrap_err();
        let line = one_line(&e);
        assert!(!line.contains('\n') && !line.starts_with("error"), "{line}");
        assert!(
            line.contains("--registered") && line.contains("--calib"),
            "{line}"
        );
        let e = Cli::try_parse_from(["thermovis", "segment", "s", "--registered"]).unwrap_err();
        let line = one_line(&e);
        assert!(
            line.contains("not provided") && line.contains("--out"),
            "{line}"
        );
    }
}
