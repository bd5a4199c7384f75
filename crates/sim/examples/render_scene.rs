//! Writes a preset scene as a sequence directory and prints timings:
//! `cargo run --release -p thermovis-sim --example render_scene -- PRESET OUT_DIR [SEED] [FRAMES]`

use std::path::Path;
use thermovis_sim::scene::{preset, write_sequence};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        return Err("usage: render_scene PRESET OUT_DIR [SEED] [FRAMES]".into());
    }
    let seed = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(1);
    let frames = args.get(4).map(|s| s.parse()).transpose()?;
    let scene = preset(&args[1], seed, frames)?;
    let s = write_sequence(&scene, Path::new(&args[2]))?;
    println!(
        "{}: {} frames + {} background, render {:.2} s, total {:.2} s",
        scene.name, s.frames, s.background_frames, s.render_seconds, s.total_seconds
    );
    Ok(())
}
