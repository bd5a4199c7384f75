//! The `thermovis` command-line tool: argument parsing, file formats and progress around the
//! `thermovis` library. The commands are as in `CONTRACT.md`.

fn main() {
    eprintln!("thermovis: no command yet");
    std::process::exit(2);
}
