use std::process::ExitCode;

fn main() -> ExitCode {
    // A reader that closes the pipe early (`wattcast info | head -1`) ends the process quietly,
    // as it ends any Unix filter, instead of `println!` panicking on the write's EPIPE.
    #[cfg(unix)]
    // SAFETY: called first in `main`, before any other thread exists; SIG_DFL is a valid
    // disposition for SIGPIPE.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn"))
        .format_timestamp(None)
        .init();
    match wattcast::app::cli::run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("wattcast: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
