//! `thermovis simulate`: the paper's Table 2 experiment (§7) and synthetic scenes.

use crate::Global;
use anyhow::Result;

#[derive(clap::Subcommand, Debug)]
pub enum SimulateCommand {
    /// The paper's Table 2: single-homography warping error versus the blob homography.
    WarpingError {
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
        /// Random seed of the experiment.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

pub fn run(cmd: SimulateCommand, _global: Global) -> Result<()> {
    match cmd {
        SimulateCommand::WarpingError { json, seed } => {
            let rows = thermovis_sim::warping::warping_error(seed)?;
            if json {
                println!("{}", serde_json::json!({ "rows": rows }));
            } else {
                print!("{}", thermovis_sim::warping::format_table(&rows));
            }
            Ok(())
        }
    }
}
