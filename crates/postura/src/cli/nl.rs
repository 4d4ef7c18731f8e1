//! `postura nl STUB [-AMPL] [key=value ...]`: Postura's SQP as an AMPL solver.
//!
//! Follows the AMPL solver conventions: reads `STUB.nl` (or `STUB` if it ends in
//! `.nl`), takes options from the `postura_options` environment variable and then from
//! the command line, solves, writes `STUB.sol` and prints a one-line result message.
//! The exit code is 0 whenever a `.sol` file was written (the solve result is in it);
//! it is 2 (bad input) when the model could not be read or is of a kind this solver refuses
//! (integer variables, unsupported operators), when an option is bad, or on I/O errors.
use postura_nl::{read_nl_file, solve_model, stub_paths, NlError, NlOptions, OPTION_HELP};
use std::process::ExitCode;

/// Arguments of `postura nl`.
#[derive(Debug, clap::Args)]
pub struct NlArgs {
    /// The model stub (STUB or STUB.nl); `-=` lists the options, `-v` prints the version.
    #[arg(allow_hyphen_values = true)]
    pub stub: String,
    /// `-AMPL` (accepted; the `.sol` file is always written) and solver options `key=value`.
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub rest: Vec<String>,
}

/// The solver name used in messages and in the options environment variable.
const SOLVER: &str = "postura";

/// Runs the solver on a .nl file.
pub fn run(args: &NlArgs) -> anyhow::Result<ExitCode> {
    let mut argv = vec![args.stub.clone()];
    argv.extend(args.rest.iter().cloned());
    Ok(run_ampl(&argv))
}

/// True when a raw command line (without the program name) is an AMPL-style solver
/// invocation `STUB -AMPL ...` or `STUB.nl ...`, which `main` may route here directly
/// (AMPL and Pyomo run `solver STUB -AMPL` without a subcommand).
pub fn is_ampl_invocation(argv: &[String]) -> bool {
    argv.iter().any(|a| a == "-AMPL") || argv.first().is_some_and(|a| a.ends_with(".nl"))
}

/// Runs an AMPL-style command line `STUB [-AMPL] [key=value ...]` (also `-v`, `-=`).
pub fn run_ampl(argv: &[String]) -> ExitCode {
    let Some(stub) = argv.first() else {
        eprintln!("{SOLVER}: usage: {SOLVER} nl STUB [-AMPL] [key=value ...]");
        return ExitCode::from(2);
    };
    match stub.as_str() {
        "-v" | "--version" | "-version" => {
            println!(
                "{SOLVER} {} (AMPL driver, ASL-compatible .nl/.sol)",
                env!("CARGO_PKG_VERSION")
            );
            return ExitCode::SUCCESS;
        }
        "-=" | "--options" => {
            for (k, v) in OPTION_HELP {
                println!("{k:22} {v}");
            }
            return ExitCode::SUCCESS;
        }
        _ => {}
    }
    let options: Vec<&String> = argv[1..].iter().filter(|a| a.as_str() != "-AMPL").collect();
    match solve_stub(stub, &options) {
        Ok(code) => code,
        Err(e) => {
            // A model that cannot be read or set up, or a bad option: bad input.
            eprintln!("{SOLVER}: {e}");
            ExitCode::from(2)
        }
    }
}

fn solve_stub(stub: &str, cli_options: &[&String]) -> Result<ExitCode, NlError> {
    let mut opts = NlOptions::default();
    if let Ok(env) = std::env::var(format!("{SOLVER}_options")) {
        opts.apply_str(&env)?;
    }
    opts.apply(cli_options)?;
    let (nl_path, sol_path) = stub_paths(stub);
    let model = read_nl_file(&nl_path)?;
    for w in &model.warnings {
        eprintln!("{SOLVER}: warning: {w}");
    }
    if !model.y0.is_empty() {
        eprintln!(
            "{SOLVER}: note: {} initial dual values given; the SQP starts from zero multipliers",
            model.y0.len()
        );
    }
    let solution = solve_model(&model, &opts)?;
    solution.sol_file(&model).write(&sol_path)?;
    if opts.wantsol & 8 == 0 {
        println!("{}", solution.message);
    }
    if opts.wantsol & 2 != 0 {
        for (j, v) in solution.x.iter().enumerate() {
            println!("x[{j}] = {v:?}");
        }
    }
    if opts.wantsol & 4 != 0 {
        for (i, v) in solution.duals.iter().enumerate() {
            println!("dual[{i}] = {v:?}");
        }
    }
    Ok(ExitCode::SUCCESS)
}
