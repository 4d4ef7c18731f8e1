//! The `postura` command-line program.
use std::process::ExitCode;

fn main() -> ExitCode {
    restore_sigpipe();
    // AMPL/Pyomo/JuMP call a solver as `SOLVER STUB -AMPL [key=value ...]`, `SOLVER -v`
    // or `SOLVER -=`, with no subcommand: serve those the AMPL way.
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let ampl_meta = argv.len() == 1 && matches!(argv[0].as_str(), "-v" | "-=");
    let subcommand = argv
        .first()
        .is_some_and(|a| postura::cli::subcommand_names().contains(a));
    if !subcommand && (ampl_meta || postura::cli::nl::is_ampl_invocation(&argv)) {
        return postura::cli::nl::run_ampl(&argv);
    }
    let cli = postura::cli::parse_args();
    match postura::cli::run(cli) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {}", error_chain(&err));
            ExitCode::from(2)
        }
    }
}

/// The error and its causes, skipping a cause whose text the previous message already ends
/// with (many errors print their source themselves).
fn error_chain(err: &anyhow::Error) -> String {
    let mut out = err.to_string();
    for cause in err.chain().skip(1) {
        let c = cause.to_string();
        if !out.ends_with(&c) {
            out.push_str(": ");
            out.push_str(&c);
        }
    }
    out
}

/// Output piped into a program that stops reading (`postura robot info | head`) ends
/// the process quietly, as Unix tools do, instead of a panic on the broken pipe.
fn restore_sigpipe() {
    #[cfg(unix)]
    // SAFETY: setting a signal disposition to the default at start-up, before any thread.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
