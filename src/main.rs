use clap::Parser;

fn main() {
    let cli = mimic::cli::Cli::parse();
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_env("MIMIC_LOG").unwrap_or_else(|_| "info".into()))
        .init();
    if let Err(message) = mimic::cli::run(cli) {
        eprintln!("mimic: {message}");
        std::process::exit(1);
    }
}
