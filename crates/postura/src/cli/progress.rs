//! Progress bars of the long commands: drawn on stderr when it is a terminal, hidden
//! otherwise (logs and pipes get no control characters).
use std::io::IsTerminal;

/// A progress bar of `len` steps with a message, the rate and the time left; hidden when
/// stderr is not a terminal.
pub fn bar(len: u64, msg: impl Into<String>) -> indicatif::ProgressBar {
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let b = indicatif::ProgressBar::new(len);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{msg} [{bar:30}] {pos}/{len} {per_sec} {elapsed_precise} (eta {eta})",
    ) {
        b.set_style(style.progress_chars("=> "));
    }
    b.set_message(msg.into());
    b
}
