//! `granflow`: the command line of the granflow DEM simulator.
//!
//! * `granflow run CASE.toml [--out DIR] [--set KEY=VALUE ...] [--threads N] [--quiet]` — one simulation.
//! * `granflow sweep SWEEP.toml [--out DIR] [--jobs N] [--quiet]` — a grid of cases (docs/sweeps.md).
//! * `granflow collide [law options] --v0 V [--json]` — one two-body collision.
//! * `granflow calibrate [law options] --restitution E [--v0 V] [--json]` — damping for a target e.
//!
//! Bad input prints one line naming the option and exits with status 2.

mod collide;

use clap::{Parser, Subcommand};
// `collide` names these as `crate::error`, ... (they live in the library).
use granflow_cli::error::{self, CliError};
use granflow_cli::{run, sweep};

/// granflow: DEM simulation of granular flow with linear and Hertz contact laws.
#[derive(Parser, Debug)]
#[command(name = "granflow", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run one sheared-box simulation from a case file; writes summary.json and run.h5.
    Run(run::RunArgs),
    /// Run a grid of cases several at once (resumable); writes results.csv and results.json.
    Sweep(sweep::SweepArgs),
    /// Solve one two-body normal collision (restitution, contact time, extremes).
    #[command(allow_negative_numbers = true)]
    Collide(collide::CollideArgs),
    /// Find the damping C that gives a target restitution.
    #[command(allow_negative_numbers = true)]
    Calibrate(collide::CalibrateArgs),
}

fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Run(a) => run::run(&a),
        Command::Sweep(a) => sweep::sweep(&a),
        Command::Collide(a) => collide::collide(&a),
        Command::Calibrate(a) => collide::calibrate_cmd(&a),
    }
}

fn main() {
    let cli = Cli::parse();
    granflow_cli::signals::install();
    if let Err(e) = run(cli) {
        eprintln!("error: {e}");
        std::process::exit(e.exit_code());
    }
}
